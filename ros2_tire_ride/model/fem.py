"""Finite-element solution of the hybrid quarter car, sec. 4.3 of Saeedi (2012).

Curved-beam elements of angle theta0 = 2 pi / N with the shape functions psi
(4.33) and the nodal DOFs (v, u, u') of (4.38); mass, gyroscopic and stiffness
matrices from the energies (4.42) and (3.5)/(4.45) by Hamilton's principle,
M q'' + G q' + K q = 0; the contact point phi = pi is node 0, and the hub DOFs
X_u, Z_u are its v and u (U(pi) = Z_u, V(pi) = X_u, eqs. 3.1-3.2).  The
element's u-v relation T1 (4.37) is used with N0 = 0 (``static_relation=
'consistent'``, the default; ``'printed'`` keeps the thesis's form): see
``docs/errata.md``.  Element matrices are built on the scaled jet of the
element's function space and integrated by Gauss-Legendre quadrature
(the psi basis of (4.39) has cond ~ theta0^-5).

The derivation, the precision argument, convergence tables and the
comparison with Tables 4.3 / 4.4 and 5.1: ``docs/fem.md``.  Damping is not
part of this model: it gives the undamped frequencies of secs. 4.3 and 5.3.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .parameters import HybridParameters, TireParameters

__all__ = ['STATIC_RELATIONS', 'DofMap', 'FEModel', 'ModeShapes', 'element_matrices', 'assemble', 'eigenvalues',
           'natural_frequencies', 'mode_shapes', 'interpolate', 'TABLE_5_1']

#: Exact natural frequencies of Table 5.1 (rad/s), first 11 modes, by omega_bar.
TABLE_5_1 = {
    0.0: (8.380, 52.704, 140.054, 282.201, 424.466, 582.362, 716.056, 875.084, 1003.374,
          1167.301, 1293.591),
    100.0: (8.471, 54.726, 134.527, 283.939, 416.789, 542.085, 682.278, 822.770, 946.861,
            1096.160, 1247.173),
}

#: The u-v relation T1 (4.37) of the shape functions: ``'consistent'`` (default)
#: writes N0 = 0 into T1, the static relation of the ring whose static solutions
#: the psi basis (4.33) is; ``'printed'`` is (4.37) with the hoop force N0(omega_bar).
STATIC_RELATIONS = ('consistent', 'printed')

_N_GAUSS = 16


# --------------------------------------------------------------------------- element

def _companion(h: float) -> np.ndarray:
    """d/dxi on scaled jets [y, h y', ..., h^5 y^(5)] of y'''''' = -2 y'''' - y''."""
    C = np.diag(np.ones(5), 1)
    C[5, 2] = -h ** 4
    C[5, 4] = -2.0 * h ** 2
    return C


def _t1_jet(tire: TireParameters, N0: float, h: float) -> np.ndarray:
    """T1 of eq. (4.37) acting on scaled jets (column convention: J_u = T1 J_v).

    ``N0`` is the prestress written into T1: 0 for the consistent static
    relation, the hoop force N0(omega_bar) for (4.37) as printed (see
    :data:`STATIC_RELATIONS`).
    """
    a = tire.a
    ei, ea, n0 = tire.E * tire.I / a ** 4, tire.E * tire.A / a ** 2, N0 / a ** 2
    C = _companion(h)
    C2 = C @ C
    # D = C/h; numerator and denominator of (4.37) multiplied by h^4
    X = ei * (C2 @ C2) + ea * h ** 4 * np.eye(6) - n0 * h ** 2 * C2
    Y = ei * h * (C2 @ C) - ea * h ** 3 * C
    return np.linalg.solve(X, Y)


@dataclass(frozen=True)
class _Basis:
    """Shape-function rows of one element at points xi (local, centred): arrays (n_pts, 6)."""

    xi: np.ndarray
    Nv: np.ndarray
    dNv: np.ndarray
    Nu: np.ndarray
    dNu: np.ndarray
    ddNu: np.ndarray


def _element_basis(tire: TireParameters, N0: float, n_elements: int, xi: np.ndarray) -> _Basis:
    """Shape functions (v, v', u, u', u'' per unit nodal DOF) at local points xi in [-1, 1].

    phi = phi_mid + h xi, h = pi / n_elements; derivatives are d/dphi.
    """
    h = math.pi / n_elements
    C = _companion(h)
    T1 = _t1_jet(tire, N0, h)
    Em, Ep = scipy.linalg.expm(-C), scipy.linalg.expm(C)
    # nodal map (4.39) with the scaled slope h u': rows v, u, h u' at xi = -1, +1
    P = np.vstack([Em[0], (Em @ T1)[0], (Em @ T1)[1], Ep[0], (Ep @ T1)[0], (Ep @ T1)[1]])
    # J_v = P^-1 diag(1, 1, h, 1, 1, h) U_e   (the T2 of 4.40-4.41)
    T2 = np.linalg.solve(P, np.diag([1.0, 1.0, h, 1.0, 1.0, h]))
    xi = np.asarray(xi, dtype=float)
    E = np.stack([scipy.linalg.expm(x * C)[:3] for x in xi])      # (n, 3, 6) jets at xi
    Ev = E @ T2
    Eu = E @ (T1 @ T2)
    return _Basis(xi=xi, Nv=Ev[:, 0], dNv=Ev[:, 1] / h, Nu=Eu[:, 0], dNu=Eu[:, 1] / h,
                  ddNu=Eu[:, 2] / h ** 2)


def _shape_prestress(tire: TireParameters, omega_bar: float, static_relation: str) -> float:
    """The N0 (N) that goes into T1 (4.37) for ``static_relation`` (see STATIC_RELATIONS)."""
    if static_relation not in STATIC_RELATIONS:
        raise ValueError(f'static_relation must be one of {STATIC_RELATIONS}, not {static_relation!r}')
    return tire.N0(omega_bar) if static_relation == 'printed' else 0.0


def element_matrices(tire: TireParameters, omega_bar: float, n_elements: int,
                     static_relation: str = 'consistent') -> dict:
    """Matrices of one curved-beam element (all elements are identical), local DOFs (4.38).

    ``static_relation`` chooses the u-v relation T1 of the shape functions
    (:data:`STATIC_RELATIONS`); the prestress energy N0 u'^2 of (4.42) is in K
    either way.

    Returns a dict with (6 x 6) ``K`` (strain energy 4.42), ``M`` (ring inertia),
    ``S`` (the q'-q cross term of the kinetic energy; G_e = S - S^T), ``Q``
    (the q-q term of the kinetic energy; stiffness contribution -Q), and the
    (6,)-vectors ``cu, su, cv, sv`` = int N_{u,v}^T {cos, sin}(beta) dbeta over
    the element (beta from the element centre), from which the hub couplings
    of an element centred at phi_m follow by rotation; ``cRr, sRr, cRt, sRt``
    likewise for the q-proportional velocities (the hub rows of S).  Exact
    16-point Gauss quadrature of the shape functions (docs/fem.md, "Precision").
    """
    a, rA = tire.a, tire.rho * tire.A
    EI, EA, N0 = tire.E * tire.I, tire.E * tire.A, tire.N0(omega_bar)
    h = math.pi / n_elements
    xg, wg = np.polynomial.legendre.leggauss(_N_GAUSS)
    b = _element_basis(tire, _shape_prestress(tire, omega_bar, static_relation), n_elements, xg)
    w = wg * h                                               # dphi weights
    ob = float(omega_bar)

    def quad(A, B):
        return np.einsum('g,gi,gj->ij', w, A, B)

    bend = b.ddNu - b.dNv
    memb = b.Nu + b.dNv
    K = a * (EI / a ** 4 * quad(bend, bend) + EA / a ** 2 * quad(memb, memb)
             + N0 / a ** 2 * quad(b.dNu, b.dNu))
    M = rA * a * (quad(b.Nu, b.Nu) + quad(b.Nv, b.Nv))
    Rr = ob * (b.dNu - b.Nv)                                 # radial velocity  ~ q
    Rt = ob * (b.dNv + b.Nu)                                 # tangential velocity ~ q
    S = rA * a * (quad(b.Nu, Rr) + quad(b.Nv, Rt))
    Q = rA * a * (quad(Rr, Rr) + quad(Rt, Rt))
    beta = h * xg
    cb, sb = w * np.cos(beta), w * np.sin(beta)
    # hub rows of S: rho A a int (sin phi Rr + cos phi Rt), here per (cos, sin) of beta
    return dict(K=K, M=M, S=S, Q=Q, h=h,
                cu=cb @ b.Nu, su=sb @ b.Nu, cv=cb @ b.Nv, sv=sb @ b.Nv,
                cRr=cb @ Rr, sRr=sb @ Rr, cRt=cb @ Rt, sRt=sb @ Rt)


# --------------------------------------------------------------------------- assembly

@dataclass(frozen=True)
class DofMap:
    """Where everything lives in the (reduced) DOF vector.

    ``v``, ``u``, ``du`` index the nodal V, U, dU/dphi at ``phi`` =
    -pi + j theta0 (node 0 is the contact point phi = -pi = pi).  ``X_u`` and
    ``Z_u`` are the contact-node DOFs v_0 and u_0 (constraint 3.1-3.2 imposed
    by elimination); ``Z_s`` is the last DOF (None for the centre-fixed ring,
    which has no hub either).
    """

    phi: np.ndarray
    v: np.ndarray
    u: np.ndarray
    du: np.ndarray
    X_u: int | None
    Z_u: int | None
    Z_s: int | None
    n_dof: int


@dataclass(frozen=True)
class FEModel:
    """Assembled FE model  M q'' + G q' + K q = 0  (real matrices).

    ``K = K_strain - Q``: ``K_strain`` holds the strain energy (4.42) and the
    suspension spring, ``-Q`` the omega_bar^2 terms of the kinetic energy
    (centrifugal / transport terms of eqs. 2.18-2.19).  ``G`` is the
    gyroscopic (Coriolis and transport) matrix, zero for omega_bar = 0.
    ``static_relation`` is the T1 of the shape functions (:data:`STATIC_RELATIONS`).
    """

    params: HybridParameters
    n_elements: int
    configuration: str
    M: np.ndarray
    G: np.ndarray
    K: np.ndarray
    K_strain: np.ndarray
    Q: np.ndarray
    dofs: DofMap
    static_relation: str = 'consistent'


def _ring_dofs(n_elements: int) -> np.ndarray:
    """(N, 6) global ring DOF numbers of each element (node j -> 3j, 3j+1, 3j+2)."""
    j = np.arange(n_elements)
    return np.concatenate([3 * j[:, None] + np.arange(3), 3 * ((j[:, None] + 1) % n_elements)
                           + np.arange(3)], axis=1)


def _eliminate_hub(A: np.ndarray, nr: int) -> np.ndarray:
    """T^T A T for q_full = [ring, X_u, Z_u, Z_s] = T [ring, Z_s] with X_u = v_0, Z_u = u_0."""
    iX, iZ, iS = nr, nr + 1, nr + 2
    keep = np.r_[np.arange(nr), iS]
    B = A[:, keep]
    B[:, 0] += A[:, iX]
    B[:, 1] += A[:, iZ]
    C = B[keep]
    C[0] += B[iX]
    C[1] += B[iZ]
    return C


def assemble(params: HybridParameters, n_elements: int = 72, *,
             configuration: str = 'hybrid', static_relation: str = 'consistent') -> FEModel:
    """Assemble the FE model of sec. 4.3 from the energies (4.42), (4.45).

    ``configuration='hybrid'`` (default): ring + hub (m_w) + sprung mass on k,
    contact constraint U(pi) = Z_u, V(pi) = X_u imposed exactly at node 0.
    ``configuration='center_fixed'``: the ring of chapter 2 about a fixed
    centre (no hub, no contact, no vehicle), for comparison with eqs. 2.10/2.22
    (Tables 2.1, 2.3).  ``static_relation``: the T1 of the shape functions,
    ``'consistent'`` (default) or ``'printed'`` (:data:`STATIC_RELATIONS`).
    """
    if configuration not in ('hybrid', 'center_fixed'):
        raise ValueError("configuration must be 'hybrid' or 'center_fixed'")
    N = int(n_elements)
    if N < 3:
        raise ValueError('n_elements must be >= 3')
    tire, veh = params.tire, params.vehicle
    rA, a = tire.rho * tire.A, tire.a
    el = element_matrices(tire, params.omega_bar, N, static_relation)
    nr = 3 * N
    hybrid = configuration == 'hybrid'
    nf = nr + 3 if hybrid else nr                  # full: ring, X_u, Z_u, Z_s
    edofs = _ring_dofs(N)
    phi = -math.pi + 2.0 * el['h'] * np.arange(N)    # node 0: contact, phi = -pi = pi
    phim = phi + el['h']                            # element centres
    Mf, Sf, Qf, Kf = (np.zeros((nf, nf)) for _ in range(4))
    ii, jj = edofs[:, :, None], edofs[:, None, :]
    for A, Ae in ((Mf, el['M']), (Sf, el['S']), (Qf, el['Q']), (Kf, el['K'])):
        np.add.at(A, (ii, jj), np.broadcast_to(Ae, (N, 6, 6)))
    if hybrid:
        iX, iZ, iS = nr, nr + 1, nr + 2
        cm, sm = np.cos(phim)[:, None], np.sin(phim)[:, None]
        # sin(phim + b) = sm cb + cm sb ; cos(phim + b) = cm cb - sm sb
        sin_u = sm * el['cu'] + cm * el['su']
        cos_u = cm * el['cu'] - sm * el['su']
        sin_v = sm * el['cv'] + cm * el['sv']
        cos_v = cm * el['cv'] - sm * el['sv']
        mX = rA * a * (sin_u + cos_v)              # ring-X_u inertia coupling
        mZ = rA * a * (cos_u - sin_v)              # ring-Z_u inertia coupling
        for col, vals in ((iX, mX), (iZ, mZ)):
            np.add.at(Mf, (edofs, col), vals)
            np.add.at(Mf, (col, edofs), vals)
        Mf[iX, iX] = Mf[iZ, iZ] = tire.m_t + veh.m_w
        Mf[iS, iS] = veh.m_s
        # hub rows of S (X_u', Z_u' times R q): vanish for continuous fields
        sRr = sm * el['cRr'] + cm * el['sRr']
        cRr = cm * el['cRr'] - sm * el['sRr']
        sRt = sm * el['cRt'] + cm * el['sRt']
        cRt = cm * el['cRt'] - sm * el['sRt']
        np.add.at(Sf, (iX, edofs), rA * a * (sRr + cRt))
        np.add.at(Sf, (iZ, edofs), rA * a * (cRr - sRt))
        Kf[iZ, iZ] += veh.k
        Kf[iS, iS] += veh.k
        Kf[iZ, iS] -= veh.k
        Kf[iS, iZ] -= veh.k
        # eliminate the hub: X_u = v_0, Z_u = u_0  (q_full = T q, A -> T^T A T)
        n = nr + 1
        Mf, Sf, Qf, Kf = (_eliminate_hub(A, nr) for A in (Mf, Sf, Qf, Kf))
        dofs = DofMap(phi=phi, v=3 * np.arange(N), u=3 * np.arange(N) + 1,
                      du=3 * np.arange(N) + 2, X_u=0, Z_u=1, Z_s=nr, n_dof=n)
    else:
        dofs = DofMap(phi=phi, v=3 * np.arange(N), u=3 * np.arange(N) + 1,
                      du=3 * np.arange(N) + 2, X_u=None, Z_u=None, Z_s=None, n_dof=nr)
    sym = lambda A: 0.5 * (A + A.T)  # noqa: E731
    M, Ks, Q = sym(Mf), sym(Kf), sym(Qf)
    G = Sf - Sf.T
    return FEModel(params=params, n_elements=N, configuration=configuration, M=M, G=G,
                   K=Ks - Q, K_strain=Ks, Q=Q, dofs=dofs, static_relation=static_relation)


# --------------------------------------------------------------------------- eigen

def _omega_scale(model: FEModel) -> float:
    """max_i sqrt(K_ii / M_ii): a lower bound of the highest FE frequency, rad/s.

    The rigid-body tolerance is 1e-7 of it: a zero eigenvalue comes out of the
    solvers as |omega| ~ sqrt(eps) omega_max ~ 1.5e-8 omega_max.
    """
    return math.sqrt(np.max(np.abs(np.diag(model.K_strain)) / np.diag(model.M)))


def _solve_dense(model: FEModel, vectors: bool):
    """All eigenvalues lambda (and right vectors x) of (lambda^2 M + lambda G + K) x = 0."""
    M, G, K = model.M, model.G, model.K
    n = M.shape[0]
    if not np.any(G):
        if vectors:
            w2, X = scipy.linalg.eigh(K, M)
        else:
            w2, X = scipy.linalg.eigh(K, M, eigvals_only=True), None
        lam_pos = np.sqrt(w2.astype(complex)) * 1j
        # lambda = +-j w ; for w2 < 0 (divergence) lambda = +-sigma
        lam = np.concatenate([lam_pos, -lam_pos])
        if vectors:
            X = np.concatenate([X, X], axis=1).astype(complex)
        return lam, X
    # symmetric scaling by the Cholesky factor of M keeps G skew and K symmetric
    L = scipy.linalg.cholesky(M, lower=True)
    Li = scipy.linalg.solve_triangular(L, np.eye(n), lower=True)
    Kh = Li @ K @ Li.T
    Gh = Li @ G @ Li.T
    s = math.sqrt(max(np.abs(np.diag(Kh)).max(), 1e-300))   # balances the two blocks
    A = np.block([[np.zeros((n, n)), s * np.eye(n)], [-Kh / s, -Gh]])
    if not vectors:
        return scipy.linalg.eigvals(A, overwrite_a=True, check_finite=False), None
    lam, Z = scipy.linalg.eig(A, overwrite_a=True, check_finite=False)
    return lam, Li.T @ Z[:n]


def _solve_lowest(model: FEModel, n_modes: int, vectors: bool):
    """The eigenvalues of smallest |lambda| (at least ``n_modes`` oscillatory ones), with vectors.

    Sparse LU (SuperLU) and ARPACK: fast, and immune to BLAS thread contention.
    omega_bar = 0: ``eigsh`` of (K, M) in shift-invert mode at sigma = -1
    (below all omega^2).  omega_bar > 0: shift-invert
    Arnoldi (ARPACK) at sigma = 0 on the first-order form
    [[0, I], [-K, -G]] z = lambda [[I, 0], [0, M]] z, z = [x, lambda x], whose
    inverse only needs a sparse LU of K.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla
    M, G, K = model.M, model.G, model.K
    n = M.shape[0]
    k = min(2 * n_modes + 8, 2 * n - 2)
    # ARPACK's own start vector comes from a generator whose state runs on from call to call: the modes
    # (and their last digits) depended on what the process had solved before, and the test of their
    # residuals failed in one run of the whole suite (1.05e-9 against 1e-9).  A fixed start, not a
    # symmetric one (the ring's antisymmetric modes are orthogonal to ones).
    v0 = np.random.default_rng(0).standard_normal(2 * n)
    if not np.any(G):
        ks = min(n_modes + 4, n - 2)
        # shift -1 s^-2 lies below every omega^2 >= 0: K + M is SPD
        w2, X = spla.eigsh(sp.csc_matrix(K), k=ks, M=sp.csc_matrix(M), sigma=-1.0, which='LM',
                           tol=0.0, return_eigenvectors=True, v0=v0[:n])
        lam = np.sqrt(w2.astype(complex)) * 1j
        lam = np.concatenate([lam, -lam])
        X = np.concatenate([X, X], axis=1).astype(complex) if vectors else None
        return lam, X
    Ms, Gs = sp.csc_matrix(M), sp.csc_matrix(G)
    lu = spla.splu(sp.csc_matrix(K))

    def op(y):
        y1, y2 = y[:n], y[n:]
        return np.concatenate([-lu.solve(Ms @ y2 + Gs @ y1), y1])

    A = spla.LinearOperator((2 * n, 2 * n), matvec=op, dtype=float)
    mu, Z = spla.eigs(A, k=k, which='LM', tol=0.0, ncv=min(2 * n, max(2 * k + 1, 40)), v0=v0,
                      return_eigenvectors=True)
    lam = 1.0 / mu
    if np.count_nonzero(lam.imag > 0) < n_modes:       # pragma: no cover - safety net
        return _solve_dense(model, vectors)
    return lam, (Z[:n] if vectors else None)


def eigenvalues(params: HybridParameters | FEModel, n_elements: int = 72) -> np.ndarray:
    """All eigenvalues lambda (1/s) of (lambda^2 M + lambda G + K) x = 0, sorted by |lambda|.

    Oscillatory modes come as lambda = +-j w; the rolling mode gives lambda = 0
    at omega_bar = 0 and a real pair +-sigma (divergence) for omega_bar > 0
    (docs/fem.md).
    """
    model = params if isinstance(params, FEModel) else assemble(params, n_elements)
    lam, _ = _solve_dense(model, vectors=False)
    return lam[np.argsort(np.abs(lam))]


def _oscillatory(lam: np.ndarray, rigid_tol: float):
    """Indices of lambda = j w (w > rigid_tol), ascending w; rigid zeros and real pairs dropped."""
    keep = (lam.imag > rigid_tol) & (np.abs(lam.real) <= 1e-6 * np.abs(lam) + rigid_tol)
    idx = np.nonzero(keep)[0]
    return idx[np.argsort(lam.imag[idx])]


def natural_frequencies(params: HybridParameters | FEModel, n_elements: int = 72,
                        n_modes: int | None = None, *,
                        configuration: str = 'hybrid',
                        static_relation: str = 'consistent') -> np.ndarray:
    """Natural frequencies (rad/s) of the FE model, ascending, rigid-body zeros dropped.

    ``params`` may also be an assembled :class:`FEModel`.  ``n_modes`` returns
    only the lowest ones (computed by shift-invert Arnoldi / an ``eigh``
    subset, much faster than the full dense solve used for ``n_modes=None``).
    Modes with |omega| below 1e-7 of the highest FE frequency are rigid-body
    modes (the rolling mode at omega_bar = 0).  The divergence pair of the
    rolling mode at omega_bar > 0 (real lambda) is not an oscillation and is
    not reported.
    """
    model = params if isinstance(params, FEModel) else assemble(
        params, n_elements, configuration=configuration, static_relation=static_relation)
    tol = 1e-7 * _omega_scale(model)
    if n_modes is None:
        lam, _ = _solve_dense(model, vectors=False)
        return lam.imag[_oscillatory(lam, tol)]
    lam, _ = _solve_lowest(model, int(n_modes), vectors=False)
    return lam.imag[_oscillatory(lam, tol)][:n_modes]


# --------------------------------------------------------------------------- modes

@dataclass(frozen=True)
class ModeShapes:
    """Mode shapes of the hybrid model: row i is the mode of ``omega[i]`` (rad/s).

    ``U``, ``V`` (complex, (n_modes, n_points)) are the ring displacements at
    ``phi`` in [-pi, pi) (the nodes, or ``points_per_element`` points per
    element; phi = -pi is the contact point), ``dU`` the slope dU/dphi at the
    nodes; ``Z_u`` = U(pi), ``X_u`` = V(pi), ``Z_s``; ``q`` the DOF vectors.
    Each mode is scaled so that the largest |U| over the nodes is 1 (real), as
    in Figs. 5.4-5.13.  Time dependence e^{j omega t}; for omega_bar = 0 the
    modes are real.
    """

    omega: np.ndarray
    phi: np.ndarray
    U: np.ndarray
    V: np.ndarray
    dU: np.ndarray
    Z_u: np.ndarray
    X_u: np.ndarray
    Z_s: np.ndarray
    q: np.ndarray


def interpolate(model: FEModel, q: np.ndarray, points_per_element: int = 8):
    """U, V of DOF vector(s) ``q`` ((n_dof,) or (n_dof, k)) at points inside the elements.

    Returns (phi, U, V) with phi in [-pi, pi) (the nodes and
    ``points_per_element - 1`` points in between), using the element shape
    functions (4.29)-(4.30).
    """
    N = model.n_elements
    p = int(points_per_element)
    xi = -1.0 + 2.0 * np.arange(p) / p
    b = _element_basis(model.params.tire, _shape_prestress(
        model.params.tire, model.params.omega_bar, model.static_relation), N, xi)
    edofs = _ring_dofs(N)
    q = np.asarray(q)
    qe = q[edofs]                                                  # (N, 6, ...)
    U = np.einsum('pi,ei...->ep...', b.Nu, qe)
    V = np.einsum('pi,ei...->ep...', b.Nv, qe)
    h = math.pi / N
    phi = (model.dofs.phi[:, None] + h * (xi[None, :] + 1.0)).ravel()
    shp = (N * p,) + q.shape[1:]
    return phi, U.reshape(shp), V.reshape(shp)


def mode_shapes(params: HybridParameters | FEModel, n_elements: int = 72,
                n_modes: int | None = 11, *, points_per_element: int = 1,
                static_relation: str = 'consistent') -> ModeShapes:
    """Natural frequencies and mode shapes (U, V on the ring, Z_u, X_u, Z_s) of the hybrid model."""
    model = params if isinstance(params, FEModel) else assemble(
        params, n_elements, static_relation=static_relation)
    if model.configuration != 'hybrid':
        raise ValueError('mode_shapes needs the hybrid configuration')
    tol = 1e-7 * _omega_scale(model)
    if n_modes is None:
        lam, X = _solve_dense(model, vectors=True)
    else:
        lam, X = _solve_lowest(model, int(n_modes), vectors=True)
    idx = _oscillatory(lam, tol)
    if n_modes is not None:
        idx = idx[:n_modes]
    X = X[:, idx]
    d = model.dofs
    Un = X[d.u]
    k = np.argmax(np.abs(Un), axis=0)
    X = X / Un[k, np.arange(X.shape[1])]
    if not np.any(model.G):
        X = X.real.astype(complex)
    if points_per_element > 1:
        phi, U, V = interpolate(model, X, points_per_element)
    else:
        phi, U, V = d.phi, X[d.u], X[d.v]
    return ModeShapes(omega=lam.imag[idx], phi=phi, U=U.T, V=V.T, dU=X[d.du].T,
                      Z_u=X[d.Z_u], X_u=X[d.X_u], Z_s=X[d.Z_s], q=X)
