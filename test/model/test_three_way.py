"""Exact (ch. 5) vs Galerkin (sec. 4.2) vs finite elements (sec. 4.3): frequencies and mode shapes.

Three independent discretizations of the same hybrid quarter car: the cut-ring
boundary-value problem solved with exponentials (model/exact.py), the Fourier
Galerkin model (model/galerkin.py) and curved-beam finite elements from the
energies (model/fem.py).  Tolerances come from their known convergence:
Galerkin n = 40 is within 4.5e-4 of the exact frequencies (algebraic
convergence, ~n^-2, because of the point contact), FEM N = 144 within 7e-6
at rest and 7.3e-6 at omega_bar = 100 (h^3.5 at these meshes, docs/fem.md).
Expensive results are computed once per module.
"""
import json
import math

import numpy as np
import pytest

from ros2_tire_ride import cli
from ros2_tire_ride.model import exact, fem
from ros2_tire_ride.model.modes import compare_frequencies, mode_shapes
from ros2_tire_ride.model.parameters import HybridParameters, TireParameters, VehicleParameters

K, M_S = 18000.0, 200.0


def params(omega_bar):
    return HybridParameters(TireParameters(eta=0.0), VehicleParameters(m_s=M_S, m_w=30.0, k=K, c=0.0),
                            omega_bar)


_CACHE = {}


def cached(key, fn):
    if key not in _CACHE:
        _CACHE[key] = fn()
    return _CACHE[key]


def comparison(omega_bar):
    return cached(('cmp', omega_bar), lambda: compare_frequencies(params(omega_bar), 11, 40, 144))


def fem_w(omega_bar, n):
    return cached(('fem', omega_bar, n), lambda: fem.natural_frequencies(params(omega_bar), n, n_modes=11))


def exact_w(omega_bar, axial_jump='printed'):
    if omega_bar == 0.0 or axial_jump == 'printed':
        return np.array([m['exact'] for m in comparison(omega_bar)['modes']])
    return cached(('exact', omega_bar, axial_jump),
                  lambda: exact.natural_frequencies(params(omega_bar), axial_jump=axial_jump)[:11])


# ------------------------------------------------------------------ frequencies

@pytest.mark.parametrize('omega_bar', [0.0, 100.0])
def test_three_methods_agree(omega_bar):
    c = comparison(omega_bar)
    assert c['omega_bar'] == omega_bar and len(c['modes']) == 11
    eg = np.array([m['rel_error_galerkin'] for m in c['modes']])
    ef = np.array([m['rel_error_fem'] for m in c['modes']])
    # Galerkin n = 40: observed <= 4.5e-4 at both speeds (incl. the 2e-4 axial-jump offset of
    # mode 3 at omega_bar = 100, model/exact.py); tolerance 1e-3
    assert np.max(np.abs(eg)) < 1e-3
    # FEM N = 144: 6.8e-6 at rest, 2.0e-4 at omega_bar = 100 against the printed-(5.6) exact
    # solution (the FE model contains the momentum flux: 7.3e-6 against that one); 2.5e-4
    assert np.max(np.abs(ef)) < (2e-5 if omega_bar == 0.0 else 2.5e-4)
    for m in c['modes']:
        assert m['rel_error_galerkin'] == pytest.approx((m['galerkin'] - m['exact']) / m['exact'], rel=1e-12)
    if omega_bar == 0.0:
        # both are conforming Rayleigh-Ritz discretizations of a symmetric definite problem at
        # rest: upper bounds of every exact frequency (min-max principle)
        assert np.all(eg > 0) and np.all(ef > 0)


@pytest.mark.parametrize('omega_bar', [25.0, 50.0, 150.0, 300.0])
def test_exact_and_fem_agree_at_other_speeds(omega_bar):
    """Between and beyond the tabulated speeds: exact (consistent jump) vs FEM N = 144 and its
    h^4 Richardson extrapolate with N = 72.  Measured 6.3e-6..1.1e-5 and 1.8e-6..3.1e-6; the
    tolerances 2e-5 / 5e-6 are 25x / 100x inside the 5e-4 asked of the exact solution."""
    p = params(omega_bar)
    we = exact.natural_frequencies(p, n_modes=11, axial_jump='consistent', seeds='galerkin')
    w144 = fem.natural_frequencies(p, 144, n_modes=11)
    w72 = fem.natural_frequencies(p, 72, n_modes=11)
    assert we.size == w144.size == 11
    assert np.abs(w144 / we - 1).max() < 2e-5
    assert np.abs((16 * w144 - w72) / 15 / we - 1).max() < 5e-6


