"""Road roughness of a longitudinal profile: IRI (ASTM E1926) and ISO 8608 class.

International Roughness Index from the golden quarter car of Sayers et al.
(World Bank Technical Papers 45 and 46, 1986) as ASTM E1926 computes it, and
the ISO 8608:2016 class from a Welch displacement PSD; :class:`RoughnessAccumulator`
gives the same per-segment numbers from a stream of road samples (the spectral
node's ``road/roughness``).  Pure numpy/scipy, SI units.  Derivation, closed
form, conventions and references: ``docs/roughness.md``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy import signal

from .road import ISO8608_CLASS_UPPER_LIMITS_M3, ISO8608_N0, iso8608_class

__all__ = [
    'GoldenCar', 'GOLDEN_CAR', 'BASE_LENGTH', 'INIT_LENGTH', 'DEFAULT_RESAMPLE_DX', 'MAX_SEGMENTS', 'MAX_STEP_M',
    'drive_starts', 'profile_finite',
    'ISO8608_BAND', 'ISO8608_CLASS_UPPER_LIMITS_M3', 'WELCH_MIN_BIN',
    'golden_car_state_space', 'golden_car_discrete', 'golden_car_frequency_response',
    'sinusoid_iri', 'base_samples', 'IRIResult', 'iri', 'iri_segments', 'resample_profile', 'profile_roughness',
    'iso8608_class', 'iso8608_fit', 'RoughnessSegment', 'RoughnessAccumulator',
]


@dataclass(frozen=True)
class GoldenCar:
    """Reference quarter car of the IRI (Sayers et al. 1986, TP 46; ASTM E1926).

    Parameters per unit sprung mass, as TP 46 and ASTM E1926 define them:
    ``k1 = k_t/m_s`` (1/s^2), ``k2 = k_s/m_s`` (1/s^2), ``c = c_s/m_s`` (1/s),
    ``mu = m_u/m_s``; ``V`` the reference speed, 80 km/h, in m/s.  The
    unsprung-mass row of the state matrix carries ``k_t/m_u = k1/mu``.
    """

    k1: float = 653.0
    k2: float = 63.3
    c: float = 6.0
    mu: float = 0.15
    V: float = 80.0 / 3.6


GOLDEN_CAR = GoldenCar()
#: Base length of the moving average of ASTM E1926 (m): the tyre's enveloping, applied when dx < 0.25 m.
BASE_LENGTH = 0.25
#: Length of profile whose mean slope initialises the quarter car (m), ASTM E1926 / TP 46.
INIT_LENGTH = 11.0
#: Spacing (m) at which :func:`profile_roughness` resamples an irregularly spaced profile.
DEFAULT_RESAMPLE_DX = 0.025
#: A forward step between two profile samples longer than this (m, four base lengths), and than two of the
#: stream's own sample spacings, is a hole, not road: the stream starts a new drive there rather than
#: interpolate a straight line over it (:func:`drive_starts`)
MAX_STEP_M = 1.0


def profile_finite(x, z) -> bool:
    """Whether distances ``x`` and elevations ``z`` are finite, and so are their sums: finite values whose
    arithmetic overflows (1e308 m) are refused with the non-finite ones (one sum each, not an elementwise test)."""
    return math.isfinite(float(np.sum(x))) and math.isfinite(float(np.sum(z)))


def drive_starts(x, last: float | None = None, spacing: float = 0.0) -> np.ndarray:
    """Indices of the samples of distances ``x`` (m; ``last`` the one before them) that start a new drive:
    the distance goes back (the source restarted, the road was replaced, a bag loops) or jumps forward by
    more than :data:`MAX_STEP_M` and more than twice the stream's sample ``spacing`` (m: speed x sample
    period; a coarse stream, 10 Hz at 19.2 m/s, is not a hole at every sample) - a hole in the data."""
    x = np.asarray(x, float)
    spacing = abs(float(spacing)) if math.isfinite(spacing) else 0.0
    prev = np.concatenate([[x[0] if last is None else last], x[:-1]]) if x.size else x
    return np.flatnonzero((x < prev) | (x - prev > max(MAX_STEP_M, 2.0 * spacing)))
#: ISO 8608 band of the PSD classification, cycle/m.
ISO8608_BAND = (0.011, 2.83)
#: Lowest Welch bin index (n * segment length) used in the ISO 8608 fit (Hann bias <= 1/m^2 = 1.6 %).
WELCH_MIN_BIN = 8
_UNIFORM_RTOL = 1e-6
#: Most segments one profile is split into (1000 km in 1-m segments): each is a report of its own.
MAX_SEGMENTS = 1_000_000
_COV_MAX_LAG = 64


def _positive(name: str, v) -> float:
    v = float(v)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f'{name}: {v!r} must be finite and > 0')
    return v


def _profile(z) -> np.ndarray:
    z = np.asarray(z, dtype=float)
    if z.ndim != 1:
        raise ValueError(f'z: expected a 1-D array of elevations (m), got shape {z.shape}')
    if not math.isfinite(float(np.sum(z))):       # any nan/inf makes the sum non-finite
        raise ValueError('z: elevations must be finite')
    return z


# ---------------------------------------------------------------------------
# Golden car
# ---------------------------------------------------------------------------

def golden_car_state_space(car: GoldenCar = GOLDEN_CAR):
    """Continuous state space ``(A, B, C)`` of the golden car (ASTM E1926, Sayers TP 46).

    ``x' = A x + B u``, ``y = C x``.  The same matrices serve two readings:

    * elevation form: ``x = [z_s, dz_s/dt, z_u, dz_u/dt]``, ``u`` the (smoothed)
      profile elevation under the tyre, ``y = C x = dz_s/dt - dz_u/dt``
      (m/s) after differentiation -- see below;
    * slope form (what ASTM E1926 runs, ``Z1..Z4``): every variable replaced by
      its derivative in distance, ``x = [dz_s/dx, d/dt(dz_s/dx), dz_u/dx,
      d/dt(dz_u/dx)]``, ``u`` the slope of the smoothed profile (m/m) and
      ``y = C x = x1 - x3 = (dz_s/dt - dz_u/dt) / V`` (m/m), whose mean absolute
      value is the IRI (x 1000 for m/km).

    ``C = [1, 0, -1, 0]``.
    """
    k1, k2, c, mu = car.k1, car.k2, car.c, car.mu
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-k2, -c, k2, c],
                  [0.0, 0.0, 0.0, 1.0],
                  [k2 / mu, c / mu, -(k1 + k2) / mu, -c / mu]])
    B = np.array([0.0, 0.0, 0.0, k1 / mu])
    C = np.array([1.0, 0.0, -1.0, 0.0])
    return A, B, C


def golden_car_discrete(dx_m: float, speed_m_s: float | None = None, car: GoldenCar = GOLDEN_CAR):
    """ASTM E1926's ``ST`` (4x4) and ``PR`` (4) for the step ``dt = dx / V`` (zero-order hold).

    ``x_{i+1} = ST x_i + PR u_i`` is the exact solution of the continuous model
    over one sample interval with the input slope ``u_i`` held constant:
    ``ST = expm(A dt)``, ``PR = A^-1 (ST - I) B`` (A is invertible:
    ``det A = k1 k2 / mu``).  Reproduces the coefficients Sayers et al. (TP 46)
    tabulate for dx = 0.05 and 0.25 m (test_roughness.py).
    """
    V = car.V if speed_m_s is None else _positive('speed_m_s', speed_m_s)
    dt = _positive('dx_m', dx_m) / V
    A, B, _ = golden_car_state_space(car)
    ST = scipy.linalg.expm(A * dt)
    PR = np.linalg.solve(A, (ST - np.eye(4)) @ B)
    return ST, PR


def golden_car_frequency_response(n_cycle_per_m, speed_m_s: float | None = None,
                                  car: GoldenCar = GOLDEN_CAR):
    """Continuous steady-state response H of the golden car, slope in -> ``x1 - x3`` out.

    ``H(s) = -k1 s^2 / Delta(s)``, ``Delta(s) = mu s^4 + (1 + mu) c s^3
    + (k1 + (1 + mu) k2) s^2 + k1 c s + k1 k2``, at ``s = j 2 pi V n`` for the
    spatial frequencies ``n`` (cycle/m) (docs/roughness.md, eq. 3).  Complex,
    dimensionless (m/m per m/m).  No moving average and no sampling included.
    """
    V = car.V if speed_m_s is None else _positive('speed_m_s', speed_m_s)
    s = 2j * math.pi * V * np.asarray(n_cycle_per_m, dtype=float)
    k1, k2, c, mu = car.k1, car.k2, car.c, car.mu
    delta = (((mu * s + (1 + mu) * c) * s + (k1 + (1 + mu) * k2)) * s + k1 * c) * s + k1 * k2
    return -k1 * s * s / delta


def sinusoid_iri(amplitude_m, wavelength_m, base_length_m: float = BASE_LENGTH,
                 speed_m_s: float | None = None, car: GoldenCar = GOLDEN_CAR):
    """Closed-form steady-state IRI (m/km) of the profile ``z = A sin(2 pi x / lambda)``.

    ``IRI = 1000 (2/pi) A (2 pi/lambda) |sinc(b/lambda)| |H(j 2 pi V/lambda)|`` with
    ``sinc(t) = sin(pi t)/(pi t)`` the moving average of base ``b`` and H
    :func:`golden_car_frequency_response` (docs/roughness.md, eq. 5): the
    continuous model, i.e. the limit dx -> 0 of the sampled computation.
    ``base_length_m = 0`` for no moving average.
    """
    A = np.asarray(amplitude_m, dtype=float)
    lam = np.asarray(wavelength_m, dtype=float)
    n = 1.0 / lam
    ma = np.abs(np.sinc(base_length_m * n))
    return 1000.0 * (2.0 / math.pi) * np.abs(A) * 2 * math.pi * n * ma * np.abs(
        golden_car_frequency_response(n, speed_m_s, car))


# ---------------------------------------------------------------------------
# IRI
# ---------------------------------------------------------------------------

def base_samples(dx_m: float) -> int:
    """Samples ``k`` of the 250 mm moving average: ``max(1, nint(BASE_LENGTH / dx))`` (ASTM E1926).

    Half-way cases round up (Fortran NINT; e.g. dx = 0.1 m gives k = 3), with a
    1e-9 allowance for the representation of dx.  ``k = 1`` (no smoothing)
    whenever BASE_LENGTH / dx < 1.5, i.e. dx > 1/6 m; the base length actually
    used is ``k dx`` (25 mm: k = 10, exactly 0.25 m).
    """
    r = BASE_LENGTH / _positive('dx_m', dx_m)
    return max(1, int(math.floor(r + 0.5 + 1e-9)))


@dataclass(frozen=True, eq=False)
class IRIResult:
    """Result of :func:`iri` on one profile.

    ``iri_m_per_km``: mean rectified slope x 1000 over the whole run.
    ``rectified_slope``: ``RS_i = |x1 - x3|`` (m/m) after each interval i = 0..M-1,
    ``M = N - k``; interval i spans ``[x0 + i dx, x0 + (i + 1) dx]``
    (:attr:`x_start_m`, :attr:`x_end_m`).  ``base_samples`` k of the moving
    average, ``init_slope`` the 11 m slope that set the initial state,
    ``init_samples`` the index of the profile point it was taken to.
    """

    iri_m_per_km: float
    rectified_slope: np.ndarray = field(repr=False)
    dx_m: float
    speed_m_s: float
    base_samples: int
    init_slope: float
    init_samples: int
    x0_m: float = 0.0

    @property
    def n_intervals(self) -> int:
        return int(self.rectified_slope.size)

    @property
    def length_m(self) -> float:
        """Distance covered by the intervals, ``M dx`` (m)."""
        return self.n_intervals * self.dx_m

    @property
    def x_start_m(self) -> np.ndarray:
        """Start of each interval, m."""
        return self.x0_m + np.arange(self.n_intervals) * self.dx_m

    @property
    def x_end_m(self) -> np.ndarray:
        """End of each interval (where RS_i is evaluated), m."""
        return self.x0_m + np.arange(1, self.n_intervals + 1) * self.dx_m


_BLOCK = 64            # samples per lifted block (the GEMM's inner size; 32..128 within 20 %)
_CHUNK_BLOCKS = 512    # blocks per pass over the profile (a 256 kB chunk stays in cache)


@dataclass(frozen=True, eq=False)
class _Lifted:
    """The one-step recursion ``x_{i+1} = ST x_i + PR u_i``, ``y_i = C x_{i+1}`` lifted to blocks of L.

    For a block starting in state X with inputs u_0..u_{L-1}:
    ``y_j = sum_{i<=j} C ST^(j-i) PR u_i + C ST^(j+1) X`` (rows of ``T`` and ``O``),
    and the next block starts in ``F X + sum_i ST^(L-1-i) PR u_i`` (``F = ST^L``,
    rows of ``Wb``).  The block-to-block recursion runs in the modal
    coordinates of ST (``F = V diag(lambda^L) V^-1``) as real lfilter passes.
    ``TT = T^T / (k dx)`` and ``Wk = Wb / (k dx)`` take the elevation differences
    ``z_{i+k} - z_i`` directly (the 1/(k dx) of the smoothed slope folded in).
    """

    TT: np.ndarray      # (L, L)
    Wk: np.ndarray      # (L, 4)
    OT: np.ndarray      # (4, L): O transposed, O[j] = C ST^(j+1)
    modes: tuple        # (mu = lambda^L, real 2 x 4 map of the mode's input, real 2 x 4 map to X) per mode
    P: np.ndarray       # (L + 1, 4, 4): ST^r, r = 0..L (the state after a partial block, streaming)


_LIFTED_CACHE: dict = {}


def _lifted(dx: float, speed: float, car: GoldenCar) -> _Lifted:
    key = (dx, speed, car)
    hit = _LIFTED_CACHE.get(key)
    if hit is not None:
        return hit
    ST, PR = golden_car_discrete(dx, speed, car)
    _, _, C = golden_car_state_space(car)
    L = _BLOCK
    powers = [np.eye(4)]
    for _ in range(L):
        powers.append(ST @ powers[-1])
    markov = np.array([C @ powers[j] @ PR for j in range(L)])
    T = np.zeros((L, L))
    for j in range(L):
        T[j, : j + 1] = markov[j::-1]
    O = np.array([C @ powers[j + 1] for j in range(L)])
    Wb = np.array([powers[L - 1 - i] @ PR for i in range(L)])
    kdx = base_samples(dx) * dx
    lam, V = np.linalg.eig(ST)
    Vinv = np.linalg.inv(V)
    modes = []
    for j, lj in enumerate(lam):
        if abs(lj.imag) <= 1e-12 * abs(lj):           # real mode: q = Vinv[j] X, X += q V[:, j]
            modes.append((complex(lj.real ** L), np.vstack([Vinv[j].real, np.zeros(4)]),
                          np.vstack([V[:, j].real, np.zeros(4)])))
        elif lj.imag > 0:                              # pair: X += 2 Re(q V[:, j])
            modes.append((complex(lj ** L), np.vstack([Vinv[j].real, Vinv[j].imag]),
                          2.0 * np.vstack([V[:, j].real, -V[:, j].imag])))
    out = _Lifted(TT=np.ascontiguousarray(T.T) / kdx, Wk=Wb / kdx, OT=np.ascontiguousarray(O.T),
                  modes=tuple(modes), P=np.array(powers))
    if len(_LIFTED_CACHE) > 32:
        _LIFTED_CACHE.clear()
    _LIFTED_CACHE[key] = out
    return out


def _block_starts(E: np.ndarray, lf: _Lifted) -> np.ndarray:
    """States X_m at the block starts from rest: ``X_0 = 0``, ``X_{m+1} = F X_m + E_m``.

    Mode by mode, ``q_{m+1} = mu q_m + e_m`` with ``mu = lambda^L`` and
    ``e = (V^-1 E)_j``.  A complex mode is run as the real recursion
    ``1 / (1 - 2 Re(mu) z^-1 + |mu|^2 z^-2)`` on the real and imaginary parts of
    ``e_m - conj(mu) e_{m-1}`` (one lfilter call); its conjugate contributes
    the complex conjugate, hence ``X += 2 Re(q v)``.
    """
    nb = E.shape[0]
    X = np.zeros((nb, 4))
    for mu, to_mode, from_mode in lf.modes:
        e = E[:-1] @ to_mode.T                          # (nb - 1, 2): Re, Im of e_m
        if mu.imag == 0.0:
            q = signal.lfilter([1.0], [1.0, -mu.real], e[:, 0])[:, None] * np.array([1.0, 0.0])
        else:
            f = e.copy()                                # e_m - conj(mu) e_{m-1}
            f[1:, 0] -= mu.real * e[:-1, 0] + mu.imag * e[:-1, 1]
            f[1:, 1] -= mu.real * e[:-1, 1] - mu.imag * e[:-1, 0]
            q = signal.lfilter([1.0], [1.0, -2.0 * mu.real, abs(mu) ** 2], f, axis=0)
        X[1:] += q @ from_mode                          # q_m for m >= 1 (q_0 = 0)
    return X


def _rectified_response(z: np.ndarray, k: int, shift: float, lf: _Lifted):
    """(|y_i|, sum |y_i|), ``y_i = C x~_{i+1}``, ``u_i = (z_{i+k} - z_i - shift)/(k dx)``, ``x~_0 = 0``.

    ``shift = s0 k dx``, i = 0..N-k-1.  Vectorised, no loop per sample: blocks of
    L = 64 samples, two passes over cache-sized chunks.  Pass 1: the zero-state outputs and the
    block-end states of every block by two matrix products; then the block-start
    states by lfilter over the blocks; pass 2: their free response by a second
    matrix product, added, rectified and summed while the chunk is in cache.
    """
    L = _BLOCK
    M = z.size - k
    nb = -(-M // L)
    out = np.empty(nb * L)
    E = np.empty((nb, 4))
    cb = _CHUNK_BLOCKS
    w = np.empty(cb * L)
    for b0 in range(0, nb, cb):                                  # pass 1
        b1 = min(nb, b0 + cb)
        i0, i1 = b0 * L, min(M, b1 * L)
        n = i1 - i0
        wc = w[: (b1 - b0) * L]
        np.subtract(z[i0 + k:i1 + k], z[i0:i1], out=wc[:n])
        wc[:n] -= shift
        wc[n:] = 0.0                                             # padding after the end
        U = wc.reshape(-1, L)
        np.matmul(U, lf.TT, out=out[b0 * L:b1 * L].reshape(-1, L))
        np.matmul(U, lf.Wk, out=E[b0:b1])
    X = _block_starts(E, lf)
    tmp = np.empty((cb, L))
    total = 0.0
    for b0 in range(0, nb, cb):                                  # pass 2
        b1 = min(nb, b0 + cb)
        Y = out[b0 * L:b1 * L].reshape(-1, L)
        t = tmp[: b1 - b0]
        np.matmul(X[b0:b1], lf.OT, out=t)
        Y += t
        np.abs(Y, out=Y)
        if b1 * L > M:
            Y.ravel()[M - b0 * L:] = 0.0                         # the padding
        total += float(Y.sum())
    return out[:M], total


def _response_from(d: np.ndarray, X0: np.ndarray, lf: _Lifted):
    """(y_i, state after the last interval) of the recursion from state ``X0`` for the inputs ``d``.

    ``d_i = z_{i+k} - z_i - shift`` (the elevation differences of :func:`_rectified_response`),
    ``y_i = C x~_{i+1}``; the streaming form of the same lifted recursion (blocks of
    L = 64 by matrix products, the block starts by lfilter in the modal coordinates),
    started from ``X0`` instead of rest and returning the state after ``d``'s last
    interval, so that a profile fed in pieces runs one recursion.  Pieces of at
    most 512 blocks; no loop per sample.
    """
    L = _BLOCK
    M = d.size
    piece = _CHUNK_BLOCKS * L
    y = np.empty(M)
    X = np.asarray(X0, dtype=float)
    for p0 in range(0, M, piece):
        p1 = min(M, p0 + piece)
        m = p1 - p0
        nb = -(-m // L)
        U = np.zeros((nb, L))
        U.ravel()[:m] = d[p0:p1]
        Y = U @ lf.TT                                           # zero-state outputs per block
        if nb == 1:
            starts = X[None, :]
        else:
            # block starts S_0 = X, S_{b+1} = F S_b + E_b: _block_starts of [X, E_0, E_1, ...] from rest
            starts = _block_starts(np.vstack([X[None, :], U[:-1] @ lf.Wk, np.zeros((1, 4))]), lf)[1:]
        Y += starts @ lf.OT                                     # free response of the block starts
        y[p0:p1] = Y.ravel()[:m]
        r = m - (nb - 1) * L                                    # inputs in the last block, 1..L
        X = lf.P[r] @ starts[-1] + U[-1, :r] @ lf.Wk[L - r:]
    return y, X


def iri(z, dx, speed=GOLDEN_CAR.V, *, x0_m: float = 0.0, car: GoldenCar = GOLDEN_CAR) -> IRIResult:
    """International Roughness Index of the uniformly sampled profile ``z`` (m), spacing ``dx`` (m).

    ASTM E1926 / Sayers et al. (TP 46): the slope of the 250 mm moving average
    of the profile (:func:`base_samples`), ``(Y_{i+k} - Y_i) / (k dx)``, held
    over each interval drives the golden car at ``speed`` (80 km/h) through the
    exact one-step matrices :func:`golden_car_discrete`; RS_i = |x1 - x3| after
    each interval and IRI = 1000 mean(RS) in m/km.

    Initialisation (ASTM E1926, TP 46): ``x = [s0, 0, s0, 0]`` with ``s0`` the
    mean slope of the first 11 m, ``(Y_a - Y_0) / (a dx)``, ``a = nint(11 / dx)``
    (the whole profile if shorter).  The standard divides by 11; dividing by
    ``a dx`` is the same whenever 11/dx is an integer and keeps a
    constant-slope road exactly at rest otherwise.  That state is the
    equilibrium for the input slope s0, so the recursion is run for
    ``x - [s0, 0, s0, 0]`` from rest with input ``u - s0``, vectorised (blocks
    of 64 samples by matrix products, the block starts by ``scipy.signal.lfilter``;
    no loop per sample; docs/roughness.md sec. 5).
    """
    z = _profile(z)
    dx = _positive('dx', dx)
    speed = _positive('speed', speed)
    k = base_samples(dx)
    N = z.size
    if N < k + 1 or N < 2:
        raise ValueError(f'z: {N} samples are too few; the {k}-sample moving average needs at '
                         f'least {max(k + 1, 2)}')
    a = min(int(math.floor(INIT_LENGTH / dx + 0.5 + 1e-9)), N - 1)
    s0 = float((z[a] - z[0]) / (a * dx))
    rs, total = _rectified_response(z, k, s0 * k * dx, _lifted(dx, speed, car))
    return IRIResult(iri_m_per_km=1000.0 * total / rs.size, rectified_slope=rs, dx_m=dx,
                     speed_m_s=speed, base_samples=k, init_slope=s0, init_samples=a, x0_m=float(x0_m))


def _segment_iso(z: np.ndarray, dx: float) -> dict:
    """ISO 8608 values of one segment's elevations: class ('' without a fit), G_d(n0), the fit, the error."""
    try:
        fit = iso8608_fit(z, dx)
    except ValueError as e:
        return {'iso8608_class': '', 'gd_n0_m3': math.nan, 'iso8608': None, 'iso8608_error': str(e)}
    return {'iso8608_class': fit['class'], 'gd_n0_m3': fit['gd_n0_m3'], 'iso8608': fit, 'iso8608_error': None}


