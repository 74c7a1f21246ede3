"""Modal state space of the damped hybrid quarter car and its exact discretization (sec. 6.2).

From the second-order model (6.13)-(6.14) M q'' + C q' + K q = b2 u'' + b1 u' + b0 u
(u = Z_r, the road elevation) this module builds

1. a first-order state space whose dynamics need the road elevation only:
   with E2 = M^-1 b2, E1 = M^-1 (b1 - C E2), the state x = [p, v] where
   p = q - E2 u and v = p' - E1 u obeys x' = A x + B u with
   A = [[0, I], [-M^-1 K, -M^-1 C]],  B = [E1; M^-1 (b0 - C E1 - K E2)];
   outputs are y = Cy x + D0 u + D1 u' + D2 u'' (the road rate and
   acceleration enter the outputs only, never the dynamics);
2. its diagonal modal form z_i' = lambda_i z_i + beta_i u, one complex mode per
   conjugate pair (y = Re(sum_i w_i c_i z_i), w_i = 2 for a pair, 1 for a real
   mode);
3. truncation: modes with |lambda| above ``max_frequency`` are dropped with a
   static and rate correction (their contribution c b/(jw - lambda) expanded to
   first order in w/|lambda|: -c b/lambda goes to D0, -c b/lambda^2 to D1), so
   the truncated model is exact at omega = 0 and its error grows like
   (omega / |lambda|)^2 below the cut (:meth:`ModalModel.truncation_error`);
   rigid-body modes (lambda = 0, not excited by the road) and modes with
   Re lambda > 0 are dropped too.  The latter appear with rotation: the m = 0
   tangential harmonic has the negative stiffness -rho A omega_bar^2 of (2.12)
   and no horizontal hub restraint, which gives one real divergent
   hub-fore-aft/ring-spin root (about +0.33 omega_bar 1/s).  The thesis's
   frequency-domain analysis never sees it; a causal time-domain model must
   leave it out (its DC share goes to D0, so the model stays exact at
   omega = 0).  Its share of each output is reported by
   :meth:`ModalModel.dropped_residues`.
4. exact discretization for a fixed step h with a cubic Hermite road input
   (elevation and elevation rate at both ends of each step: the same C1
   interpolant the hybrid-model node uses between road samples):
   z_{k+1} = e^{lambda h} z_k + G0 [u_k, h u'_k] + G1 [u_{k+1}, h u'_{k+1}],
   exact for that interpolant.
5. a block ("lifted") simulator: blocks of L steps are advanced with one real
   Toeplitz matrix product for the forced response and one complex product for
   the free response, the block-to-block recurrence runs per mode in
   scipy.signal.lfilter.  Same recurrence, same results (to rounding) as
   stepping one step at a time, about 10x less Python overhead per sample
   than one lfilter call per mode.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg
import scipy.signal

from .system import SecondOrderSystem

__all__ = ['StateSpace', 'ModalModel', 'DiscreteModalModel', 'state_space', 'modal_model',
           'DEFAULT_OUTPUTS']

#: Outputs the nodes publish (thesis ch. 6 plus hub height and body velocity).
DEFAULT_OUTPUTS = ('T_z', 'T_x', 'Z_u', 'hub', 'X_u', 'Z_s', 'Z_s_rate', 'a_s')


@dataclass(frozen=True)
class StateSpace:
    """x' = A x + B u;  y = Cy x + D0 u + D1 u' + D2 u''  (u = Z_r, m)."""

    A: np.ndarray
    B: np.ndarray
    Cy: np.ndarray
    D0: np.ndarray
    D1: np.ndarray
    D2: np.ndarray
    names: tuple[str, ...]
    E1: np.ndarray
    E2: np.ndarray

    def frf(self, omega: np.ndarray) -> dict[str, np.ndarray]:
        """H(j w) = Cy (jw - A)^-1 B + D0 + jw D1 + (jw)^2 D2 for each output."""
        omega = np.atleast_1d(np.asarray(omega, float))
        n = self.A.shape[0]
        res = np.empty((omega.size, len(self.names)), complex)
        for i, w in enumerate(omega):
            xs = np.linalg.solve(1j * w * np.eye(n) - self.A, self.B)
            res[i] = self.Cy @ xs + self.D0 + 1j * w * self.D1 - w * w * self.D2
        return {name: res[:, j] for j, name in enumerate(self.names)}

    def to_physical(self, x: np.ndarray, u: float, ud: float):
        """(q, q') from the state x and the road elevation u and rate ud."""
        nd = self.E1.size
        return x[:nd] + self.E2 * u, x[nd:] + self.E1 * u + self.E2 * ud

    def from_physical(self, q: np.ndarray, qd: np.ndarray, u: float, ud: float) -> np.ndarray:
        """State x from the DOFs q, q' and the road elevation u and rate ud."""
        return np.concatenate([q - self.E2 * u, qd - self.E1 * u - self.E2 * ud])


def state_space(system: SecondOrderSystem, names=DEFAULT_OUTPUTS) -> StateSpace:
    """First-order form of (6.13) with the road derivatives moved into the outputs (see module doc)."""
    M, C, K = system.M, system.C, system.K
    nd = M.shape[0]
    Minv = np.linalg.inv(M)
    E2 = Minv @ system.b2
    E1 = Minv @ (system.b1 - C @ E2)
    F0 = Minv @ (system.b0 - C @ E1 - K @ E2)
    A = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-Minv @ K, -Minv @ C]])
    B = np.concatenate([E1, F0])
    rows, D0, D1, D2 = [], [], [], []
    for name in names:
        o = system.outputs[name]
        # q = p + E2 u;  q' = v + E1 u + E2 u';  q'' = -M^-1 K q - M^-1 C q' + M^-1 (b2 u'' + b1 u' + b0 u)
        acc_x = np.concatenate([-(o.La @ Minv @ K), -(o.La @ Minv @ C)])
        row = np.concatenate([o.Ld, o.Lv]) + acc_x
        qa_u = o.La @ Minv @ (system.b0 - K @ E2 - C @ E1)
        qa_ud = o.La @ Minv @ (system.b1 - C @ E2)
        qa_udd = o.La @ Minv @ system.b2
        rows.append(row)
        D0.append(o.Ld @ E2 + o.Lv @ E1 + qa_u + o.d0)
        D1.append(o.Lv @ E2 + qa_ud + o.d1)
        D2.append(qa_udd + o.d2)
    return StateSpace(A, B, np.array(rows), np.array(D0), np.array(D1), np.array(D2),
                      tuple(names), E1, E2)