def test_compare_command_json(capsys):
    rc = cli.main(['compare', '--omega-bar', '100', '--json'])
    data = json.loads(capsys.readouterr().out)
    assert rc == 0 and data['omega_bar'] == 100.0 and len(data['modes']) == 11
    for got, want in zip(data['modes'], comparison(100.0)['modes']):
        assert set(got) >= {'exact', 'galerkin', 'fem', 'rel_error_galerkin', 'rel_error_fem'}
        for k in ('exact', 'galerkin', 'fem'):
            assert got[k] == pytest.approx(want[k], rel=1e-7)    # scan vs scan: brentq tolerance


def test_compare_command_text(capsys):
    rc = cli.main(['compare', '--omega-bar', '0', '--modes', '3', '--harmonics', '10', '--elements', '36'])
    out = capsys.readouterr().out.splitlines()
    assert rc == 0 and len(out) == 5 and out[2].split()[:2] == ['1', '8.3804']


@pytest.mark.parametrize('method, size', [('exact', []), ('galerkin', ['--harmonics', '10']),
                                          ('fem', ['--elements', '36'])])
def test_modes_shapes_option_matches_the_shapes_command(capsys, method, size):
    """``modes --shapes`` adds the shapes of the listed frequencies, the same as ``tire-ride shapes``."""
    argv = ['--method', method, *size, '--omega-bar', '100', '--json']
    assert cli.main(['modes', *argv, '--shapes', '--shape-modes', '3', '--points', '73']) == 0
    d = json.loads(capsys.readouterr().out)
    assert cli.main(['shapes', *argv, '--modes', '3', '--points', '73']) == 0
    ref = json.loads(capsys.readouterr().out)
    sh = d['shapes']
    assert len(sh['modes']) == 3 and sh['phi'] == pytest.approx(ref['phi'], abs=0)
    for m, r, w in zip(sh['modes'], ref['modes'], d['frequencies_rad_s']):
        assert m['omega_rad_s'] == pytest.approx(w, rel=1e-9) == r['omega_rad_s']
        for key in ('U', 'V', 'Z_u', 'X_u', 'Z_s'):      # FEM: ARPACK's random start, ~1e-14
            np.testing.assert_allclose(m[key], r[key], rtol=0, atol=1e-10)
        U, V = np.array(m['U']), np.array(m['V'])
        assert U[0] == pytest.approx(m['Z_u'], abs=1e-9) and V[-1] == pytest.approx(m['X_u'], abs=1e-9)


def _errors(omega_bar, meshes=(72, 144, 288)):
    we = exact_w(omega_bar, 'consistent')
    return [np.abs(fem_w(omega_bar, n) / we - 1) for n in meshes]


@pytest.mark.parametrize('omega_bar', [0.0, 100.0])
def test_richardson_extrapolation_of_fem(omega_bar):
    """(16 w_2N - w_N) / 15 removes the leading h^4 term: it must beat w_2N, and more so on finer meshes.

    The reference is the exact solution the FEM converges to (at omega_bar = 100 the one with
    the momentum flux in (5.6), model/fem.py), computed here to ~1e-8.  Measured largest
    errors: N = 144 6.8e-6 / 7.3e-6, extrapolate of 72/144 2.4e-6; N = 288 7.7e-7 / 8.3e-7,
    extrapolate of 144/288 4.0e-7 (per-mode orders of 2.2-3.9 leave the h^2 part of the
    error in the remainder).
    """
    we = exact_w(omega_bar, 'consistent')
    e72, e144, e288 = _errors(omega_bar)
    r1 = np.abs((16 * fem_w(omega_bar, 144) - fem_w(omega_bar, 72)) / 15 / we - 1)
    r2 = np.abs((16 * fem_w(omega_bar, 288) - fem_w(omega_bar, 144)) / 15 / we - 1)
    assert r1.max() < e144.max() / 2 and r2.max() < e288.max() / 1.5
    assert np.sqrt(np.mean(r1 ** 2)) < np.sqrt(np.mean(e144 ** 2)) / 2