def _segments_from(result: IRIResult, segment_m: float, z: np.ndarray | None = None) -> list[dict]:
    seg = _positive('segment_m', segment_m)
    rs, dx, M = result.rectified_slope, result.dx_m, result.n_intervals
    n_seg = math.floor((M - 0.5) * dx / seg) + 1 if M else 0
    if n_seg > MAX_SEGMENTS:                   # before bincount allocates them
        raise ValueError(f'segment_m: {seg:g} m over {M * dx:g} m of profile is {n_seg:.4g} segments; allowed at '
                         f'most {MAX_SEGMENTS:.0e}')
    # interval i belongs to the segment holding its midpoint (i + 1/2) dx
    idx = np.floor((np.arange(M) + 0.5) * dx / seg).astype(np.int64)
    counts = np.bincount(idx)
    sums = np.bincount(idx, weights=rs)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    out = []
    for j in np.flatnonzero(counts):
        i0, n = int(first[j]), int(counts[j])
        d = {'start_m': result.x0_m + i0 * dx,
             'end_m': result.x0_m + (i0 + n) * dx,
             'iri_m_per_km': 1000.0 * float(sums[j]) / n}
        if z is not None:                      # the segment's profile: its intervals' n + 1 points
            d.update(_segment_iso(z[i0:i0 + n + 1], dx))
        out.append(d)
    return out


