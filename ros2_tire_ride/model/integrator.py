"""Fixed-rate integration of the hybrid model driven by time-stamped road samples (sec. 6.2).

:class:`RideIntegrator` is the engine of the hybrid-model node and of the
offline ``tire-ride bag simulate``: both feed it the same road samples and get
bit-for-bit the same outputs.

* Integration grid t_k = t_0 + k h, h = 1 / ``integration_rate``; t_0 is the
  stamp of the first road sample.  Between two road samples the road is the
  cubic Hermite interpolant of (Z_r, dZ_r/dt) at both samples; the modal model
  is advanced with its exact discretization for that interpolant
  (:class:`~ros2_tire_ride.model.modal.DiscreteModalModel`).  Outputs are
  produced every ``integration_rate / publish_rate`` steps, on the knots at
  (or, for stamps off the integration grid, the last knot before) the multiples of
  the output period 1 / ``publish_rate`` in absolute time (ROS time for
  :meth:`push_ns`, ``t`` itself for :meth:`push`).  So the output stamps
  do not depend on when a run started: several nodes fed the same clock
  (four corners of a vehicle) publish on exactly the same stamps, and a road
  source that sends each output-grid sample as soon as it is due gets the
  forces for it without waiting (see ``road_profile_publisher``).
* Start and reset: the state starts in static equilibrium on the current
  road elevation (z_i = -beta_i u / lambda_i).
* Bad samples: non-finite values and stamps that do not increase are dropped
  and counted.  A stamp more than ``max_gap`` (s) after the previous one, or
  one that jumps back by more than ``max_gap`` (a looping bag), restarts the
  integration there (counted in ``resets``).  Smaller gaps are bridged by the
  Hermite interpolant and counted in ``gaps`` (gap > 1.5 nominal periods).
* Model swaps: :meth:`swap` installs a model built elsewhere (for a new speed
  or new parameters); it takes effect at the current knot and carries the
  physical state (ring coefficients, Z_s and their rates) across, so the
  output has no gap.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from .hybrid import HybridModel

__all__ = ['RideIntegrator', 'IntegratorCounters']


@dataclass
class IntegratorCounters:
    """What the integrator dropped, bridged and restarted."""

    samples: int = 0
    dropped_nonfinite: int = 0
    dropped_backwards: int = 0
    gaps: int = 0
    resets: int = 0
    swaps: int = 0
    steps: int = 0
    outputs: int = 0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class _Road:
    t: float
    z: float
    zd: float
    v: float


@dataclass
class RideOutput:
    """Outputs at one publish instant ``t`` (s): ``y`` in the model's output order."""

    t: float
    y: np.ndarray
    speed: float
    omega_bar: float
    names: tuple = field(default=())
    t_ns: int | None = None      # stamp in integer ns (set by push_ns)

    def __getitem__(self, name):
        return float(self.y[self.names.index(name)])