def test_fem_converges_faster_than_second_order_toward_exact():
    """Every mode converges at least at O(h^2) (the issue's requirement), and at ~h^3.5 to N = 144.

    Per-mode observed orders 72/144: 2.6-3.8; 144/288: 2.2-3.9 (largest error 3.6, 3.1).
    """
    for ob in (0.0, 100.0):
        e72, e144, e288 = _errors(ob)
        assert np.all(e144 < e72 / 6) and np.all(e288 < e144 / 4.2)    # per mode > 2.58, > 2.07
        assert e72.max() / e144.max() > 10 and e144.max() / e288.max() > 7


# ------------------------------------------------------------------ mode shapes

def shapes(method, omega_bar, k=5):
    return cached(('shape', method, omega_bar), lambda: mode_shapes(params(omega_bar), method, k))


@pytest.mark.parametrize('omega_bar', [0.0, 100.0])
@pytest.mark.parametrize('method', ['exact', 'fem', 'galerkin'])
def test_sprung_mass_ratio_is_k_over_k_minus_ms_w2(method, omega_bar):
    """Eq. (5.19) / the Z_s row of every model: Z_s / Z_u = k / (k - m_s w^2), real.

    Exact and Galerkin: dense eigen/null-space solutions, round-off (1e-7 allows for the
    ill-conditioned cancellation in the row when |Z_s| << |Z_u|).  FEM at omega_bar > 0:
    shift-invert Arnoldi eigenvectors of the gyroscopic pencil with relative residual ~2e-8
    (next test), which gives up to ~2e-6 here; 1e-5.
    """
    rtol = 1e-5 if (method == 'fem' and omega_bar > 0) else 1e-7
    for s in shapes(method, omega_bar):
        want = K / (K - M_S * s.omega ** 2)
        if abs(s.Z_u) < 1e-6:            # antisymmetric mode at rest: no vertical hub motion
            assert omega_bar == 0.0 and abs(s.Z_s) < 1e-9
            continue
        assert s.Z_s / s.Z_u == pytest.approx(want, rel=rtol, abs=1e-12)


@pytest.mark.parametrize('method', ['exact', 'fem', 'galerkin'])
def test_shapes_are_normalised_and_satisfy_the_contact_constraint(method):
    for ob in (0.0, 100.0):
        for s in shapes(method, ob):
            assert np.max(np.abs(s.U)) <= 1.0 + 1e-9 and np.max(np.abs(s.U)) > 1.0 - 2e-4
            # contact point phi = pi (= -pi): Z_u = U(pi), X_u = V(pi)  (3.1)-(3.2)
            assert s.phi[0] == pytest.approx(-math.pi) and s.phi[-1] == pytest.approx(math.pi)
            for end in (0, -1):
                assert s.U[end] == pytest.approx(s.Z_u, abs=1e-9)
                assert s.V[end] == pytest.approx(s.X_u, abs=1e-9)


@pytest.mark.parametrize('omega_bar', [0.0, 100.0])
def test_exact_modes_satisfy_their_boundary_conditions(omega_bar):
    for s in shapes('exact', omega_bar):
        m = exact.mode_shape(params(omega_bar), s.omega)
        res = m.boundary_residuals()      # recomputed from U, V, independent of the matrix
        assert max(res.values()) < 1e-8, res
        r1, r2 = m.ode_residuals(np.linspace(-3.0, 3.0, 13))
        assert np.max(r1) < 1e-8 and np.max(r2) < 1e-8