@dataclass(frozen=True)
class ModalModel:
    """Diagonal modal form of a :class:`StateSpace`, truncated (see module doc).

    Kept modes: ``lam`` (complex, Im >= 0), ``weight`` (2 for a conjugate pair,
    1 for a real mode), right eigenvectors ``V`` (columns), input ``beta`` and
    output ``Cm`` (outputs x modes) in modal coordinates, feedthroughs ``D0``
    (with the static correction of the truncated modes), ``D1``, ``D2``.
    """

    ss: StateSpace
    lam: np.ndarray
    weight: np.ndarray
    V: np.ndarray
    W: np.ndarray          # left eigenvectors scaled so that W[:, i]^H V[:, i] = 1
    beta: np.ndarray
    Cm: np.ndarray
    D0: np.ndarray
    D1: np.ndarray
    max_frequency: float
    dropped: dict = field(default_factory=dict)
    unstable: tuple = ()   # (lam, weight, c, beta) of the dropped divergent modes

    @property
    def names(self):
        return self.ss.names

    @property
    def n_modes(self) -> int:
        return self.lam.size

    def frf(self, omega: np.ndarray, include_unstable: bool = False) -> dict[str, np.ndarray]:
        """FRF of the truncated modal model (what the time-domain integration realises).

        ``include_unstable=True`` adds back the dropped divergent modes (the full
        model's FRF on the j-omega axis, as a frequency-domain analysis sees it).
        """
        omega = np.atleast_1d(np.asarray(omega, float))
        jw = 1j * omega[:, None]
        # a pair (lam, conj lam) contributes c b/(jw - lam) + conj(c b)/(jw - conj lam)
        num = self.Cm * self.beta[None, :]                       # outputs x modes
        pair = self.weight > 1.5
        g = num[None] / (jw[:, None, :] - self.lam[None, None, :])
        g2 = np.where(pair[None, None, :], np.conj(num)[None] / (jw[:, None, :] - np.conj(self.lam)[None, None, :]), 0)
        gr = np.where(pair[None, None, :], g + g2, g)
        H = gr.sum(axis=2) + self.D0[None] + jw * self.D1[None] - (omega ** 2)[:, None] * self.ss.D2[None]
        if include_unstable:
            for lam, wt, c, b in self.unstable:      # real modes: c b / (jw - lam), DC share removed
                H = H + wt * np.real(c * b)[None] * (1.0 / (jw - lam) + 1.0 / lam)
        return {name: H[:, j] for j, name in enumerate(self.names)}

    def truncation_error(self, omega: np.ndarray) -> dict[str, np.ndarray]:
        """|H_modal - H_full| / max|H_full| per output at ``omega`` (rad/s): the documented error."""
        full, mod = self.ss.frf(omega), self.frf(omega)
        return {k: np.abs(mod[k] - full[k]) / max(np.abs(full[k]).max(), 1e-300) for k in full}

    def dropped_residues(self) -> dict:
        """Dropped modes by reason, with eigenvalues and |residue| per output."""
        return self.dropped

    def modal_state(self, x: np.ndarray) -> np.ndarray:
        """Modal coordinates z_i = w_i^H x of a (real) state x."""
        return self.W.conj().T @ x

    def state(self, z: np.ndarray) -> np.ndarray:
        """Real state x = sum_i weight_i Re(v_i z_i) carried by the kept modes."""
        return np.real((self.V * self.weight[None, :]) @ z)

    def discretize(self, dt: float) -> DiscreteModalModel:
        """Exact discretization for step ``dt`` (s) with a cubic Hermite road input."""
        return DiscreteModalModel(self, float(dt))