class RideIntegrator:
    """Streams road samples into the discretized modal model; see module doc."""

    def __init__(self, model: HybridModel, integration_rate: float, publish_rate: float,
                 max_gap: float = 1.0):
        ratio = integration_rate / publish_rate
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f'model.publish_rate: {publish_rate:g} Hz must divide '
                             f'model.integration_rate = {integration_rate:g} Hz')
        self.h = 1.0 / float(integration_rate)
        self.decimation = int(round(ratio))
        self._rate = Fraction(float(integration_rate))      # exact, for the output phase
        self.max_gap = float(max_gap)
        self.counters = IntegratorCounters()
        self._install(model)
        self._prev: _Road | None = None
        self._k = 0               # index of the current knot on the grid
        self._t0 = None           # grid origin
        self._z = None            # modal state at the current knot
        self._u = (0.0, 0.0)      # road (elevation, rate) at the current knot
        self._origin_ns = None    # first stamp seen by push_ns
        self._phase = 0           # knot k is an output knot if (k + phase) % decimation == 0
        self._nominal_dt = None   # smallest sample spacing seen (the road's period), s

    def _install(self, model: HybridModel):
        self.model = model
        self.discrete = model.discretize(self.h)
        self.names = self.discrete.names

    @property
    def model_speed(self) -> float:
        return self.model.params.speed

    @property
    def time(self) -> float | None:
        """Time of the current knot (s), None before the first sample."""
        return None if self._t0 is None else self._t0 + self._k * self.h

    def _equilibrium(self, u: float) -> np.ndarray:
        m = self.model.modal
        return -m.beta * u / m.lam

    def _output_phase(self, t0: float) -> int:
        """Phase of the output knots for a grid starting at ``t0`` (s, relative to push_ns's origin).

        Knot k sits at absolute time T = T0 + k h, i.e. at index q + k of the
        absolute integration grid, q = T0 / h.  The output knots are those at,
        or the last before, a multiple of the output period (decimation x h):
        ceil(q + k) % decimation == 0, i.e. (k + ceil(q)) % decimation == 0.
        Integer arithmetic on the ns stamp (q reaches 4e12 for wall-clock
        stamps), with 1e-3 h of slack for stamps rounded to the ns.
        """
        t0_abs_ns = (self._origin_ns or 0) + int(round(t0 * 1e9))
        n, d = self._rate.numerator, self._rate.denominator
        den = d * 10 ** 12                          # q - 1e-3 = (T0 n 1e3 - d 1e9) / den
        q_ceil = -(-(t0_abs_ns * n * 1000 - d * 10 ** 9) // den)
        return q_ceil % self.decimation

    @property
    def run_start_ns(self) -> int | None:
        """Stamp (ns, push_ns's time base) of the sample that started the current run."""
        return None if self._t0 is None else (self._origin_ns or 0) + int(round(self._t0 * 1e9))

    def _restart(self, s: _Road):
        self._t0, self._k = s.t, 0
        self._phase = self._output_phase(s.t)
        self._z = self._equilibrium(s.z)
        self._u = (s.z, s.zd)
        self._prev = s

    def reset(self):
        """Forget the road and the state; the next sample starts a new run."""
        self._prev, self._t0, self._z = None, None, None

    def swap(self, model: HybridModel):
        """Install ``model`` at the current knot, carrying the physical state across."""
        if self._z is not None:
            st = self.model.physical_state(self._z, *self._u)
            self._install(model)
            self._z = model.modal_state(st, *self._u)
        else:
            self._install(model)
        self.counters.swaps += 1

    def push_ns(self, stamp_ns: int, z: float, zd: float, speed: float) -> list[RideOutput]:
        """:meth:`push` for an integer-nanosecond stamp (ROS time); outputs get ``t_ns``.

        Times are taken relative to the first stamp seen, so that wall-clock
        stamps (~1.8e9 s) keep sub-nanosecond resolution in the float arithmetic.
        """
        if self._origin_ns is None:
            self._origin_ns = int(stamp_ns)
        outs = self.push((int(stamp_ns) - self._origin_ns) * 1e-9, z, zd, speed)
        for o in outs:
            o.t_ns = self._origin_ns + int(round(o.t * 1e9))
        return outs

    def push(self, t: float, z: float, zd: float, speed: float) -> list[RideOutput]:
        """Add one road sample (stamp s, elevation m, rate m/s, speed m/s); return new outputs."""
        c = self.counters
        if not all(math.isfinite(x) for x in (t, z, zd, speed)):
            c.dropped_nonfinite += 1
            return []
        s = _Road(float(t), float(z), float(zd), float(speed))
        prev = self._prev
        if prev is None:
            c.samples += 1
            self._restart(s)
            return self._emit_if_due([])
        dt = s.t - prev.t
        if dt <= 0:
            if dt < -self.max_gap:          # clock jumped back (bag loop): new run
                c.resets += 1
                c.samples += 1
                self._restart(s)
                return self._emit_if_due([])
            c.dropped_backwards += 1
            return []
        c.samples += 1
        if dt > self.max_gap:
            c.resets += 1
            self._restart(s)
            return self._emit_if_due([])
        if self._nominal_dt is not None and dt > 1.5 * self._nominal_dt:
            c.gaps += 1
        self._nominal_dt = dt if self._nominal_dt is None else min(self._nominal_dt, dt)
        # grid knots strictly after the current one, up to the new sample's stamp
        t_cur = self._t0 + self._k * self.h
        n_new = int(math.floor((s.t - t_cur) / self.h + 1e-9))
        self._prev = s
        if n_new <= 0:
            return []
        d = self.discrete
        h, t_prev, z_prev, d_prev = self.h, prev.t, prev.z, prev.zd
        span = s.t - t_prev
        u0, ud0 = self._u
        z = self._z
        outs = []
        for j in range(1, n_new + 1):
            tk = t_cur + j * h
            # cubic Hermite road between the two samples (scalar math: this is the hot path)
            a = (tk - t_prev) / span
            a2, a3 = a * a, a * a * a
            u1 = (2 * a3 - 3 * a2 + 1) * z_prev + (a3 - 2 * a2 + a) * span * d_prev \
                + (-2 * a3 + 3 * a2) * s.z + (a3 - a2) * span * s.zd
            ud1 = ((6 * a2 - 6 * a) * z_prev + (3 * a2 - 4 * a + 1) * span * d_prev
                   + (-6 * a2 + 6 * a) * s.z + (3 * a2 - 2 * a) * span * s.zd) / span
            z = d.phi * z + d.G0[:, 0] * u0 + d.G0[:, 1] * (h * ud0) + d.G1[:, 0] * u1 + d.G1[:, 1] * (h * ud1)
            u0, ud0 = u1, ud1
            if (self._k + j + self._phase) % self.decimation == 0:
                udd = ((12 * a - 6) * z_prev + (6 * a - 4) * span * d_prev + (-12 * a + 6) * s.z
                       + (6 * a - 2) * span * s.zd) / (span * span)
                y = d.output(z, u1, ud1, udd)
                outs.append(RideOutput(tk, y, s.v, self.model.params.omega_bar, self.names))
        self._k += n_new
        self._z = z
        self._u = (u0, ud0)
        c.steps += n_new
        c.outputs += len(outs)
        return outs

    def _emit_if_due(self, outs):
        """Output at a (re)start knot: the equilibrium state there."""
        if (self._k + self._phase) % self.decimation == 0:
            y = self.discrete.output(self._z, self._u[0], self._u[1], 0.0)
            outs.append(RideOutput(self._t0 + self._k * self.h, y, self._prev.v,
                                   self.model.params.omega_bar, self.names))
            self.counters.outputs += 1
        return outs
