"""IRI (ASTM E1926, Sayers et al. 1986) and ISO 8608 classification (model/roughness.py).

The closed forms used here are derived in docs/roughness.md; the test builds them
from the golden-car constants itself (polynomial Delta(s), its roots and
residues), not from the module's state space, so that the two are independent.
"""
import math

import numpy as np
import pytest
import scipy.linalg

from ros2_tire_ride.model import roughness as R
from ros2_tire_ride.model.road import iso8608_gd0, iso8608_road, synthesize_road

from support import ROOT

K1, K2, C, MU = 653.0, 63.3, 6.0, 0.15
V = 80.0 / 3.6
DX = 0.025
WAVELENGTHS = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)

# ---------------------------------------------------------------- closed form, built here
# Delta(s) = mu s^4 + (1 + mu) c s^3 + (k1 + (1 + mu) k2) s^2 + k1 c s + k1 k2   (docs eq. 2)
DELTA = np.array([MU, (1 + MU) * C, K1 + (1 + MU) * K2, K1 * C, K1 * K2])
POLES = np.roots(DELTA)
# H(s) = -k1 s^2 / Delta(s) = sum r / (s - p)   (slope in, x1 - x3 out; docs eq. 3)
RESIDUES = -K1 * POLES ** 2 / np.polyval(np.polyder(DELTA), POLES)


def h_continuous(n):
    s = 2j * np.pi * V * np.asarray(n, dtype=float)
    return -K1 * s ** 2 / np.polyval(DELTA, s)


def h_sampled(n, dx=DX):
    """Exact steady state of the zero-order-hold recursion, output after the interval (docs eq. 7):
    H_d = e^{jW} sum r (e^{p dt} - 1) / p / (e^{jW} - e^{p dt}),  W = 2 pi n dx, dt = dx / V."""
    dt = dx / V
    z = np.exp(2j * np.pi * np.asarray(n, dtype=float) * dx)
    out = 0.0
    for p, r in zip(POLES, RESIDUES):
        e = np.exp(p * dt)
        out = out + r * (e - 1) / p / (z - e)
    return z * out


def ma_slope_gain(n, b):
    """Complex gain elevation -> sampled slope of the b moving average: (e^{j 2 pi n b} - 1) / b."""
    return (np.exp(2j * np.pi * np.asarray(n, dtype=float) * b) - 1.0) / b


def astm_loop(z, dx, ST, PR):
    """ASTM E1926 / TP 46 recursion, literally: Z' = [s0, 0, s0, 0], per sample
    Y' = (Y_{i+k} - Y_i) / (k dx), Z = ST Z' + PR Y', RS = |Z1 - Z3|."""
    k = R.base_samples(dx)
    a = min(int(round(11.0 / dx)), z.size - 1)
    s0 = (z[a] - z[0]) / (a * dx)
    Zp = np.array([s0, 0.0, s0, 0.0])
    rs = np.empty(z.size - k)
    for i in range(z.size - k):
        Zp = ST @ Zp + PR * ((z[i + k] - z[i]) / (k * dx))
        rs[i] = abs(Zp[0] - Zp[2])
    return rs


# ---------------------------------------------------------------- the golden car


def test_discrete_matrices_reproduce_the_tp46_tables():
    # Sayers, Gillespie & Paterson (1986), World Bank TP 46, p. 36: ST and PR for dx = 0.05 m and
    # 0.25 m at 80 km/h, printed with 7 significant digits.  ST agrees element by element to
    # 1e-6 relative (the printed rounding is <= 5e-7).  PR1 and PR3 of the table were computed as
    # A^-1 (ST - I) B in single precision with cancellation (PR1 at 0.05 m is off by 6e-4 of
    # itself, 3e-8 absolute), so PR is compared relative to its largest element.
    tables = {
        0.05: ([[0.9998452, 2.235208e-3, 1.062545e-4, 1.476399e-5],
                [-0.1352583, 0.9870245, 7.098568e-2, 1.292695e-2],
                [1.030173e-3, 9.842664e-5, 0.9882941, 2.143501e-3],
                [0.8983268, 8.617964e-2, -10.2297, 0.9031446]],
               [4.858894e-5, 6.427258e-2, 1.067582e-2, 9.331372]),
        0.25: ([[0.9966071, 1.091514e-2, -2.083274e-3, 3.190145e-4],
                [-0.5563044, 0.9438768, -0.8324718, 5.064701e-2],
                [2.153176e-2, 2.126763e-3, 0.7508714, 8.221888e-3],
                [3.335013, 0.3376467, -39.12762, 0.4347564]],
               [5.476107e-3, 1.388776, 0.2275968, 35.79262]),
    }
    for dx, (st, pr) in tables.items():
        ST, PR = R.golden_car_discrete(dx)
        st, pr = np.array(st), np.array(pr)
        assert np.all(np.abs(ST - st) <= 1e-6 * np.abs(st)), dx
        assert np.max(np.abs(PR - pr)) <= 1e-6 * np.max(np.abs(pr)), dx


