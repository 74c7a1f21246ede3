"""Statistics (model/statistics.py): predictions against the time domain (Parseval and the
statistical bound), the sliding and exponential mean squares, Welch, the bound itself."""
import math

import numpy as np
import pytest

from ros2_tire_ride.model import comfort
from ros2_tire_ride.model.hybrid import HybridModel, simulate_road
from ros2_tire_ride.model.road import synthesize_road, thesis_smooth_road
from ros2_tire_ride.model.statistics import predicted_a_w, prediction_band_hz, weighted_prediction_psd

from support import RIDE_RATE, RIDE_SPEED, ride_model

V = RIDE_SPEED
FS = RIDE_RATE


@pytest.fixture(scope='module')
def model():
    return ride_model()


def _a_s(sim):
    return sim['y'][:, sim['names'].index('a_s')]


def _comfort(sim):
    """ISO 2631-1 metrics of the simulation's a_s after its settling time, and the weighted a_w."""
    a = _a_s(sim)
    aw, _ = comfort.apply_weighting(a, FS, 'Wk')
    return comfort.evaluate_comfort(a, FS, 'Wk', skip=sim['n0']), aw[sim['n0']:]


# ---------------------------------------------------------------- Parseval: time vs frequency domain

def test_parseval_exact_over_one_road_period(model):
    """Over exactly one period of the (periodic, random-phase) road the time-domain mean square of
    the Wk-weighted a_s equals sum_k |W_d(f_k) H_as(f_k)|^2 A_k^2 / 2 over the synthesized harmonics
    (f_k = v k / L are multiples of 1/T and below fs/2, so the sampled sinusoids are orthogonal).
    Left over: the settling transient (20 s: slowest decays e^{-1.23 t} ring mode, e^{-1.78 t} Wk
    high pass, < 1e-10) and the Hermite input interpolation (O((2 pi f / fs)^4 / 384) at the road's
    top frequency 192 Hz, where the weighted a_s is small).  Measured: 1.6e-7."""
    road = synthesize_road(thesis_smooth_road(), 960.0, 0.02, 4, 0.01, 10.0)   # L / v = 50 s
    sim = simulate_road(model, road, V, FS, 50.0, 20.0)
    met, aw = _comfort(sim)
    assert aw.size == 100000
    f = V * road.n_k
    H = model.modal.frf(2 * np.pi * f)['a_s']
    W = comfort.digital_response('Wk', f, FS)
    want = np.sum(np.abs(W * H) ** 2 * road.amplitudes_m ** 2 / 2)
    assert met.a_w ** 2 == pytest.approx(want, rel=1e-5)
    # with the analog weighting instead the sum moves by the digital filter's error (< 0.26 % in a_w^2)
    analog = np.sum(np.abs(comfort.weighting_response('Wk', f) * H) ** 2 * road.amplitudes_m ** 2 / 2)
    assert 1e-5 < abs(analog / want - 1) < 2.6e-3


def test_parseval_integral_prediction_long_random_road(model):
    """The CLI's prediction a_w^2 = int |W H_as|^2 G_r df over the road band against 300 s of time
    response on a 6 km road.  Statistical bound (Bendat & Piersol, sec. 8.2): a mean square over T
    of a Gaussian signal has relative std 1/sqrt(B_e T), B_e = (int G)^2 / int G^2 of the weighted
    a_s PSD; a_w has half that.  The random-phase road (fixed amplitudes) is less variable, so 3
    sigma is conservative.  Measured here: B_e = 10.7 Hz, sigma(a_w) = 0.88 %, error 0.04 %."""
    psd = thesis_smooth_road()
    road = synthesize_road(psd, 6000.0, 0.02, 0, 0.01, 10.0)
    T = 300.0
    sim = simulate_road(model, road, V, FS, T, 5.0)
    met, _ = _comfort(sim)
    band = prediction_band_hz(V, 0.01, 10.0, FS)
    pred = predicted_a_w(model.modal, psd, V, band)
    f, g = weighted_prediction_psd(model.modal, psd, V, band)
    df = f[1] - f[0]
    assert math.sqrt(g.sum() * df) == pytest.approx(pred, rel=1e-4)        # quadrature vs grid
    be = (g.sum() * df) ** 2 / ((g ** 2).sum() * df)
    assert 5.0 < be < 20.0
    sigma = 0.5 / math.sqrt(be * T)
    assert abs(met.a_w / pred - 1) < 3 * sigma
    assert abs(met.a_w / pred - 1) < 0.3 * sigma       # random phases: far less variable than Gaussian


