"""Center-fixed rotating ring (Saeedi 2012, chapter 2).

The tread band is a thin extensible ring of radius ``a`` that spins with
angular velocity ``omega_bar`` (rad/s) about a fixed center.  For a harmonic
``n`` the free vibration ``u = A exp(j(n theta + omega t))``,
``v = B exp(j(n theta + omega t))`` (eqs. 2.5, 2.6, 2.9) turns the equations of
motion (2.3), (2.4) into the 2x2 problem (2.10) in the rotating frame, and into
(2.22) in the non-rotating frame, where ``omega + n omega_bar`` replaces
``omega``.  Each is quadratic in ``omega``; it is solved here as a linearized
quadratic eigenvalue problem, which gives the four signed roots and the
eigenvectors ``[A, B]`` together.

Conventions (the thesis's, sec. 2.2 and 2.3)
--------------------------------------------
* Time dependence ``exp(+j omega t)``: a root ``omega`` of harmonic ``n`` is the
  wave ``exp(j(n theta + omega t))`` whose crests move with angular phase
  velocity ``d theta/dt = -omega / n``.  It is *positive-going* (moving with
  the rotation, +theta) when ``-omega/n > 0``, i.e. ``omega * n < 0``, and
  *negative-going* otherwise.  In the non-rotating frame the same rule is
  applied to the roots of (2.22) with phi in place of theta; for every cell of
  Tables 2.1-2.3 the label is the same in both frames.
  Examples of the thesis reproduced: n = 1, rotating frame: -96.1889 positive-
  going, 296.1794 negative-going; n = 2, non-rotating: -613.8414 positive-,
  375.2395 negative-going.
* Frame relation: ``omega_nonrot = omega_rot - n omega_bar`` for the signed
  roots, i.e. in magnitude ``|omega_nonrot| = |omega_rot| + |n| omega_bar`` for
  positive-going and ``|omega_rot| - |n| omega_bar`` for negative-going waves.
* ``B/A`` is the tangential-to-radial amplitude ratio of eq. (2.9) / (2.20),
  (2.21), normalized to ``A = 1`` (e.g. 1.01j for n = 1 and 0.5111j, 0.5036j,
  -2.1143j for n = 2 as printed).

Chapter 2 is undamped: ``TireParameters.eta`` is not used here.

Finding: for ``n = 0`` and ``omega_bar > 0`` eq. (2.10) has, besides the
breathing pair (+-2004.38 rad/s at 100 rad/s), a purely imaginary pair
``+-j omega_i`` (about 99.5j rad/s at 100 rad/s): the ``-rho A omega_bar^2 v``
term of (2.4) acts on the rigid tangential (n = 0) mode with no restoring
stiffness.  These roots are reported in :attr:`RingModes.roots` but are not
natural frequencies; Table 2.2 and 2.3 list only the breathing value.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .parameters import ParameterError, TireParameters

__all__ = ['RingModes', 'ring_frequencies', 'ring_matrices', 'ring_dynamic_matrix']

_FRAMES = ('rotating', 'non-rotating')


@dataclass(frozen=True)
class RingModes:
    """Free-vibration solution of the center-fixed ring for one harmonic ``n``.

    Attributes
    ----------
    n : int
        Circumferential harmonic of eq. (2.9) / (2.20).
    omega_bar : float
        Ring angular velocity, rad/s.
    frame : str
        ``'rotating'`` (eq. 2.10, coordinates x z) or ``'non-rotating'``
        (eq. 2.22, coordinates X Z).
    roots : ndarray of complex, shape (4,)
        Signed roots omega (rad/s) of the determinant, ordered as the thesis
        prints them (descending real part).  Physical natural frequencies are
        real; for n = 0 the list holds the zero / imaginary rigid pair too.
    amplitude_ratios : ndarray of complex, shape (4,)
        ``B/A`` for each root (``A = 1``); ``inf`` when the mode is purely
        tangential (``A = 0``).
    directions : ndarray of int, shape (4,)
        +1 positive-going (with the rotation), -1 negative-going, 0 for n = 0
        (breathing, no travelling wave) and for zero or non-real roots.
    frequencies_rad_s : ndarray of float
        Distinct magnitudes of the nonzero real roots, ascending, rad/s: the
        values of the row ``n`` of Tables 2.1, 2.2 (rotating) or 2.3
        (non-rotating).
    """

    n: int
    omega_bar: float
    frame: str
    roots: np.ndarray
    amplitude_ratios: np.ndarray
    directions: np.ndarray
    frequencies_rad_s: np.ndarray

    def _by_direction(self, sign: int) -> np.ndarray:
        real = _is_real_nonzero(self.roots)
        sel = real & (self.directions == sign)
        return np.unique(np.abs(self.roots[sel].real))

    @property
    def positive_going_rad_s(self) -> np.ndarray:
        """Magnitudes (rad/s, ascending) of the positive-going waves (sec. 2.2, 2.3)."""
        return self._by_direction(+1)

    @property
    def negative_going_rad_s(self) -> np.ndarray:
        """Magnitudes (rad/s, ascending) of the negative-going waves (sec. 2.2, 2.3)."""
        return self._by_direction(-1)


def _is_real_nonzero(roots: np.ndarray) -> np.ndarray:
    scale = max(1.0, float(np.max(np.abs(roots))))
    # |root| below 1e-6 of the largest is a rigid-body (zero) root: the n = 0
    # Jordan pair at omega_bar = 0 can come out of the eigensolver at
    # ~sqrt(eps) * scale instead of exactly 0.
    return (np.abs(roots.imag) <= 1e-9 * scale) & (np.abs(roots) > 1e-6 * scale)


def _check(tire: TireParameters, omega_bar: float, n) -> int:
    if isinstance(n, bool) or int(n) != n:
        raise ValueError(f'n: harmonic must be an integer, got {n!r}')
    omega_bar = float(omega_bar)
    if not np.isfinite(omega_bar) or omega_bar < 0.0 or omega_bar >= tire.critical_omega_bar:
        raise ParameterError(
            'omega_bar', f'{omega_bar!r} rad/s is outside the allowed range '
            f'[0, {tire.critical_omega_bar:.6g}) rad/s (ring critical speed, eq. 2.2)')
    return int(n)


def ring_matrices(tire: TireParameters, omega_bar: float, n: int):
    """Coefficient matrices of eq. (2.10): ``D(omega) = D0 + omega D1 + omega^2 D2``.

    ``D(omega) [A, B]^T = 0`` is eq. (2.10) (rotating frame) for harmonic
    ``n`` at ring speed ``omega_bar`` (rad/s).  Units N/m^2 (per unit length of
    the ring): ``D0`` stiffness minus centrifugal term ``rho A omega_bar^2``,
    ``D1`` the Coriolis coupling ``-+2 j rho A omega_bar`` (s N/m^2), ``D2 = -rho A I``
    (kg/m).  All three are Hermitian.
    """
    n = _check(tire, omega_bar, n)
    a, EA, EI, rA = tire.a, tire.E * tire.A, tire.E * tire.I, tire.rho * tire.A
    N0 = tire.N0(omega_bar)
    K11 = EI / a ** 4 * n ** 4 + N0 / a ** 2 * n ** 2 + EA / a ** 2
    K22 = EI / a ** 4 * n ** 2 + EA / a ** 2 * n ** 2
    K12 = EI / a ** 4 * n ** 3 + EA / a ** 2 * n
    cw = rA * omega_bar ** 2
    D0 = np.array([[K11 - cw, 1j * K12], [-1j * K12, K22 - cw]], dtype=complex)
    g = 2.0 * rA * omega_bar
    D1 = np.array([[0.0, -1j * g], [1j * g, 0.0]], dtype=complex)
    D2 = -rA * np.eye(2, dtype=complex)
    return D0, D1, D2


def ring_dynamic_matrix(tire: TireParameters, omega_bar: float, n: int, omega,
                        frame: str = 'rotating') -> np.ndarray:
    """The 2x2 matrix of eq. (2.10) (``frame='rotating'``) or eq. (2.22)
    (``frame='non-rotating'``) evaluated at frequency ``omega`` (rad/s).

    In (2.22) every ``omega`` of (2.10) is replaced by ``omega + n omega_bar``.
    Returns shape ``omega.shape + (2, 2)``.
    """
    frame = _frame(frame)
    D0, D1, D2 = ring_matrices(tire, omega_bar, n)
    w = np.asarray(omega, dtype=complex)
    if frame == 'non-rotating':
        w = w + int(n) * float(omega_bar)
    w = w[..., None, None]
    return D0 + w * D1 + w ** 2 * D2


def _frame(frame: str) -> str:
    if frame not in _FRAMES:
        raise ValueError(f"frame: {frame!r} is not allowed; allowed: 'rotating', 'non-rotating'")
    return frame


def ring_frequencies(tire: TireParameters, omega_bar: float, n: int,
                     frame: str = 'rotating') -> RingModes:
    """Natural frequencies, wave directions and ``B/A`` ratios of harmonic ``n``.

    Solves det = 0 of eq. (2.10) (``frame='rotating'``, Tables 2.1, 2.2) or of
    eq. (2.22) (``frame='non-rotating'``, Table 2.3) for a ring spinning at
    ``omega_bar`` rad/s.  For (2.22) the coefficient matrices of (2.10) are
    re-expanded about ``omega + n omega_bar`` before solving, so the frame
    relation of sec. 2.3 is an outcome, not an input.

    The quadratic eigenvalue problem ``(E0 + omega E1 + omega^2 E2) x = 0`` is
    linearized into a 4x4 standard eigenproblem (``E2 = -rho A I`` is
    invertible); the eigenvectors give ``B/A`` directly.
    """
    frame = _frame(frame)
    n = _check(tire, omega_bar, n)
    D0, D1, D2 = ring_matrices(tire, omega_bar, n)
    s = n * float(omega_bar) if frame == 'non-rotating' else 0.0
    # D(w + s) = (D0 + s D1 + s^2 D2) + w (D1 + 2 s D2) + w^2 D2   (eq. 2.22)
    E0 = D0 + s * D1 + s ** 2 * D2
    E1 = D1 + 2.0 * s * D2
    E2 = D2
    E2inv = np.linalg.inv(E2)
    companion = np.block([[np.zeros((2, 2)), np.eye(2)], [-E2inv @ E0, -E2inv @ E1]])
    vals, vecs = scipy.linalg.eig(companion)
    order = np.lexsort((-vals.imag, -vals.real))
    vals = vals[order]
    vecs = vecs[:2, order]
    scale = max(1.0, float(np.max(np.abs(vals))))
    # clean round-off imaginary parts of real roots
    vals = np.where(np.abs(vals.imag) <= 1e-9 * scale, vals.real + 0j, vals)

    ratios = np.empty(4, dtype=complex)
    for i in range(4):
        A, B = vecs[0, i], vecs[1, i]
        ratios[i] = B / A if abs(A) > 1e-12 * abs(B) else complex(np.inf, 0.0)

    real = _is_real_nonzero(vals)
    directions = np.zeros(4, dtype=int)
    if n != 0:
        directions[real] = np.where(vals[real].real * n < 0, 1, -1)

    mags = np.sort(np.abs(vals[real].real))
    distinct: list[float] = []
    for m in mags:
        if not distinct or m - distinct[-1] > 1e-9 * max(1.0, m):
            distinct.append(float(m))
    return RingModes(n=n, omega_bar=float(omega_bar), frame=frame, roots=vals,
                     amplitude_ratios=ratios, directions=directions,
                     frequencies_rad_s=np.array(distinct))