def iri_segments(z, dx, segment_m: float = 100.0, *, speed=GOLDEN_CAR.V, x0_m: float = 0.0,
                 car: GoldenCar = GOLDEN_CAR, iso: bool = False) -> list[dict]:
    """IRI per segment of one run over the whole profile (as profilers report).

    The rectified slope of :func:`iri` (one run, initialised once at the start)
    is averaged over the intervals of each segment ``[x0 + j S, x0 + (j+1) S)``
    (an interval belongs to the segment holding its midpoint).  Each dict has
    ``start_m`` and ``end_m`` (the true extent of its intervals; the last,
    incomplete segment ends where the profile's intervals end, ``x0 + (N - k) dx``)
    and ``iri_m_per_km``.  The whole-profile IRI is the length-weighted mean
    of the segments.  With ``iso``, also the segment's ISO 8608 values
    (:func:`iso8608_fit` on its n + 1 profile points ``z[i0 : i0 + n + 1]``):
    ``iso8608_class`` ('' when the fit fails), ``gd_n0_m3`` (NaN then),
    ``iso8608`` (the fit or None) and ``iso8608_error``; what
    :class:`RoughnessAccumulator` reports per completed segment.
    """
    z = _profile(z)
    return _segments_from(iri(z, dx, speed, x0_m=x0_m, car=car), segment_m, z if iso else None)