def modal_model(ss: StateSpace, max_frequency: float = np.inf, rigid_tol: float = 1e-7) -> ModalModel:
    """Diagonalize ``ss`` and truncate above ``max_frequency`` (rad/s); see module doc."""
    lam, Wl, Vr = scipy.linalg.eig(ss.A, left=True, right=True)
    scale = max(np.abs(lam).max(), 1.0)
    keep, dropped, unstable = [], {'truncated': [], 'rigid': [], 'unstable': []}, []
    D0 = ss.D0.astype(float).copy()
    D1 = ss.D1.astype(float).copy()
    for i, li in enumerate(lam):
        if li.imag < -1e-9 * scale:
            continue                      # represented by its conjugate
        v, w = Vr[:, i], Wl[:, i]
        s = w.conj() @ v
        b = (w.conj() @ ss.B) / s
        c = ss.Cy @ v
        is_pair = li.imag > 1e-9 * scale
        wt = 2.0 if is_pair else 1.0
        residue = np.abs(c * b) * wt
        if abs(li) < rigid_tol * scale:
            dropped['rigid'].append((li, residue))
        elif li.real > 1e-9 * scale:
            # left out of the dynamics; its DC share kept so the model stays exact at w = 0
            dropped['unstable'].append((li, residue))
            D0 += wt * np.real(-c * b / li)
            unstable.append((li.real, wt, c, b))
        elif abs(li) > max_frequency:
            # c b / (jw - lam) = -c b / lam - jw c b / lam^2 + O((w / |lam|)^2)
            dropped['truncated'].append((li, residue))
            D0 += wt * np.real(-c * b / li)
            D1 += wt * np.real(-c * b / li ** 2)
        else:
            keep.append((li, wt, v, w / np.conj(s), b, c))
    keep.sort(key=lambda t: (abs(t[0].imag), t[0].real))
    lam_k = np.array([t[0] for t in keep])
    return ModalModel(
        ss=ss, lam=lam_k, weight=np.array([t[1] for t in keep]),
        V=np.array([t[2] for t in keep]).T, W=np.array([t[3] for t in keep]).T,
        beta=np.array([t[4] for t in keep]), Cm=np.array([t[5] for t in keep]).T,
        D0=D0, D1=D1, max_frequency=float(max_frequency), dropped=dropped, unstable=tuple(unstable))