def test_gaussian_road_spread_matches_the_statistical_bound(model):
    """Gaussian roads (random_amplitudes=True, |c_k|^2 exponential): over one period the weighted mean
    square is sum_k w_k |c_k|^2 / E|c_k|^2 with w_k = |W H|^2 A_k^2 / 2, so its relative std is exactly
    sqrt(sum w_k^2) / sum w_k = 1 / sqrt(B_e T).  Eight seeds: each within 4 sigma of the expected
    value, and their sample std within [0.4, 2] sigma (chi distribution with 7 degrees of freedom:
    outside with probability < 1 %)."""
    psd = thesis_smooth_road()
    ratios = []
    for seed in range(8):
        road = synthesize_road(psd, 960.0, 0.02, 100 + seed, 0.01, 10.0, random_amplitudes=True)
        sim = simulate_road(model, road, V, FS, 50.0, 8.0)
        met, _ = _comfort(sim)
        f = V * road.n_k
        w = np.abs(comfort.digital_response('Wk', f, FS) * model.modal.frf(2 * np.pi * f)['a_s']) ** 2 \
            * psd.G_d(road.n_k) / 960.0                 # |W H|^2 G_d dn = E of each term
        sigma = math.sqrt(np.sum(w ** 2)) / np.sum(w)
        ratios.append(met.a_w ** 2 / np.sum(w))
    ratios = np.array(ratios)
    assert 0.03 < sigma < 0.06                          # 1 / sqrt(B_e T) with B_e ~ 10 Hz, T = 50 s
    assert np.all(np.abs(ratios - 1) < 4 * sigma), ratios
    assert 0.4 * sigma < np.std(ratios, ddof=1) < 2.0 * sigma, (np.std(ratios, ddof=1), sigma)




# ---------------------------------------------------------------- the estimators

def test_sliding_mean_square_equals_numpy_over_many_wraps():
    """Against the direct mean of the last n squares, sample by sample across 7 wraps of the ring
    buffer (the running sum is recomputed once per wrap, so rounding stays at 1e-15)."""
    from ros2_tire_ride.model.statistics import SlidingMeanSquare
    rng = np.random.default_rng(3)
    y = rng.normal(size=(70, 2)) * [1.0, 1e4]
    sm = SlidingMeanSquare(10, 2)
    for k in range(y.shape[0]):
        sm.update(y[k])
        want = np.mean(y[max(0, k - 9):k + 1] ** 2, axis=0)
        np.testing.assert_allclose(sm.mean_square, want, rtol=1e-13)
    np.testing.assert_array_equal(sm.samples(), y[-10:] ** 2)
    with pytest.raises(ValueError):
        SlidingMeanSquare(0, 1)


def test_exponential_mean_square_closed_form():
    """m_k = (1 - alpha) m_{k-1} + alpha y^2 from m_0 = y_0^2: for y^2 stepping 1 -> 4 at k = 1 the
    value after k steps is 4 - 3 (1 - alpha)^k, alpha = 1 - e^{-dt/tau}."""
    from ros2_tire_ride.model.statistics import ExponentialMeanSquare
    em = ExponentialMeanSquare(tau=0.5, dt=0.01, n_signals=1)
    em.update(np.array([1.0]))
    for _ in range(100):
        em.update(np.array([2.0]))
    alpha = 1 - math.exp(-0.01 / 0.5)
    assert em.mean_square[0] == pytest.approx(4 - 3 * (1 - alpha) ** 100, rel=1e-13)