def resample_profile(x, z, dx: float = DEFAULT_RESAMPLE_DX):
    """``(grid, elevations)``: the profile ``(x, z)`` (x increasing) linearly interpolated on ``x0 + j dx``.

    ``x0 = x[0]``, up to the last sample (``j <= (x[-1] - x0) / dx + 1e-9``); what
    :func:`profile_roughness` does to an irregular profile and
    :class:`RoughnessAccumulator` to every stream (the same grid expression, so
    the same numbers).  A sample lying on the grid keeps its elevation.
    """
    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    dx = _positive('dx', dx)
    n = int(math.floor((x[-1] - x[0]) / dx + 1e-9)) + 1
    grid = x[0] + np.arange(n) * dx
    return grid, np.interp(grid, x, z)


def profile_roughness(x, z, segment_m: float = 100.0, resample_dx: float | None = None, *,
                      speed=GOLDEN_CAR.V, iso: bool = True, force_resample: bool = False,
                      segment_iso: bool = False) -> dict:
    """IRI (whole and per segment) and ISO 8608 class of a profile given as ``(x, z)`` (m).

    ``x`` strictly increasing.  If its spacing varies by more than 1e-6
    (relative), or with ``force_resample``, the profile is resampled by linear
    interpolation on ``x0 + j * resample_dx`` (:func:`resample_profile`; default
    :data:`DEFAULT_RESAMPLE_DX` = 25 mm, fine enough that the 250 mm moving
    average, not the resampling, sets the resolution) up to the last sample, and
    ``resampled_dx_m`` says so; for a uniform profile it is None and
    ``resample_dx`` is not used.  ``force_resample`` gives what
    :class:`RoughnessAccumulator` computes from the same samples.  ``iso8608``
    holds :func:`iso8608_fit` (None, with ``iso8608_error``, if the profile is
    too short for it, or ``iso=False``); ``segment_iso`` adds each segment's
    ISO 8608 values (:func:`iri_segments` ``iso``).
    """
    x = np.asarray(x, dtype=float)
    z = _profile(z)
    if x.shape != z.shape:
        raise ValueError(f'x, z: {x.size} distances but {z.size} elevations')
    if x.size < 2 or not np.all(np.isfinite(x)):
        raise ValueError('x: need at least 2 finite distances')
    d = np.diff(x)
    if np.any(d <= 0):
        k = int(np.argmax(d <= 0)) + 1
        raise ValueError(f'x: distance {x[k]:g} m (index {k}) is not greater than the previous '
                         f'{x[k - 1]:g} m; distances must increase strictly')
    if x[-1] - x[0] < INIT_LENGTH:            # (a 1-m profile was rated IRI 0)
        raise ValueError(f'the profile spans {x[-1] - x[0]:g} m; the IRI needs at least {INIT_LENGTH:g} m '
                         '(the golden car starts on its first 11 m, ASTM E1926)')
    mean_dx = (x[-1] - x[0]) / (x.size - 1)
    resampled = None
    if force_resample or (d.max() - d.min()) > _UNIFORM_RTOL * mean_dx:
        rdx = DEFAULT_RESAMPLE_DX if resample_dx is None else _positive('resample_dx', resample_dx)
        _, z = resample_profile(x, z, rdx)
        dx = rdx
        resampled = rdx
    else:
        dx = mean_dx
    res = iri(z, dx, speed, x0_m=float(x[0]))
    out = {'iri_m_per_km': res.iri_m_per_km, 'segments': _segments_from(res, segment_m, z if segment_iso else None),
           'dx_m': dx, 'resampled_dx_m': resampled, 'n_samples': int(z.size),
           'start_m': float(x[0]), 'end_m': float(x[0] + (z.size - 1) * dx),
           'base_samples': res.base_samples, 'iso8608': None, 'iso8608_error': None}
    if iso:
        try:
            out['iso8608'] = iso8608_fit(z, dx)
        except ValueError as e:
            out['iso8608_error'] = str(e)
    return out