def _J(mu: np.ndarray) -> np.ndarray:
    """J_k(mu) = int_0^1 e^{mu (1 - s)} s^k ds for k = 0..3 (rows), stable for all mu."""
    mu = np.asarray(mu, complex)
    out = np.empty((4,) + mu.shape, complex)
    small = np.abs(mu) < 1.0
    # series: J_k = sum_n mu^n k! / (n + k + 1)!
    ms = np.where(small, mu, 0)
    for k in range(4):
        term = np.full(mu.shape, 1.0 / (k + 1), complex)      # n = 0 term: k!/(k+1)!
        acc = term.copy()
        for n in range(1, 30):
            term = term * ms / (n + k + 1)
            acc = acc + term
        out[k] = acc
    mb = np.where(small, 1.0, mu)
    jb = (np.exp(mb) - 1.0) / mb
    big = [jb]
    for k in range(1, 4):
        big.append((k * big[-1] - 1.0) / mb)
    for k in range(4):
        out[k] = np.where(small, out[k], big[k])
    return out


class DiscreteModalModel:
    """Exact discretization of a :class:`ModalModel` for step ``dt`` (cubic Hermite road input).

    z_{k+1} = phi z_k + G0 @ [u_k, dt u'_k] + G1 @ [u_{k+1}, dt u'_{k+1}]
    y_k = Re(Cm (weight * z_k)) + D0 u_k + D1 u'_k + D2 u''_k
    """

    CHUNK_BLOCKS = 1024        # blocks per pass of the lifted simulator

    def __init__(self, modal: ModalModel, dt: float, block: int = 64):
        self.modal, self.dt, self.block = modal, dt, int(block)
        mu = modal.lam * dt
        J = _J(mu)
        # Hermite basis: h00 = 1-3s^2+2s^3, h10 = s-2s^2+s^3, h01 = 3s^2-2s^3, h11 = -s^2+s^3
        g00 = J[0] - 3 * J[2] + 2 * J[3]
        g10 = J[1] - 2 * J[2] + J[3]
        g01 = 3 * J[2] - 2 * J[3]
        g11 = -J[2] + J[3]
        bh = modal.beta * dt
        self.phi = np.exp(mu)
        self.G0 = np.stack([bh * g00, bh * g10], axis=1)     # modes x 2
        self.G1 = np.stack([bh * g01, bh * g11], axis=1)
        self.Cw = modal.Cm * modal.weight[None, :]            # outputs x modes
        self.D0, self.D1, self.D2 = modal.D0, modal.D1, modal.ss.D2

    @property
    def names(self):
        return self.modal.names

    @cached_property
    def _lifted(self):
        L, r, p = self.block, self.phi.size, self.Cw.shape[0]
        j = np.arange(L + 1)
        pw = self.phi[None, :] ** j[:, None]                      # (L+1) x r: phi^j
        # forced response: y_{s+jj} = sum_{i<jj} Re(Cw phi^{jj-1-i} (G0 x_{s+i} + G1 x_{s+i+1}))
        K0 = np.real(np.einsum('pm,nm,mk->npk', self.Cw, pw[:L], self.G0))   # n x p x 2
        K1 = np.real(np.einsum('pm,nm,mk->npk', self.Cw, pw[:L], self.G1))
        F = np.zeros((L, 2, L, p))                                  # input (i, k) -> output (jj, p)
        i, jj = np.triu_indices(L, 1)                               # every i < jj, lag jj - 1 - i
        F[i, :, jj, :] = K0.transpose(0, 2, 1)[jj - 1 - i]
        F[i + 1, :, jj, :] += K1.transpose(0, 2, 1)[jj - 1 - i]     # (each (i + 1, jj) once)
        # state after the block: phi^L z_s + sum_i phi^{L-1-i} (G0 x_{s+i} + G1 x_{s+i+1})
        R = np.zeros((L, 2, r), complex)
        for i in range(L):
            R[i] += (pw[L - 1 - i][:, None] * self.G0).T
            if i >= 1:
                R[i] += (pw[L - i][:, None] * self.G1).T
        Rn = self.G1.T.copy()                                        # x_{s+L} term (2 x r)
        O = np.einsum('pm,jm->mjp', self.Cw, pw[:L]).reshape(r, L * p)  # free response
        # one real product gives forced + free response: [x_block, Re z_s, Im z_s] @ Y
        Y = np.vstack([F.reshape(2 * L, L * p), O.real, -O.imag])
        R = R.reshape(2 * L, r)
        return Y, np.ascontiguousarray(R.real), np.ascontiguousarray(R.imag), Rn, pw[L]

    @cached_property
    def _lifted_feedthrough(self):
        """The lifted output matrix with the feedthrough D0 u + D1 u' + D2 u'' folded in.

        u'' at knot k is the Hermite one at the end of step k-1 (see
        :func:`hermite_second_derivative`), linear in the knots k and k-1:
        h^2 u''_k = -6 u_k + 4 (h u'_k) + 6 u_{k-1} + 2 (h u'_{k-1}).  So the whole
        output is one product with the block's knots, the knot before the
        block (two extra rows) and the block's start state.
        """
        Y = self._lifted[0]
        L, p, h = self.block, len(self.names), self.dt
        same = np.stack([self.D0 - 6.0 * self.D2 / h ** 2, self.D1 / h + 4.0 * self.D2 / h ** 2])
        prev = np.stack([6.0 * self.D2 / h ** 2, 2.0 * self.D2 / h ** 2])
        F = Y[:2 * L].reshape(L, 2, L, p).copy()
        P = np.zeros((2, L, p))
        for jj in range(L):
            F[jj, :, jj, :] += same
            if jj:
                F[jj - 1, :, jj, :] += prev
            else:
                P[:, 0, :] = prev
        return np.vstack([F.reshape(2 * L, L * p), P.reshape(2, L * p), Y[2 * L:]])

    SMALL_BLOCK = 64           # :meth:`advance` runs up to this many steps as one lifted product

    def _lifted_steps(self, n: int):
        """(M, Rz, phi^n) advancing n steps in one product (cached per n).

        With X the knots 0..n as rows [u, h u'] and z0 the modal state at knot 0:
        [X.ravel(), Re z0, Im z0] @ M = the outputs at knots 1..n (n x outputs,
        flattened), the road feedthrough with the Hermite u'' of the step ending
        at each knot included; z_n = phi^n z0 + X.ravel() @ Rz.
        """
        cache = self.__dict__.setdefault('_steps_cache', {})
        if n in cache:
            return cache[n]
        r, p, h = self.phi.size, len(self.names), self.dt
        pw = self.phi[None, :] ** np.arange(n + 1)[:, None]               # phi^j, j = 0..n
        K0 = np.real(np.einsum('pm,jm,mk->jkp', self.Cw, pw[:n], self.G0))   # phi^j G0 seen at the outputs
        K1 = np.real(np.einsum('pm,jm,mk->jkp', self.Cw, pw[:n], self.G1))
        M = np.zeros((n + 1, 2, n, p))            # knot i, (u, h u') -> output at knot j (1..n, column j-1)
        same = np.stack([self.D0 - 6.0 * self.D2 / h ** 2, self.D1 / h + 4.0 * self.D2 / h ** 2])
        prev = np.stack([6.0 * self.D2 / h ** 2, 2.0 * self.D2 / h ** 2])
        for j in range(1, n + 1):
            for i in range(j):            # z_j = sum_i phi^(j-1-i) (G0 X_i + G1 X_(i+1))
                M[i, :, j - 1] += K0[j - 1 - i]
                M[i + 1, :, j - 1] += K1[j - 1 - i]
            M[j, :, j - 1] += same
            M[j - 1, :, j - 1] += prev
        free = np.einsum('pm,jm->mjp', self.Cw, pw[1:])                   # Cw phi^j z0, j = 1..n
        Mfull = np.vstack([M.reshape(2 * (n + 1), n * p), free.real.reshape(r, n * p),
                           -free.imag.reshape(r, n * p)])
        Rz = np.zeros((n + 1, 2, r), complex)
        for i in range(n):
            Rz[i] += (pw[n - 1 - i][:, None] * self.G0).T
            Rz[i + 1] += (pw[n - 1 - i][:, None] * self.G1).T
        cache[n] = out = (Mfull, Rz.reshape(2 * (n + 1), r), pw[n].copy())
        return out

    def advance(self, u: np.ndarray, ud: np.ndarray, z0: np.ndarray):
        """Advance from knot 0 to knot N: returns (outputs at knots 1..N, z_N).

        ``u``, ``ud``: road elevation (m) and rate (m/s) at knots 0..N (knot 0
        is the current one, with modal state ``z0``); u'' at each knot is the
        Hermite one of the step ending there (as :meth:`simulate`).  Up to
        :attr:`SMALL_BLOCK` steps in one lifted product, longer runs by
        :meth:`simulate`: the same recurrence either way (to rounding).
        """
        u = np.asarray(u, float)
        ud = np.asarray(ud, float)
        n = u.size - 1
        z0 = np.asarray(z0, complex)
        if n <= 0:
            return np.empty((0, len(self.names))), z0
        if n > self.SMALL_BLOCK:
            y, z = self.simulate(u, ud, z0=z0)
            return y[1:], z
        M, Rz, phin = self._lifted_steps(n)
        X = np.empty(2 * (n + 1))
        X[0::2] = u
        X[1::2] = self.dt * ud
        lhs = np.concatenate([X, z0.real, z0.imag])
        return (lhs @ M).reshape(n, len(self.names)), phin * z0 + X @ Rz

    def step(self, z, u0, ud0, u1, ud1):
        """One step: z_{k+1} from z_k and the road (u, u') at both ends."""
        return self.phi * z + self.G0 @ np.array([u0, self.dt * ud0]) + self.G1 @ np.array([u1, self.dt * ud1])

    def output(self, z, u, ud, udd) -> np.ndarray:
        """Outputs at a knot from the modal state and the road elevation, rate, acceleration."""
        return np.real(self.Cw @ z) + self.D0 * u + self.D1 * ud + self.D2 * udd

    def simulate(self, u: np.ndarray, ud: np.ndarray, udd: np.ndarray | None = None,
                 z0: np.ndarray | None = None):
        """Run the recurrence over knots k = 0..N; return (y (N+1) x outputs, z_N).

        ``u``, ``ud``, ``udd``: road elevation (m), rate (m/s), acceleration
        (m/s^2) at the knots (``udd`` only feeds the outputs; default: the
        second derivative of the Hermite interpolant at the end of each step).
        ``z0``: modal state at knot 0 (default zero).
        """
        u = np.asarray(u, float)
        ud = np.asarray(ud, float)
        n = u.size
        # the default u'' is linear in the knots: its feedthrough is folded into the lifted product
        fold = udd is None
        r = self.phi.size
        z = np.zeros(r, complex) if z0 is None else np.asarray(z0, complex)
        X = np.stack([u, self.dt * ud], axis=1)
        y = np.empty((n, len(self.names)))
        L = self.block
        nb = (n - 1) // L                     # full blocks whose successor knot exists
        start = 0
        if nb >= 4:
            Y, Rr, Ri, Rn, phiL = self._lifted
            if fold:
                Y = self._lifted_feedthrough
            p, c = len(self.names), 2 * L + (2 if fold else 0)      # c: first state column
            lhs_buf = np.empty((min(nb, self.CHUNK_BLOCKS), c + 2 * r))
            # chunks of blocks keep the temporaries in cache (about 1.4x faster than one pass)
            for b0 in range(0, nb, self.CHUNK_BLOCKS):
                b1 = min(b0 + self.CHUNK_BLOCKS, nb)
                Xb = X[b0 * L:b1 * L].reshape(b1 - b0, 2 * L)
                inc = (Xb @ Rr) + 1j * (Xb @ Ri) + X[(b0 + 1) * L:(b1 + 1) * L:L] @ Rn
                zb = np.empty((b1 - b0 + 1, r), complex)
                zb[0] = z
                # z_{b+1} = phiL z_b + inc_b, per mode
                for m in range(r):
                    zi = np.array([phiL[m] * z[m]])
                    zb[1:, m], _ = scipy.signal.lfilter([1.0], [1.0, -phiL[m]], inc[:, m], zi=zi)
                lhs = lhs_buf[:b1 - b0]
                lhs[:, :2 * L] = Xb
                if fold:              # the knot before each block (block 0: knot 0, corrected below)
                    lhs[:, 2 * L:c] = X[np.maximum(np.arange(b0, b1) * L - 1, 0)]
                lhs[:, c:c + r] = zb[:-1].real
                lhs[:, c + r:] = zb[:-1].imag
                np.matmul(lhs, Y, out=y[b0 * L:b1 * L].reshape(b1 - b0, L * p))
                z = zb[-1]
            start = nb * L
        # remaining knots, one step at a time
        for k in range(start, n):
            y[k] = np.real(self.Cw @ z)
            if k + 1 < n:
                z = self.phi * z + self.G0 @ X[k] + self.G1 @ X[k + 1]
        D = np.stack([self.D0, self.D1, self.D2])
        if not fold:
            y += np.stack([u, ud, udd], axis=1) @ D
            return y, z
        if start:
            # knot 0 took knot 0 as its predecessor: u'' = 6 ud_0 / h; the Hermite one is forward
            if n > 1:
                y[0] += (hermite_second_derivative(u[:2], ud[:2], self.dt)[0] - 6.0 * ud[0] / self.dt) * self.D2
            lo = start - 1                    # the tail's u'' needs the knot before it
            udd_t = hermite_second_derivative(u[lo:], ud[lo:], self.dt)[1:]
        else:
            udd_t = hermite_second_derivative(u, ud, self.dt)
        y[start:] += np.stack([u[start:], ud[start:], udd_t], axis=1) @ D
        return y, z


def hermite_second_derivative(u: np.ndarray, ud: np.ndarray, dt: float) -> np.ndarray:
    """u'' at each knot from the cubic Hermite interpolant of (u, u'), causal (end of the previous step).

    At knot 0 the start of the first step is used.
    """
    u, ud = np.asarray(u, float), np.asarray(ud, float)
    out = np.empty_like(u)
    if u.size == 1:
        out[:] = 0.0
        return out
    du = np.diff(u)
    # second derivative of the piece [k-1, k] at its end: (-6 du + 2 h ud_{k-1} + 4 h ud_k) / h^2
    out[1:] = (-6.0 * du + 2.0 * dt * ud[:-1] + 4.0 * dt * ud[1:]) / dt ** 2
    out[0] = (6.0 * du[0] - 4.0 * dt * ud[0] - 2.0 * dt * ud[1]) / dt ** 2
    return out
