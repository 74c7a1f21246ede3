"""Conventional two-degree-of-freedom quarter car (the comparison model of Table 6.2).

Sprung mass ``m_s`` (body) on suspension ``k``, ``c``; unsprung mass ``m_u``
(wheel) on a point-follower tire ``k_t`` (optional tire damping ``c_t``)
excited by the road elevation ``Z_r``.  With absolute displacements ``Z_s``,
``Z_u`` (the 2-DOF counterpart of eq. 6.7 and of the hub equation 6.5):

    m_s Z_s'' + c (Z_s' - Z_u') + k (Z_s - Z_u) = 0
    m_u Z_u'' + c (Z_u' - Z_s') + k (Z_u - Z_s) + k_t (Z_u - Z_r) + c_t (Z_u' - Z_r') = 0

Table 6.2's 2-DOF column uses m_s = 200 kg, m_u = 42 kg, k = 18000 N/m,
c = 1600 N s/m, k_t = 180000 N/m, c_t = 0 (the defaults of
:class:`QuarterCarParameters`).  Its ``E(T_z)`` column equals
``k_t^2 E(Z_u)`` with ``Z_u`` the *absolute* hub displacement to the 4 printed
digits at both speeds, so the thesis's "T_z" of the 2-DOF model is
``k_t Z_u`` -- not the dynamic tire force ``k_t (Z_u - Z_r)``, which is
returned separately as ``'F_t'``.

All FRFs are per unit road displacement, ``H(omega) = Y / Z_r`` with time
dependence ``exp(j omega t)``, omega in rad/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

__all__ = ['QuarterCarParameters', 'TABLE_6_2_QUARTER_CAR', 'frf', 'mass_stiffness_damping',
           'natural_frequencies', 'damped_poles', 'damped_frequencies', 'damping_ratios']


@dataclass(frozen=True)
class QuarterCarParameters:
    """2-DOF quarter car: m_s kg, m_u kg, k N/m, c N s/m, k_t N/m, c_t N s/m.

    Defaults are the comparison model of Table 6.2.
    """

    m_s: float = 200.0
    m_u: float = 42.0
    k: float = 18000.0
    c: float = 1600.0
    k_t: float = 180000.0
    c_t: float = 0.0

    def __post_init__(self):
        for name in ('m_s', 'm_u', 'k', 'k_t'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f'{name}: {v!r} must be a finite number > 0')
        for name in ('c', 'c_t'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f'{name}: {v!r} must be a finite number >= 0')


TABLE_6_2_QUARTER_CAR = QuarterCarParameters()


def mass_stiffness_damping(p: QuarterCarParameters):
    """Matrices M (kg), C (N s/m), K (N/m) of the 2-DOF equations (module docstring; the
    conventional counterpart of eqs. 6.5 and 6.7 with a point tire k_t), dofs [Z_s, Z_u]."""
    M = np.diag([p.m_s, p.m_u])
    C = np.array([[p.c, -p.c], [-p.c, p.c + p.c_t]])
    K = np.array([[p.k, -p.k], [-p.k, p.k + p.k_t]])
    return M, C, K


def frf(p: QuarterCarParameters, omega_rad_s) -> dict[str, np.ndarray]:
    """Frequency responses to road displacement Z_r of the 2-DOF quarter car.

    Solves ``(K - omega^2 M + j omega C) [Z_s, Z_u] = [0, k_t + j omega c_t] Z_r``
    (the 2-DOF equations of the module docstring, the conventional counterpart
    of eqs. 6.5 and 6.7).  Keys (complex arrays shaped like ``omega_rad_s``):

    * ``'Z_s'`` body displacement, m/m
    * ``'Z_u'`` absolute hub displacement, m/m
    * ``'a_s'`` body acceleration ``-omega^2 Z_s``, (m/s^2)/m
    * ``'T_z'`` the thesis's column of Table 6.2: ``k_t Z_u`` (Z_u absolute), N/m
    * ``'F_t'`` dynamic tire force ``k_t (Z_u - Z_r) + c_t d/dt (Z_u - Z_r)``, N/m
    * ``'tire_deflection'`` ``Z_u - Z_r``, m/m
    * ``'suspension_deflection'`` ``Z_s - Z_u``, m/m
    """
    w = np.asarray(omega_rad_s, dtype=float)
    s = 1j * w
    a11 = p.m_s * s ** 2 + p.c * s + p.k
    a12 = -(p.c * s + p.k)
    a22 = p.m_u * s ** 2 + (p.c + p.c_t) * s + p.k + p.k_t
    f2 = p.k_t + p.c_t * s
    det = a11 * a22 - a12 * a12
    Zu = a11 * f2 / det
    Zs = -a12 * f2 / det
    tire = Zu - 1.0
    return {
        'Z_s': Zs,
        'Z_u': Zu,
        'a_s': s ** 2 * Zs,
        'T_z': p.k_t * Zu,
        'F_t': (p.k_t + p.c_t * s) * tire,
        'tire_deflection': tire,
        'suspension_deflection': Zs - Zu,
    }


def natural_frequencies(p: QuarterCarParameters) -> np.ndarray:
    """Undamped natural frequencies (rad/s, ascending) of the 2-DOF quarter car (eqs. 6.5, 6.7
    counterpart, c = c_t = 0).

    Roots of det(K - omega^2 M) = 0, i.e. the quartic
    ``m_s m_u omega^4 - (m_s (k + k_t) + m_u k) omega^2 + k k_t = 0``;
    solved as the symmetric generalized eigenproblem K x = omega^2 M x.
    """
    M, _, K = mass_stiffness_damping(p)
    lam = scipy.linalg.eigh(K, M, eigvals_only=True)
    return np.sqrt(np.sort(lam))


def damped_poles(p: QuarterCarParameters) -> np.ndarray:
    """The four poles lambda (1/s) of the damped 2-DOF model, ``exp(lambda t)`` free motion.

    The 2-DOF counterpart of the damped frequencies of Table 6.1 (eq. 6.13 with F = 0).

    Eigenvalues of the first-order form of ``M q'' + C q' + K q = 0``;
    underdamped modes appear as pairs ``-sigma +- j omega_d``.  Sorted by
    ``|Im|`` then by ``Im``.  These are the ``poles=`` to pass to
    :func:`ros2_tire_ride.model.response.mean_squares`.
    """
    M, C, K = mass_stiffness_damping(p)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ K, -Minv @ C]])
    lam = np.linalg.eigvals(A)
    return lam[np.lexsort((lam.imag, np.abs(lam.imag)))]


def damped_frequencies(p: QuarterCarParameters) -> np.ndarray:
    """Damped natural frequencies omega_d = Im(lambda) > 0 (rad/s, ascending) of the poles
    (2-DOF counterpart of Table 6.1)."""
    lam = damped_poles(p)
    return np.sort(lam.imag[lam.imag > 0])


def damping_ratios(p: QuarterCarParameters) -> np.ndarray:
    """Modal damping ratios zeta = -Re(lambda)/|lambda| of the underdamped modes (poles of
    :func:`damped_poles`, Table 6.1 counterpart), in the order of :func:`damped_frequencies`."""
    lam = damped_poles(p)
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(lam.imag)]
    return -lam.real / np.abs(lam)