def test_welch_psd_parseval_and_a_sinusoid():
    """The one-sided PSD integrates to the mean square (Parseval, Hann window: to the window's
    equivalent-noise bandwidth, 1.5 bins); a sinusoid of amplitude A gives A^2 / 2."""
    from ros2_tire_ride.model.statistics import welch_psd
    fs, n, f0, amp = 1000.0, 2 ** 16, 62.5, 0.3
    t = np.arange(n) / fs
    y = amp * np.sin(2 * np.pi * f0 * t) + np.random.default_rng(5).normal(scale=0.1, size=n)
    f, p, n_avg = welch_psd(y, fs, 4096)
    df = f[1] - f[0]
    assert n_avg == 31 and df == pytest.approx(fs / 4096)
    assert np.sum(p) * df == pytest.approx(np.mean(y ** 2), rel=0.02)
    line = np.abs(f - f0) <= 2 * df
    assert np.sum(p[line]) * df == pytest.approx(amp ** 2 / 2 + 4 * df * 2 * 0.01 / fs, rel=0.05)


def test_relative_std_of_band_limited_white_noise():
    """White noise of bandwidth B has B_e = B, so sigma / E(y^2) = 1 / sqrt(B T)."""
    from ros2_tire_ride.model.statistics import relative_std_of_mean_square
    df = 0.01
    psd = np.where(np.arange(0, 100, df) < 20.0, 3.0, 0.0)
    assert relative_std_of_mean_square(psd, df, 50.0) == pytest.approx(1 / math.sqrt(20.0 * 50.0), rel=1e-9)


def test_prediction_band_is_the_road_band_below_nyquist():
    assert prediction_band_hz(20.0, 0.01, 10.0, 2000.0) == (0.2, 200.0)
    assert prediction_band_hz(20.0, 0.01, 10.0, 200.0) == (0.2, 100.0)


def test_ride_prediction_a_w_is_predicted_a_w(model):
    """The spectral node's a_w (statistics.ride_prediction) and the comfort command's are one function."""
    from ros2_tire_ride.model.parameters import read_parameter_file
    from ros2_tire_ride.model.road import road_psd_from_model
    from ros2_tire_ride.model.statistics import ride_prediction

    from support import CONFIG
    values = read_parameter_file(CONFIG).values
    band, pred = ride_prediction(values, V)
    m = HybridModel.from_values(values, V)
    assert pred['a_w'] == predicted_a_w(m.modal, road_psd_from_model(values['road.model']), V, band)
    assert 0.05 < pred['a_w'] < 3.0


def test_ride_prediction_refuses_a_creeping_speed_by_name():
    """Below MIN_PREDICTION_SPEED the band v n_min .. v n_max shrinks to nothing and the temporal road PSD
    G_d(n)/v grows without bound: refused, naming the speed and the bound (it ran for minutes at 1e-6 m/s
    and stalled the spectral node); standing still (0) is the empty band, exactly zero."""
    from ros2_tire_ride.model.parameters import load_parameter_file
    from ros2_tire_ride.model.statistics import MIN_PREDICTION_SPEED, ride_prediction

    from support import CONFIG
    values = load_parameter_file(CONFIG)
    for v in (1e-9, 1e-6, 0.5 * MIN_PREDICTION_SPEED):
        with pytest.raises(ValueError, match=r'speed: .* m/s is below the 0.1 m/s'):
            ride_prediction(values, v)
    band, pred = ride_prediction(values, 0.0)
    assert band[1] <= band[0] and all(x == 0.0 for x in pred.values())
    band, pred = ride_prediction(values, MIN_PREDICTION_SPEED)
    assert band[1] > band[0] and pred['T_z'] > 0