# ---------------------------------------------------------------------------
# ISO 8608
# ---------------------------------------------------------------------------

def _third_octave_bands(lo: float, hi: float, n0: float):
    """(centre, lower edge, upper edge) of third-octave bands n0 2^(j/3) lying inside [lo, hi]."""
    j = np.arange(math.floor(3 * math.log2(lo / n0)) - 1, math.ceil(3 * math.log2(hi / n0)) + 2)
    c = n0 * 2.0 ** (j / 3.0)
    lo_e, hi_e = c * 2 ** (-1 / 6), c * 2 ** (1 / 6)
    keep = (lo_e >= lo * (1 - 1e-12)) & (hi_e <= hi * (1 + 1e-12))
    return c[keep], lo_e[keep], hi_e[keep]


def _welch_bin_correlation(window: np.ndarray, step: int, K: int, max_lag: int) -> np.ndarray:
    """Relative covariance R(l) of two Welch-averaged bins l apart (locally white, Gaussian).

    ``R(l) = (1/K) sum_{|j|<K} (1 - |j|/K) |c_{jD}(l)|^2`` with
    ``c_d(l) = sum_n w_n w_{n+d} e^{-j 2 pi l n / N} / sum_n w_n^2`` (segment
    step D).  R(0) is the relative variance of one averaged bin.
    """
    N = window.size
    norm = float(np.sum(window * window))
    R = np.zeros(max_lag + 1)
    for j in range(0, K):
        d = j * step
        if d >= N:
            break
        prod = window[: N - d] * window[d:]
        c = np.fft.fft(prod, n=N)[: max_lag + 1] / norm
        wgt = (1.0 if j == 0 else 2.0) * (1.0 - j / K)
        R += wgt * np.abs(c) ** 2
    return R / K