def test_state_space_is_the_transfer_function_of_the_docs():
    # C (sI - A)^-1 B (slope form) = -k1 s^2 / Delta(s), derived by hand in docs/roughness.md
    A, B, Cm = R.golden_car_state_space()
    n = np.geomspace(0.01, 5.0, 40)
    s = 2j * np.pi * V * n
    h_ss = np.array([Cm @ np.linalg.solve(si * np.eye(4) - A, B) for si in s])
    np.testing.assert_allclose(h_ss, h_continuous(n), rtol=1e-12)
    np.testing.assert_allclose(R.golden_car_frequency_response(n), h_continuous(n), rtol=1e-12)
    # the roots of Delta are the eigenvalues of A: slow pair -2.59 +- 7.32j, fast -20.4 +- 64.4j
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A)), np.sort_complex(POLES), rtol=1e-12)
    # and ST, PR are the zero-order hold of (A, B): PR = int_0^dt expm(A t) B dt, here by Van Loan's
    # block exponential expm([[A, B], [0, 0]] dt) = [[ST, PR], [0, 1]] (no A^-1 involved)
    for dx in (DX, 0.25):
        ST, PR = R.golden_car_discrete(dx)
        aug = np.zeros((5, 5))
        aug[:4, :4], aug[:4, 4] = A, B
        big = scipy.linalg.expm(aug * dx / V)
        np.testing.assert_allclose(ST, big[:4, :4], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(PR, big[:4, 4], rtol=1e-10, atol=1e-14)


def test_base_samples_follow_astm_rounding():
    # k = max(1, nint(0.25 / dx)), half-way up (Fortran NINT)
    for dx, k in [(0.01, 25), (0.025, 10), (0.05, 5), (0.1, 3), (0.15, 2), (0.2, 1), (0.25, 1),
                  (0.3, 1), (1.0, 1)]:
        assert R.base_samples(dx) == k, dx


# ---------------------------------------------------------------- closed form against time domain


def _sine_run(lam, amp, dx=DX, discard_m=300.0, min_length_m=1000.0):
    """Time-domain mean rectified slope (m/km) over whole periods after ``discard_m``."""
    p = int(round(lam / dx))
    assert abs(p * dx - lam) < 1e-12
    periods = int(math.ceil(min_length_m / lam))
    i0 = int(round(discard_m / dx))
    k = R.base_samples(dx)
    N = i0 + periods * p + k + 1
    x = np.arange(N) * dx
    res = R.iri(amp * np.sin(2 * np.pi * x / lam), dx)
    return 1000.0 * np.mean(res.rectified_slope[i0:i0 + periods * p]), p


def test_transient_is_gone_after_300_m():
    # the slowest mode decays as exp(Re(p) t), Re(p) = -2.59 1/s: after 300 m at 80 km/h
    # (13.5 s) it is down by exp(-35) = 6e-16, below the rounding of the recursion.
    slow = np.max(POLES.real)
    assert slow == pytest.approx(-2.590, abs=1e-3)
    assert math.exp(slow * 300.0 / V) < 1e-15


@pytest.mark.parametrize('lam', WAVELENGTHS)
@pytest.mark.parametrize('amp', [1e-3, 7e-3])
def test_sine_iri_is_the_exact_sampled_closed_form(lam, amp):
    # Steady state of the sampled computation, in closed form (docs eq. 8): input slope
    # u_j = Im(A G_ma e^{j 2 pi x_j / lam}), output y_j = Im(A G_ma H_d e^{j 2 pi x_j / lam}),
    # IRI = 1000 |A G_ma H_d| (1/p) sum_j |sin(2 pi j / p + psi)| over the p = lam/dx samples of
    # a period.  Nothing is approximated but the transient (6e-16, above) and rounding, so the
    # agreement is to rounding of a 4e4..1e5-step recursion: 1e-9 relative.
    td, p = _sine_run(lam, amp)
    n = 1.0 / lam
    G = amp * ma_slope_gain(n, R.base_samples(DX) * DX) * h_sampled(n)
    j = np.arange(p)
    closed = 1000.0 * np.mean(np.abs(np.imag(G * np.exp(2j * np.pi * j / p))))
    assert td == pytest.approx(closed, rel=1e-9)


@pytest.mark.parametrize('lam', WAVELENGTHS)
def test_sine_iri_against_the_continuous_closed_form(lam):
    # Continuous closed form (docs eq. 5): IRI = 1000 (2/pi) A (2 pi/lam) |sinc(b/lam)| |H(j 2 pi V/lam)|.
    # The sampled computation differs from it by two effects derived in the docs (sec. 4), with
    # p = lam/dx samples per wavelength:
    #   zero-order hold of the slope: factor sinc(pi/p) = 1 - pi^2/(6 p^2) + ...;
    #   rectification of a sampled sine: mean |sin| over p phases = (2/pi)(1 + e),
    #   |e| <= sum_q 2/((q p)^2 - 1) ~ pi^2/(3 p^2);
    # plus the hold's images through H (< 1e-6 here).
    amp = 3e-3
    td, p = _sine_run(lam, amp)
    cont = 1000.0 * (2 / np.pi) * amp * (2 * np.pi / lam) * abs(np.sinc(0.25 / lam)) * abs(h_continuous(1 / lam))
    assert R.sinusoid_iri(amp, lam) == pytest.approx(cont, rel=1e-12)
    zoh = math.sin(math.pi / p) / (math.pi / p)
    rect_bound = sum(2.0 / ((q * p) ** 2 - 1) for q in range(1, 10000))
    assert abs(td / (cont * zoh) - 1) <= rect_bound + 1e-6
    assert abs(td / cont - 1) <= (1 - zoh) + rect_bound + 1e-6
    if lam >= 1.0:
        # 40 samples per wavelength and up: within 0.5 % of the continuous model
        assert abs(td / cont - 1) < 5e-3
    if lam >= 5.0:
        assert abs(td / cont - 1) < 1e-4


def test_gain_peaks_of_the_golden_car():
    # Not the printed "2.4 m and 15.4 m" of the literature (read off a plot), but what the
    # model gives: maxima of |H| of the slope gain at 2.292 m (1.676) and 15.78 m (1.538).
    lam = np.linspace(1.0, 40.0, 390001)
    g = np.abs(R.golden_car_frequency_response(1 / lam))
    short, long_ = lam < 6, lam >= 6
    i_s, i_l = np.argmax(np.where(short, g, 0)), np.argmax(np.where(long_, g, 0))
    assert lam[i_s] == pytest.approx(2.292, abs=2e-3) and g[i_s] == pytest.approx(1.676, abs=1e-3)
    assert lam[i_l] == pytest.approx(15.78, abs=1e-2) and g[i_l] == pytest.approx(1.538, abs=1e-3)


# ---------------------------------------------------------------- linearity, rest, loop


def test_linear_in_amplitude_and_zero_on_flat_and_constant_slope_roads():
    road = synthesize_road(iso8608_road('C'), 500.0, DX, 7, 0.011, 2.83)
    r1 = R.iri(road.z, DX)
    r3 = R.iri(3.0 * road.z, DX)
    # every step is linear; the only error is rounding of 3 z and of the sums: 1e-12 relative
    assert r3.iri_m_per_km == pytest.approx(3.0 * r1.iri_m_per_km, rel=1e-12)
    np.testing.assert_allclose(r3.rectified_slope, 3.0 * r1.rectified_slope, rtol=1e-9, atol=1e-15)
    assert R.iri(np.zeros(2000), DX).iri_m_per_km == 0.0
    assert R.iri(np.full(2000, 12.5), DX).iri_m_per_km == 0.0
    # constant slope: [s, 0, s, 0] is the equilibrium, so nothing moves; what is left is the
    # rounding of the stored elevations (|z| <= 20 m here: eps |z| / (k dx) ~ 1e-14 in slope).
    for dx in (0.025, 0.03, 0.1, 0.25):            # 0.03: 11/dx is not an integer
        x = np.arange(int(400 / dx)) * dx
        for s in (0.05, -0.02, 1e-4):
            assert R.iri(s * x, dx).iri_m_per_km <= 1e-12, (dx, s)


def test_grade_and_offset_do_not_change_the_iri():
    # u - s0 is unchanged by z -> z + c + g x (both slopes shift by g): the same recursion input
    # up to rounding of the larger numbers (|z| ~ 30 m: 1e-13 in slope over a 1e-3 signal).
    road = synthesize_road(iso8608_road('B'), 500.0, DX, 3, 0.011, 2.83)
    x = road.x_grid
    base = R.iri(road.z, DX)
    tilted = R.iri(road.z + 5.0 + 0.05 * x, DX)
    assert tilted.iri_m_per_km == pytest.approx(base.iri_m_per_km, rel=1e-9)
    assert tilted.init_slope == pytest.approx(base.init_slope + 0.05, rel=1e-12)


@pytest.mark.parametrize('dx', [0.025, 0.1, 0.25])
def test_vectorised_recursion_is_the_astm_loop(dx):
    # The module runs the recursion for x - [s0,0,s0,0] from rest as parallel modal lfilter
    # sections; the standard runs x itself from [s0,0,s0,0].  Same arithmetic up to rounding.
    road = synthesize_road(iso8608_road('D'), 600.0, dx, 11, 0.011, min(2.83, 0.25 / dx))
    z = road.z + 0.01 * road.x_grid                 # with a grade: s0 != 0
    res = R.iri(z, dx)
    ST, PR = R.golden_car_discrete(dx)
    ref = astm_loop(z, dx, ST, PR)
    assert res.rectified_slope.shape == ref.shape
    np.testing.assert_allclose(res.rectified_slope, ref, rtol=0, atol=1e-10 * ref.max())
    assert res.iri_m_per_km == pytest.approx(1000 * ref.mean(), rel=1e-10)
    if dx == 0.25:
        # with the 7-digit coefficients printed in TP 46 the IRI moves by ~1e-6
        st = np.array([[0.9966071, 1.091514e-2, -2.083274e-3, 3.190145e-4],
                       [-0.5563044, 0.9438768, -0.8324718, 5.064701e-2],
                       [2.153176e-2, 2.126763e-3, 0.7508714, 8.221888e-3],
                       [3.335013, 0.3376467, -39.12762, 0.4347564]])
        pr = np.array([5.476107e-3, 1.388776, 0.2275968, 35.79262])
        assert res.iri_m_per_km == pytest.approx(1000 * astm_loop(z, dx, st, pr).mean(), rel=1e-5)


@pytest.mark.parametrize('intervals', [2, 63, 64, 65, 129, 32769])
def test_vectorised_recursion_at_block_and_chunk_edges(intervals):
    # the lifted recursion works in blocks of 64 and chunks of 512 blocks: lengths around them
    rng = np.random.default_rng(intervals)
    z = np.cumsum(rng.standard_normal(intervals + 10)) * 1e-3
    res = R.iri(z, DX)
    ref = astm_loop(z, DX, *R.golden_car_discrete(DX))
    assert res.n_intervals == intervals
    np.testing.assert_allclose(res.rectified_slope, ref, rtol=0, atol=1e-11 * ref.max())


def test_random_road_iri_is_the_spectral_closed_form():
    # Gaussian periodic road (random_amplitudes=True: circular Gaussian harmonics, so every
    # sample of the response is Gaussian).  Over one whole period in steady state
    # (second lap of the road repeated twice), E[IRI] = 1000 sqrt(2/pi) sigma_y with
    # sigma_y^2 = sum_k (G_k / L) |G_ma(n_k) H_d(n_k)|^2, and the variance of the lap mean is
    # (1/N) sum_l Cov(|y_0|, |y_l|), Cov = (2 sigma^2 / pi)(sqrt(1 - rho^2) + rho asin(rho) - 1)
    # (Gaussian arcsine law), rho(l) from the same spectrum (docs sec. 6).
    L, psd = 1000.0, iso8608_road('C')
    N = int(round(L / DX))
    kk = np.arange(N // 2 + 1)
    n_k = kk / L
    band = (n_k >= 0.011) & (n_k <= 2.83) & (kk >= 1)
    P = np.zeros(kk.size)
    P[band] = psd.G_d(n_k[band]) / L * np.abs(ma_slope_gain(n_k[band], 0.25) * h_sampled(n_k[band])) ** 2
    sigma2 = P.sum()
    rho = np.fft.irfft(P, n=N) * N / 2 / sigma2
    rho = np.clip(rho, -1.0, 1.0)
    cov = (2 * sigma2 / np.pi) * (np.sqrt(1 - rho ** 2) + rho * np.arcsin(rho) - 1)
    se = 1000.0 * math.sqrt(cov.sum() / N)
    expect = 1000.0 * math.sqrt(2 / math.pi) * math.sqrt(sigma2)
    assert se / expect == pytest.approx(0.020, abs=0.003)     # ~2 % per 1 km road
    vals = []
    for seed in range(30):
        road = synthesize_road(psd, L, DX, 500 + seed, 0.011, 2.83, random_amplitudes=True)
        rs = R.iri(np.concatenate([road.z, road.z]), DX).rectified_slope
        vals.append(1000.0 * rs[-N:].mean())                 # one lap, after > 999 m of transient
    vals = np.array(vals)
    assert np.all(np.abs(vals - expect) < 4 * se)
    assert abs(vals.mean() - expect) < 4 * se / math.sqrt(vals.size)


# ---------------------------------------------------------------- segments and irregular profiles


def test_segments_of_two_halves():
    r1 = synthesize_road(iso8608_road('B'), 1000.0, DX, 1, 0.011, 2.83)
    r2 = synthesize_road(iso8608_road('D'), 1000.0, DX, 2, 0.011, 2.83)
    x = r1.x_grid
    z = np.where(x < 500.0, r1.z, r2.z)
    segs = R.iri_segments(z, DX, 100.0)
    whole = R.iri(z, DX)
    assert [s['start_m'] for s in segs] == pytest.approx([100.0 * j for j in range(10)], abs=1e-9)
    assert [s['end_m'] for s in segs][:-1] == pytest.approx([100.0 * j for j in range(1, 10)], abs=1e-9)
    # last one: incomplete, ends where the intervals end, (N - k) dx = 999.75 m
    assert segs[-1]['end_m'] == pytest.approx(whole.length_m) and whole.length_m == pytest.approx(999.75)
    v = np.array([s['iri_m_per_km'] for s in segs])
    # G_d(n0) 16x higher -> IRI ~4x (IRI ~ sqrt(G_d)); the segment scatter is a few %
    assert v[5:].min() > 3.0 * v[:5].max()
    length = np.array([s['end_m'] - s['start_m'] for s in segs])
    assert whole.iri_m_per_km == pytest.approx(np.sum(length * v) / np.sum(length), rel=1e-9)
    # segment lengths that do not divide the profile
    segs3 = R.iri_segments(z, DX, 300.0, x0_m=50.0)
    assert [e for s in segs3 for e in (s['start_m'], s['end_m'])] == pytest.approx(
        [50.0, 350.0, 350.0, 650.0, 650.0, 950.0, 950.0, 1049.75])
    length = np.array([s['end_m'] - s['start_m'] for s in segs3])
    v3 = np.array([s['iri_m_per_km'] for s in segs3])
    assert whole.iri_m_per_km == pytest.approx(np.sum(length * v3) / np.sum(length), rel=1e-9)


def test_profile_roughness_resamples_irregular_profiles_and_says_so():
    road = synthesize_road(iso8608_road('B'), 1000.0, DX, 4, 0.011, 2.83)
    # uniform input: no resampling, same numbers as iri()
    out = R.profile_roughness(road.x_grid + 20.0, road.z)
    assert out['resampled_dx_m'] is None and out['dx_m'] == pytest.approx(DX)
    assert out['iri_m_per_km'] == pytest.approx(R.iri(road.z, DX).iri_m_per_km, rel=1e-12)
    assert out['segments'][0]['start_m'] == pytest.approx(20.0)
    assert out['iso8608']['class'] == 'B'
    # irregular input (spacing 2..8 cm): resampled at 25 mm by linear interpolation
    rng = np.random.default_rng(5)
    xi = 1.0 + np.cumsum(rng.uniform(0.02, 0.08, 19000))
    out = R.profile_roughness(xi, road.elevation(xi))
    assert out['resampled_dx_m'] == DX and out['dx_m'] == DX
    assert out['start_m'] == xi[0] and out['end_m'] <= xi[-1] < out['end_m'] + DX
    # against the same road sampled uniformly over the same stretch: linear interpolation of
    # 2-8 cm chords costs < 1 % on a road band-limited to 2.83 cycle/m
    xu = xi[0] + np.arange(out['n_samples']) * DX
    assert out['iri_m_per_km'] == pytest.approx(R.iri(road.elevation(xu), DX).iri_m_per_km, rel=1e-2)
    out = R.profile_roughness(xi, road.elevation(xi), resample_dx=0.05)
    assert out['resampled_dx_m'] == 0.05 and out['base_samples'] == 5
    # short profile: IRI yes, ISO class no, and it says why
    out = R.profile_roughness(xi[:400], road.elevation(xi[:400]))
    assert out['iso8608'] is None and 'too short' in out['iso8608_error']
    with pytest.raises(ValueError, match='increase strictly'):
        R.profile_roughness([0.0, 1.0, 1.0, 2.0], [0.0] * 4)


# ---------------------------------------------------------------- streaming (RoughnessAccumulator)

def _feed(acc, x, z, sizes):
    """Push (x, z) in chunks cycling through ``sizes``; (segments, global index of each completing sample)."""
    out, where, i, c = [], [], 0, 0
    while i < x.size:
        n = sizes[c % len(sizes)]
        c += 1
        for s in acc.push(x[i:i + n], z[i:i + n]):
            out.append(s)
            where.append(i + s.sample_index)
        i += n
    return out, where


def _assert_same_segments(got, ref, dx=DX):
    assert len(got) == len(ref) - 1 and len(got) >= 2        # every segment but the incomplete last one
    done = 0.0
    for j, (g, r) in enumerate(zip(got, ref)):
        assert g.index == j and g.dx_m == dx
        assert g.start_m == pytest.approx(r['start_m'], abs=1e-9)
        assert g.end_m == pytest.approx(r['end_m'], abs=1e-9)
        assert g.n_intervals == round((r['end_m'] - r['start_m']) / dx)
        assert abs(g.iri_m_per_km - r['iri_m_per_km']) <= 1e-9
        assert g.iso8608_class == r['iso8608_class'] and g.iso8608_class in 'ABCDEFGH'
        assert abs(g.gd_n0_m3 - r['gd_n0_m3']) <= 1e-9 * r['gd_n0_m3']
        done += r['iri_m_per_km'] * (r['end_m'] - r['start_m'])
        assert g.running_length_m == pytest.approx(r['end_m'] - ref[0]['start_m'], abs=1e-9)
        assert abs(g.running_iri_m_per_km - done / (r['end_m'] - ref[0]['start_m'])) <= 1e-9


@pytest.mark.parametrize('sizes', [(10 ** 7,), (5,), (1, 2, 3, 64, 65, 1000), (4097, 13)],
                         ids=['whole', 'blocks-of-5', 'mixed', 'large'])
def test_accumulator_is_the_batch_segments_in_any_chunking(sizes):
    """A 25-mm profile pushed in pieces: the same segments as iri_segments of the whole, to 1e-9."""
    road = synthesize_road(iso8608_road('C'), 700.0, DX, 11, 0.011, 2.83)
    x, z = 3.0 + road.x_grid, road.z
    ref = R.iri_segments(z, DX, 100.0, x0_m=3.0, iso=True)
    acc = R.RoughnessAccumulator(100.0)
    got, where = _feed(acc, x, z, sizes)
    _assert_same_segments(got, ref)
    # reported by the sample that made the first interval of the next segment computable: k = 10 points on
    k = R.base_samples(DX)
    assert where == [round((g.end_m - 3.0) / DX) + k for g in got]
    assert acc.segments_completed == len(got) and acc.last_segment is got[-1]
    assert acc.running_iri_m_per_km == got[-1].running_iri_m_per_km


def test_accumulator_one_sample_at_a_time_and_the_11_m_start():
    road = synthesize_road(iso8608_road('B'), 200.0, DX, 12, 0.011, 2.83)
    x, z = road.x_grid[:2000], road.z[:2000]                 # 50 m, segments of 10 m
    ref = R.iri_segments(z, DX, 10.0, iso=True)
    acc = R.RoughnessAccumulator(10.0, iso=False)
    got, where = [], []
    for i in range(x.size):
        segs = acc.push(x[i:i + 1], z[i:i + 1])
        if i < 440:                                           # 11 m: the initial slope is not known yet
            assert not acc.started and not segs and acc.n_intervals == 0
        got += segs
        where += [i] * len(segs)
    assert acc.started and acc.init_slope == pytest.approx((z[440] - z[0]) / 11.0, rel=1e-12)
    assert len(got) == len(ref) - 1 == 4
    for g, r in zip(got, ref):
        assert abs(g.iri_m_per_km - r['iri_m_per_km']) <= 1e-9 and g.start_m == pytest.approx(r['start_m'])
        assert g.iso8608_class == '' and math.isnan(g.gd_n0_m3)          # iso=False
    # the first segment (0-10 m) completes with the 11-m sample, the others 0.25 m past their end
    assert where == [440, 810, 1210, 1610]


def test_accumulator_resamples_an_irregular_stream_as_profile_roughness():
    """Time-sampled at 1 kHz with a speed change (19.2 -> 27 m/s) and a stop: irregular in distance,
    resampled at 25 mm by linear interpolation; the same numbers as profile_roughness of the whole."""
    road = synthesize_road(iso8608_road('C'), 2000.0, 0.02, 13, 0.011, 10.0)
    t = np.arange(0.0, 40.0, 1e-3)
    v = np.select([t < 15.0, t < 15.5], [19.2, 0.0], 27.0)       # half a second standing still
    x = 5.0 + np.concatenate([[0.0], np.cumsum(v[:-1] * 1e-3)])
    z = road.elevation(x)
    keep = np.concatenate([[True], np.diff(x) > 0])
    ref = R.profile_roughness(x[keep], z[keep], resample_dx=DX, force_resample=True, segment_iso=True)
    assert ref['resampled_dx_m'] == DX
    for sizes in ((5,), (1, 7, 300, 2), (x.size,)):
        acc = R.RoughnessAccumulator()
        got, where = _feed(acc, x, z, sizes)
        _assert_same_segments(got, ref['segments'])
        for g, i in zip(got, where):      # the completing sample: the first at or past the grid point needed
            need = 5.0 + (round((g.end_m - 5.0) / DX) + 10) * DX
            assert x[i] >= need - 1e-9 and x[i - 1] < need
    # a uniform 19.2-mm stream is resampled too (not taken at its own spacing)
    xs, zs = x[:14000], z[:14000]
    acc = R.RoughnessAccumulator()
    got, _ = _feed(acc, xs, zs, (5,))
    ref = R.profile_roughness(xs, zs, resample_dx=DX, force_resample=True, segment_iso=True)
    _assert_same_segments(got, ref['segments'])


def test_accumulator_input_rules():
    acc = R.RoughnessAccumulator()
    with pytest.raises(ValueError, match='finite'):
        acc.push([0.0, 0.1], [0.0, math.nan])
    acc.push([0.0, 0.1, 0.1, 0.2], [0.0, 0.0, 5.0, 0.0])          # the repeated distance is skipped
    assert acc.n_samples == 9
    with pytest.raises(ValueError, match='goes back'):
        acc.push([0.15], [0.0])
    with pytest.raises(ValueError, match='distances but'):
        acc.push([0.3], [0.0, 0.0])
    assert acc.push([], []) == []
    acc.reset()
    acc.push([50.0], [0.0])
    assert acc.x0_m == 50.0 and acc.n_samples == 1 and not acc.started
    with pytest.raises(ValueError, match='segment_m'):
        R.RoughnessAccumulator(0.0)


def test_input_errors():
    with pytest.raises(ValueError, match='too few'):
        R.iri(np.zeros(10), DX)                     # k = 10 needs 11 samples for one interval
    with pytest.raises(ValueError, match='too few'):
        R.iri(np.zeros(1), 0.25)
    with pytest.raises(ValueError, match='finite'):
        R.iri(np.array([0.0, np.nan] * 20), DX)
    with pytest.raises(ValueError, match='dx'):
        R.iri(np.zeros(100), 0.0)
    with pytest.raises(ValueError, match='1-D'):
        R.iri(np.zeros((10, 10)), DX)
    with pytest.raises(ValueError, match='segment_m'):
        R.iri_segments(np.zeros(100), DX, -1.0)


# ---------------------------------------------------------------- ISO 8608


def test_class_limits_are_geometric_around_the_class_values():
    limits = R.ISO8608_CLASS_UPPER_LIMITS_M3
    assert limits == pytest.approx([32e-6, 128e-6, 512e-6, 2048e-6, 8192e-6, 32768e-6, 131072e-6], rel=1e-15)
    for j, cls in enumerate('BCDEFG'):
        assert math.sqrt(limits[j] * limits[j + 1]) == pytest.approx(iso8608_gd0(cls), rel=1e-15)
    assert math.sqrt(8e-6 * limits[0]) == pytest.approx(iso8608_gd0('A'), rel=1e-15)
    for cls in 'ABCDEFGH':
        assert R.iso8608_class(iso8608_gd0(cls)) == cls
    assert R.iso8608_class(0.0) == 'A' and R.iso8608_class(31.999e-6) == 'A'
    assert R.iso8608_class(32e-6) == 'B' and R.iso8608_class(131071e-6) == 'G'
    assert R.iso8608_class(131072e-6) == 'H' and R.iso8608_class(1.0) == 'H'
    with pytest.raises(ValueError):
        R.iso8608_class(-1e-6)


def _hand_se(fit):
    """Relative SE of G0 (w = 2) by hand (docs sec. 7): band b of nb_b Hann bins averaged over K
    half-overlapping segments has relative variance (35/18 + (1 - 1/K)/6) / (K nb_b); the
    equal-weight mean of N_b band logs has variance sum / N_b^2 (band-edge correlations neglected)."""
    K, nb = fit['segments'], fit['band_bins']
    return math.sqrt(np.sum((35 / 18 + (1 - 1 / K) / 6) / (K * nb))) / nb.size


@pytest.mark.parametrize('cls', list('ABCDEFGH'))
def test_synthesized_iso_roads_are_their_own_class(cls):
    psd = iso8608_road(cls)
    for j in range(3):
        road = synthesize_road(psd, 1000.0, DX, 100 + 10 * 'ABCDEFGH'.index(cls) + j, 0.011, 2.83)
        fit = R.iso8608_fit(road.z, DX)
        assert fit['class'] == cls
        se = fit['gd_n0_rel_se']
        # 1 km at 25 mm: 7 segments of 250 m, 18 third-octave bands 0.04..2.0 cycle/m; SE 4.3 %
        assert fit['segments'] == 7 and fit['band_bins'].size == 18
        assert se == pytest.approx(_hand_se(fit), rel=0.05)
        assert 0.035 < se < 0.05
        # within 4 sigma of the truth (log G0 is ~normal: the mean of 18 band logs)
        assert abs(math.log(fit['gd_n0_m3'] / psd.G_d0)) < 4 * se
        assert abs(fit['waviness'] - 2.0) < 4 * fit['waviness_se']
        assert abs(math.log(fit['gd_n0_m3_free'] / psd.G_d0)) < 4 * fit['gd_n0_free_rel_se']
        lo, hi = fit['band_cycle_per_m']
        assert lo == pytest.approx(0.1 * 2 ** (-4 / 3 - 1 / 6)) and hi == pytest.approx(0.1 * 2 ** (13 / 3 + 1 / 6))


def test_iso_fit_standard_error_is_calibrated_on_gaussian_roads():
    # The SE assumes a Gaussian road (random amplitudes).  Over 100 such roads the scatter of
    # log G0 must match it: the sample s.d. of 100 normal values has relative s.e. 1/sqrt(198)
    # = 7.1 %, so 4 sigma is 28 %; 5 % more is allowed for the approximations of the SE
    # (locally white spectrum inside a band, delta method, no detrending loss).
    psd = iso8608_road('C')
    logs, w, se, se_w = [], [], None, None
    for seed in range(100):
        road = synthesize_road(psd, 1000.0, DX, 1000 + seed, 0.011, 2.83, random_amplitudes=True)
        fit = R.iso8608_fit(road.z, DX)
        logs.append(math.log(fit['gd_n0_m3'] / psd.G_d0))
        w.append(fit['waviness'])
        se, se_w = fit['gd_n0_rel_se'], fit['waviness_se']
    logs, w = np.array(logs), np.array(w)
    tol = 4 / math.sqrt(2 * (logs.size - 1)) + 0.05
    assert abs(logs.std(ddof=1) / se - 1) < tol
    assert abs(w.std(ddof=1) / se_w - 1) < tol
    # and no bias beyond 4 standard errors of the mean
    assert abs(logs.mean()) < 4 * se / math.sqrt(logs.size)
    assert abs(w.mean() - 2.0) < 4 * se_w / math.sqrt(w.size)


def test_iso_fit_band_follows_the_profile():
    psd = iso8608_road('D')
    # 20 km at 0.1 m: segment 727 m reaches ISO's 0.011 cycle/m; top limit 0.25/dx = 2.5 cycle/m
    road = synthesize_road(psd, 20000.0, 0.1, 9, 0.005, 2.5)
    fit = R.iso8608_fit(road.z, 0.1)
    lo, hi = fit['band_limits_cycle_per_m']
    assert lo == pytest.approx(0.011) and hi == pytest.approx(2.5)
    assert fit['band_cycle_per_m'][0] >= 0.011 and fit['band_cycle_per_m'][1] <= 2.5
    assert fit['class'] == 'D' and fit['segments'] >= 50
    assert abs(math.log(fit['gd_n0_m3'] / psd.G_d0)) < 4 * fit['gd_n0_rel_se'] < 0.1
    # a grade does not leak into the fit (linear detrending per segment)
    tilted = R.iso8608_fit(road.z + 0.04 * road.x_grid, 0.1)
    assert tilted['gd_n0_m3'] == pytest.approx(fit['gd_n0_m3'], rel=1e-6)
    with pytest.raises(ValueError, match='too short'):
        R.iso8608_fit(np.random.default_rng(0).standard_normal(50), DX)


def test_docs_exist():
    text = (ROOT / 'docs' / 'roughness.md').read_text()
    assert 'E1926' in text and 'ISO 8608' in text and 'Delta(s)' in text


def test_drive_starts_where_the_distance_goes_back_or_jumps_a_hole():
    """A new drive at a distance going back (a restart, a looping bag) and at a forward step longer than
    MAX_STEP_M (a hole: no straight line is interpolated over it); standing still and steps up to
    MAX_STEP_M (a profile sampled at 0.25 m, ASTM E1926's base length) continue the drive."""
    x = np.array([0.0, 0.25, 0.25, 0.5, 0.5 + R.MAX_STEP_M, 2.0 + R.MAX_STEP_M, 1.0, 1.1, 1e9])
    assert R.drive_starts(x).tolist() == [5, 6, 8]
    assert R.drive_starts(x, last=-1.5).tolist() == [0, 5, 6, 8]      # 1.5 m after the last sample: a hole
    assert R.drive_starts(x, last=-1.0).tolist() == [5, 6, 8]         # 1 m: MAX_STEP_M, still road
    assert R.drive_starts(x, last=0.0).tolist() == [5, 6, 8]
    assert R.drive_starts(np.zeros(0)).size == 0
    coarse = 1.92 * np.arange(6.0)                                     # 10 Hz at 19.2 m/s: no hole
    assert R.drive_starts(coarse, spacing=1.92).size == 0 and R.drive_starts(coarse).tolist() == [1, 2, 3, 4, 5]
    coarse[4:] += 2.0                                                  # a sample lost: 3.92 m > 2 x 1.92 m
    assert R.drive_starts(coarse, spacing=1.92).tolist() == [4] and R.drive_starts(x, spacing=math.nan).size == 3