@pytest.mark.parametrize('omega_bar', [0.0, 100.0])
def test_fem_modes_solve_their_eigenproblem(omega_bar):
    """(lambda^2 M + lambda G + K) q = 0 with lambda = j omega, relative to |K q|: at rest (eigsh) 3e-11 to
    9.6e-10 over eight start vectors (7.9e-10 with the one fem uses), at omega_bar = 100 (eigs on the
    linearised gyroscopic pencil) 1.0e-8; tolerance 1e-8 / 1e-6, ten times the worst seen (a 1e-9 bound
    failed once in a full run, when the start vector still came from ARPACK's running generator), while
    a wrong pair leaves a residual of order 1."""
    tol = 1e-8 if omega_bar == 0 else 1e-6
    model = cached(('fem-model', omega_bar), lambda: fem.assemble(params(omega_bar), 144))
    ms = fem.mode_shapes(model, n_modes=5)
    for i, w in enumerate(ms.omega):
        q = ms.q[:, i]
        lam = 1j * w
        r = (lam ** 2 * model.M + lam * model.G + model.K) @ q
        assert np.linalg.norm(r) < tol * np.linalg.norm(model.K @ q)
    # hub DOFs are the contact-node DOFs (constraint imposed exactly by elimination)
    np.testing.assert_array_equal(ms.Z_u, ms.q[model.dofs.Z_u])
    np.testing.assert_array_equal(ms.X_u, ms.q[model.dofs.X_u])


def _corr(a, b):
    return abs(np.vdot(a, b)) / (np.linalg.norm(a) * np.linalg.norm(b))


@pytest.mark.parametrize('omega_bar', [0.0, 100.0])
def test_exact_fem_and_galerkin_shapes_coincide(omega_bar):
    """U(phi) of exact vs FEM (on the FEM grid) and Galerkin: correlation > 0.999, same sign/phase.

    FEM N = 144 against the exact solution (printed (5.6)): frequencies within 6.8e-6 (2.0e-4 for
    mode 3 at omega_bar = 100, the momentum flux), the normalised shapes within 1.3e-3 of max |U|
    (4e-4 at rest; linear interpolation of the exact shape onto the FE grid adds ~4e-4), the hub
    amplitudes within 2.6e-4.  Tolerances 2-4x those.
    """
    fe = shapes('fem', omega_bar)
    ga = shapes('galerkin', omega_bar)
    for i, f in enumerate(fe):
        e = exact.mode_shape(params(omega_bar), shapes('exact', omega_bar)[i].omega, f.phi, normalize=None)
        assert f.omega == pytest.approx(e.omega, rel=2e-5 if (omega_bar == 0.0 or i != 2) else 3e-4)
        assert _corr(e.U, f.U) > 0.999 and _corr(e.V, f.V) > 0.999
        # after the common normalisation (U = +1 at the max of |U| with phi <= 0) the shapes
        # themselves agree, not only up to a complex factor
        ex = shapes('exact', omega_bar)[i]
        for part in (np.real, np.imag):
            assert np.max(np.abs(np.interp(f.phi, ex.phi, part(ex.U)) - part(f.U))) < 3e-3
            assert np.max(np.abs(np.interp(f.phi, ex.phi, part(ex.V)) - part(f.V))) < 3e-3
        assert abs(ex.X_u - f.X_u) < 6e-4 and abs(ex.Z_u - f.Z_u) < 6e-4
        g = ga[i]
        assert _corr(ex.U, g.U) > 0.999 and _corr(ex.V, g.V) > 0.999
        assert np.max(np.abs(ex.U - g.U)) < 0.01 and np.max(np.abs(ex.V - g.V)) < 0.01


def test_shapes_command_json(capsys):
    rc = cli.main(['shapes', '--method', 'fem', '--omega-bar', '100', '--elements', '72', '--modes', '3',
                   '--json'])
    data = json.loads(capsys.readouterr().out)
    assert rc == 0 and data['method'] == 'fem' and data['elements'] == 72 and len(data['modes']) == 3
    phi = np.array(data['phi'])
    for m in data['modes']:
        U = np.array([complex(*z) for z in m['U']])
        V = np.array([complex(*z) for z in m['V']])
        assert U.shape == V.shape == phi.shape and len(m['Z_s']) == 2
        assert np.max(np.abs(U)) == pytest.approx(1.0, abs=1e-6)    # tie rule: within 1e-7
        assert complex(*m['Z_u']) == pytest.approx(U[-1], abs=1e-12)
    rc = cli.main(['shapes', '--method', 'galerkin', '--harmonics', '10', '--modes', '2', '--points', '9'])
    out = capsys.readouterr().out.splitlines()
    assert rc == 0 and len(out) == 3 and 'Z_s/Z_u' in out[1]