def iso8608_fit(z, dx, n0: float = ISO8608_N0, *, nperseg: int | None = None,
                detrend: str = 'linear') -> dict:
    """ISO 8608 class of a uniformly sampled profile from its Welch displacement PSD.

    One-sided G_d(n) (m^3) by ``scipy.signal.welch`` (Hann, 50 % overlap,
    ``detrend`` per segment, default linear so that a grade does not leak).
    Segment: ``nperseg`` samples, default the smaller of N // 4 (at least 7
    averages) and the shortest even length that puts 0.011 cycle/m at bin 8,
    ``8 / (0.011 dx)``.
    Fit band: ISO 8608's [0.011, 2.83] cycle/m cut to what is resolved,
    ``[max(0.011, 8 / L_seg), min(2.83, 0.25 / dx)]`` (bin 8 and up: the Hann
    leakage bias on an n^-2 spectrum is 1/m^2 <= 1.6 %; half the Nyquist
    frequency and below).  Third-octave bands ``n0 2^(j/3)`` inside it with
    >= 2 bins are averaged; each band is placed at ``n_b = mean(n^-2)^(-1/2)``
    over its bins (so that its mean is unbiased for w = 2).  Least squares on
    ``log G_d = log G0 - w log(n/n0)``, equal weight per band, ``log`` values
    corrected for the bias -var/2 of the log of a noisy mean:

    * ``gd_n0_m3``: G0 with w = 2 (ISO 8608's classification), ``class`` from it;
    * ``gd_n0_m3_free`` and ``waviness``: both fitted.

    Standard errors from the Welch statistics (docs/roughness.md): the
    covariance of the band means for a Gaussian profile follows from the
    window, the overlap and the number of segments;
    ``gd_n0_rel_se`` (w = 2), ``gd_n0_free_rel_se``, ``waviness_se``.
    ``band_cycle_per_m`` is the fitted range (edges of the used bands),
    ``band_limits_cycle_per_m`` the resolvable limits.  Raises ValueError
    if fewer than 3 bands fit (profile too short or too coarse).
    """
    z = _profile(z)
    dx = _positive('dx', dx)
    n0 = _positive('n0', n0)
    N = z.size
    if nperseg is None:
        need = 2 * int(math.ceil(WELCH_MIN_BIN / (2 * ISO8608_BAND[0] * dx) - 1e-9))
        nperseg = min(need, N // 4 - (N // 4) % 2)
    nperseg = int(nperseg)
    if nperseg < 16 or nperseg > N:
        raise ValueError(f'z: {N} samples give a Welch segment of {nperseg} samples; need '
                         f'16 <= nperseg <= N (profile too short for an ISO 8608 fit)')
    step = nperseg - nperseg // 2
    K = (N - nperseg) // step + 1
    window = signal.get_window('hann', nperseg)
    n, G = signal.welch(z, fs=1.0 / dx, window=window, nperseg=nperseg, noverlap=nperseg - step,
                        detrend=detrend, scaling='density')
    dn = 1.0 / (nperseg * dx)
    lo = max(ISO8608_BAND[0], WELCH_MIN_BIN * dn)
    hi = min(ISO8608_BAND[1], 0.25 / dx)
    centres, lo_e, hi_e = _third_octave_bands(lo, hi, n0) if hi > lo else (np.array([]),) * 3
    bands = []
    for c, a, b in zip(centres, lo_e, hi_e):
        i0 = int(math.ceil(a / dn - 1e-9))
        i1 = int(math.ceil(b / dn - 1e-9))        # bins i0 .. i1-1: a <= n < b
        if i1 - i0 >= 2:
            bands.append((c, a, b, i0, i1))
    if len(bands) < 3:
        raise ValueError(f'z: only {len(bands)} third-octave band(s) of {n0:g} 2^(j/3) cycle/m fit '
                         f'between {lo:.4g} and {hi:.4g} cycle/m with >= 2 Welch bins (segment '
                         f'{nperseg * dx:g} m); need >= 3: the profile is too short or too coarse')
    nb = len(bands)
    v = np.array([np.mean(G[i0:i1]) for *_, i0, i1 in bands])
    if np.any(v <= 0):
        raise ValueError('z: a band of the PSD is zero (flat or constant-slope profile?); '
                         'no ISO 8608 class')
    n_eff = np.array([np.mean(n[i0:i1] ** -2.0) ** -0.5 for *_, i0, i1 in bands])
    # covariance of the log band means (relative covariance of the means, delta method)
    R = _welch_bin_correlation(window, step, K, _COV_MAX_LAG)
    S = np.zeros((nb, nb))
    for p, (*_, a0, a1) in enumerate(bands):
        ia = np.arange(a0, a1)
        ga = n[ia] ** -2.0
        for q in range(p, nb):
            b0, b1 = bands[q][3], bands[q][4]
            if b0 - (a1 - 1) > _COV_MAX_LAG:
                break
            ib = np.arange(b0, b1)
            gb = n[ib] ** -2.0
            lag = np.abs(ia[:, None] - ib[None, :])
            Rm = np.where(lag <= _COV_MAX_LAG, R[np.minimum(lag, _COV_MAX_LAG)], 0.0)
            S[p, q] = S[q, p] = float(ga @ Rm @ gb) / (ga.sum() * gb.sum())
    y = np.log(v) + 0.5 * np.diag(S)                 # E[log mean] = log E - var/2
    t = np.log(n_eff / n0)
    # w = 2: log G0 = mean(y + 2 t)
    log_g0 = float(np.mean(y + 2.0 * t))
    var_g0 = float(np.sum(S)) / nb ** 2
    # free waviness: y = log G0 - w t
    X = np.column_stack([np.ones(nb), -t])
    XtX_inv = np.linalg.inv(X.T @ X)
    beta = XtX_inv @ X.T @ y
    cov = XtX_inv @ X.T @ S @ X @ XtX_inv
    gd0 = math.exp(log_g0)
    return {
        'class': iso8608_class(gd0),
        'gd_n0_m3': gd0,
        'waviness': float(beta[1]),
        'gd_n0_m3_free': float(math.exp(beta[0])),
        'band_cycle_per_m': (float(bands[0][1]), float(bands[-1][2])),
        'n0': n0,
        'gd_n0_rel_se': math.sqrt(var_g0),
        'gd_n0_free_rel_se': math.sqrt(float(cov[0, 0])),
        'waviness_se': math.sqrt(float(cov[1, 1])),
        'band_limits_cycle_per_m': (lo, hi),
        'band_centres_cycle_per_m': np.array([b[0] for b in bands]),
        'band_n_eff_cycle_per_m': n_eff,
        'band_gd_m3': v,
        'band_bins': np.array([i1 - i0 for *_, i0, i1 in bands]),
        'segment_samples': nperseg,
        'segments': K,
        'resolution_cycle_per_m': dn,
    }


# ---------------------------------------------------------------------------
# Streaming
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class RoughnessSegment:
    """One completed segment of :class:`RoughnessAccumulator` (what ``road/roughness`` carries).

    ``index`` j of the segment ``[x0 + j S, x0 + (j+1) S)``; ``start_m``/``end_m``
    the extent of its intervals and ``iri_m_per_km`` their IRI, exactly as
    :func:`iri_segments`; ``iso8608_class`` ('' when the fit fails) and
    ``gd_n0_m3`` (m^3, NaN then) of :func:`iso8608_fit` on its ``n_intervals + 1``
    resampled points (``iso8608``: the whole fit, ``iso8608_error``: why none);
    ``running_iri_m_per_km`` the IRI of every completed segment since the start
    (``running_length_m`` = end_m - x0 of them); ``dx_m`` the distance interval;
    ``sample_index`` the index, in the arrays given to the :meth:`~RoughnessAccumulator.push`
    that returned it, of the sample whose arrival completed the segment.
    """

    index: int
    start_m: float
    end_m: float
    iri_m_per_km: float
    n_intervals: int
    iso8608_class: str
    gd_n0_m3: float
    running_iri_m_per_km: float
    running_length_m: float
    dx_m: float
    sample_index: int
    iso8608: dict | None = field(default=None, repr=False)
    iso8608_error: str | None = field(default=None, repr=False)

    def as_dict(self) -> dict:
        return {'index': self.index, 'start_m': self.start_m, 'end_m': self.end_m,
                'iri_m_per_km': self.iri_m_per_km, 'n_intervals': self.n_intervals,
                'iso8608_class': self.iso8608_class, 'gd_n0_m3': self.gd_n0_m3,
                'running_iri_m_per_km': self.running_iri_m_per_km, 'running_length_m': self.running_length_m,
                'dx_m': self.dx_m, 'sample_index': self.sample_index, 'iso8608_error': self.iso8608_error}


class RoughnessAccumulator:
    """IRI of a road stream, segment by segment, as the samples come (ASTM E1926; same numbers as in one piece).

    ``push(x, z)`` takes the next road samples in order, distances ``x`` (m,
    non-decreasing, continuing the previous push) and elevations ``z`` (m,
    finite), in chunks of any size (one sample too), and returns the
    :class:`RoughnessSegment` s completed by them.

    * **Distance interval.**  The stream is resampled on the fixed grid
      ``x0 + j dx`` (``x0`` the first sample's distance; ``dx`` default
      :data:`DEFAULT_RESAMPLE_DX` = 25 mm, ASTM E1926's usual interval) by
      linear interpolation between the samples around each grid point, exactly
      as :func:`profile_roughness` resamples an irregular profile
      (:func:`resample_profile`): a time-sampled stream is regular in distance
      only at constant speed, and at another spacing (e.g. 19.2 mm at 19.2 m/s
      and 1 kHz) it is interpolated too.  A grid point is made once a sample at
      or beyond it has arrived; samples on the grid keep their elevation.
      Samples that do not move on (``x`` equal to the previous one: standing
      still) are skipped; a distance that goes back raises ValueError
      (:meth:`reset` and start again).
    * **IRI.**  The golden-car recursion of :func:`iri` (the 250 mm moving
      average, :func:`base_samples`; the exact one-step matrices; blocks of 64
      intervals by matrix products, vectorised per chunk, no loop per sample)
      with its state carried from chunk to chunk.  It is initialised as
      :func:`iri` does, by the mean slope of the first 11 m
      (:data:`INIT_LENGTH`), so nothing is computed before 11 m of road have
      arrived.
    * **Segments** ``[x0 + j S, x0 + (j+1) S)``, S = ``segment_m`` (default
      100 m), intervals assigned by their midpoint as :func:`iri_segments`.  A
      segment is complete, and returned, when the first interval of the next
      one has been computed (the sample ~ k dx = 0.25 m past its end, or the one
      reaching 11 m for the segments before).  With it: the running IRI of all
      completed segments since the start and, with ``iso``, the ISO 8608 class
      and G_d(n0) of :func:`iso8608_fit` on the segment's points.  A 100-m
      segment resolves only part of the ISO 8608 band: Welch segments of
      N // 4 = 25 m put the lowest usable bin (8) at 0.32 cycle/m, so at 25 mm
      the fit covers the eight third-octave bands of 0.36-2.26 cycle/m
      (wavelengths 0.44-2.8 m) of ISO 8608's 0.011-2.83, and G_d(n0) at
      n0 = 0.1 cycle/m is the w = 2 extrapolation from there (standard error
      about 9 %, ``iso8608['gd_n0_rel_se']``); the class of a long profile
      (:func:`profile_roughness`, 1 km and more) is the better estimate.

    Fed a profile in any chunking, the segments equal
    :func:`iri_segments` / :func:`profile_roughness` (``force_resample=True``,
    ``resample_dx=dx``, ``segment_iso=True``) of the whole profile to rounding
    (tests: 1e-9).
    """

    def __init__(self, segment_m: float = 100.0, dx: float = DEFAULT_RESAMPLE_DX, *,
                 speed=GOLDEN_CAR.V, car: GoldenCar = GOLDEN_CAR, iso: bool = True):
        self.segment_m = _positive('segment_m', segment_m)
        self.dx = _positive('dx', dx)
        self.speed = _positive('speed', speed)
        self.car = car
        self.iso = bool(iso)
        self.k = base_samples(self.dx)
        self.init_samples = int(math.floor(INIT_LENGTH / self.dx + 0.5 + 1e-9))
        self._lf = _lifted(self.dx, self.speed, car)
        self.reset()

    def reset(self) -> None:
        """Forget the stream: the next sample starts a new profile (and waits for its 11 m again)."""
        self.x0_m: float | None = None
        self._x_last = self._z_last = None
        self.n_samples = 0                 # grid points made
        self._buf = np.empty(0)            # grid elevations from grid index _buf0 on
        self._buf0 = 0
        self.init_slope: float | None = None
        self._shift = 0.0
        self._X = np.zeros(4)
        self.n_intervals = 0               # intervals computed
        self._seg_index = None             # the current (incomplete) segment
        self._seg_i0 = 0
        self._seg_sum = 0.0
        self._seg_n = 0
        self._done_sum = 0.0               # rectified slope summed over the completed segments
        self._done_n = 0
        self.segments_completed = 0
        self.last_segment: RoughnessSegment | None = None

    # ---- read-outs
    @property
    def started(self) -> bool:
        """Whether the 11 m initial slope is known (intervals are being computed)."""
        return self.init_slope is not None

    @property
    def running_iri_m_per_km(self) -> float:
        """IRI of the completed segments since the start, m/km (NaN before the first)."""
        return 1000.0 * self._done_sum / self._done_n if self._done_n else math.nan

    @property
    def running_length_m(self) -> float:
        """Distance the running IRI covers, m."""
        return self._done_n * self.dx

    @property
    def last_distance_m(self) -> float | None:
        """Distance of the last sample taken, m (None before the first)."""
        return self._x_last

    @property
    def distance_m(self) -> float:
        """Distance covered by the intervals computed so far, m (the current segment's part included)."""
        return self.n_intervals * self.dx

    # ---- input
    def push(self, x, z) -> list[RoughnessSegment]:
        """Take the next samples (distances ``x`` m, elevations ``z`` m); the segments they complete."""
        x = np.asarray(x, dtype=float).ravel()
        z = np.asarray(z, dtype=float).ravel()
        if x.shape != z.shape:
            raise ValueError(f'x, z: {x.size} distances but {z.size} elevations')
        if x.size == 0:
            return []
        if not profile_finite(x, z):
            raise ValueError('x, z: distances and elevations must be finite, and their sums')
        if np.any(np.diff(x) < 0) or (self._x_last is not None and x[0] < self._x_last):
            raise ValueError('x: the distance goes back; reset() to start a new profile')
        idx = np.arange(x.size)
        if self.x0_m is None:              # the first sample is grid point 0
            self.x0_m = float(x[0])
            self._x_last, self._z_last = float(x[0]), float(z[0])
            self._buf = np.array([z[0]], dtype=float)
            self._buf0, self.n_samples = 0, 1
        prev = np.concatenate([[self._x_last], x[:-1]])
        moves = x > prev                   # not standing still
        if not np.all(moves):
            x, z, idx = x[moves], z[moves], idx[moves]
            if x.size == 0:
                return []
        # grid points up to the last sample, interpolated between the samples around them
        x0, dx = self.x0_m, self.dx
        j_hi = int(math.floor((x[-1] - x0) / dx))
        while x0 + (j_hi + 1) * dx <= x[-1]:
            j_hi += 1
        while j_hi >= self.n_samples and x0 + j_hi * dx > x[-1]:
            j_hi -= 1
        j_new = self.n_samples
        if j_hi >= j_new:
            grid = x0 + np.arange(j_new, j_hi + 1) * dx
            zg = np.interp(grid, np.concatenate([[self._x_last], x]), np.concatenate([[self._z_last], z]))
            self._buf = np.concatenate([self._buf, zg])
            self.n_samples = j_hi + 1
        self._x_last, self._z_last = float(x[-1]), float(z[-1])
        out = self._intervals(x, idx, j_new)
        self._trim()
        return out

    def _zg(self, i0: int, i1: int) -> np.ndarray:
        return self._buf[i0 - self._buf0:i1 - self._buf0]

    def _intervals(self, x: np.ndarray, idx: np.ndarray, j_new: int) -> list[RoughnessSegment]:
        """Compute the intervals the new grid points allow; close the segments they complete."""
        k, a = self.k, self.init_samples
        if self.init_slope is None:
            if self.n_samples <= a:
                return []
            z0, za = self._zg(0, 1)[0], self._zg(a, a + 1)[0]
            self.init_slope = float((za - z0) / (a * self.dx))          # as iri()
            self._shift = self.init_slope * k * self.dx
        i0, i1 = self.n_intervals, self.n_samples - k                    # interval i needs grid point i + k
        if i1 <= i0:
            return []
        d = self._zg(i0 + k, i1 + k) - self._zg(i0, i1)
        d -= self._shift
        y, self._X = _response_from(d, self._X, self._lf)
        rs = np.abs(y)
        self.n_intervals = i1
        seg = np.floor((np.arange(i0, i1) + 0.5) * self.dx / self.segment_m).astype(np.int64)   # as iri_segments
        if self._seg_index is None:
            self._seg_index, self._seg_i0 = int(seg[0]), i0
        cuts = np.concatenate([[0], np.flatnonzero(np.diff(seg)) + 1])
        sums = np.add.reduceat(rs, cuts)
        ends = np.concatenate([cuts[1:], [rs.size]])
        out = []
        for c, c_end, s in zip(cuts, ends, sums):                       # one pass per segment, not per sample
            j = int(seg[c])
            if j != self._seg_index:
                out.append(self._close(i0 + int(c), x, idx, j_new))
                self._seg_index, self._seg_i0, self._seg_sum, self._seg_n = j, i0 + int(c), 0.0, 0
            self._seg_sum += float(s)
            self._seg_n += int(c_end - c)
        return out

    def _close(self, i_next: int, x: np.ndarray, idx: np.ndarray, j_new: int) -> RoughnessSegment:
        """The current segment, complete: the interval ``i_next`` of the next one has been computed."""
        i0, n, dx = self._seg_i0, self._seg_n, self.dx
        self._done_sum += self._seg_sum
        self._done_n += n
        self.segments_completed += 1
        iso = _segment_iso(self._zg(i0, i0 + n + 1), dx) if self.iso else \
            {'iso8608_class': '', 'gd_n0_m3': math.nan, 'iso8608': None, 'iso8608_error': None}
        # the sample that made the grid point needed by interval i_next (or the 11 m slope), made in this push
        g = max(i_next + self.k, self.init_samples, j_new)
        m = min(int(np.searchsorted(x, self.x0_m + g * dx, side='left')), x.size - 1)
        s = RoughnessSegment(
            index=int(self._seg_index), start_m=self.x0_m + i0 * dx, end_m=self.x0_m + (i0 + n) * dx,
            iri_m_per_km=1000.0 * self._seg_sum / n, n_intervals=n, iso8608_class=iso['iso8608_class'],
            gd_n0_m3=float(iso['gd_n0_m3']), running_iri_m_per_km=self.running_iri_m_per_km,
            running_length_m=self.running_length_m, dx_m=dx, sample_index=int(idx[m]),
            iso8608=iso['iso8608'], iso8608_error=iso['iso8608_error'])
        self.last_segment = s
        return s

    def _trim(self) -> None:
        """Keep the grid points still needed: the current segment's (its ISO fit) and the k behind."""
        if self.init_slope is None:
            return                                          # z_0 and z_a are still needed
        keep = min(self._seg_i0 if self._seg_index is not None else self.n_intervals, self.n_intervals)
        if keep - self._buf0 > 4096:
            self._buf = self._buf[keep - self._buf0:].copy()
            self._buf0 = keep
