"""Fixed-rate integration of the hybrid model driven by blocks of time-stamped road samples (sec. 6.2).

:class:`RideIntegrator` is the engine of the hybrid-model node and of the
offline ``tire-ride bag simulate``: both feed it the road blocks of the
``road/profile`` stream and get the same ride blocks and decimated samples.

* Integration grid t_k = t_0 + k h, h = 1 / ``integration_rate``; t_0 is the
  stamp of the first road sample.  Between two road samples the road is the
  cubic Hermite interpolant of (Z_r, dZ_r/dt) at both; the knots of a block
  go through :meth:`DiscreteModalModel.advance` in one call (the exact
  discretization of the truncated modal model for that interpolant).
* Outputs.  The full-rate knots are grouped by output period: a
  :class:`RideBlock` holds the knots in (T - P, T] for P = 1 / ``publish_rate``
  and T an output knot: the knot at, or for stamps off the integration grid
  the last before, a multiple of P in absolute time.  So several nodes fed the
  same clock (four corners of a vehicle) publish the same stamps, and the
  partition does not depend on how the road was cut into messages.  A push
  returns its blocks as arrays (:class:`RideBlocks`: the consecutive blocks
  of a run at once, for ``bag simulate``'s batches) and one by one
  (:attr:`PushResult.blocks`, for the node's messages).  Beside
  them, the anti-aliased single samples (:class:`RideSample`,
  :mod:`~ros2_tire_ride.model.decimation`), one per output period, stamped
  with the instant they represent: the knot D steps (the filter's group
  delay) before an output knot, so each is complete exactly when the knots of
  a period are, and a road block ending on a multiple of P brings the last
  sample a decimated output needs (no wait for the next block).
* Start and reset: the state starts in static equilibrium on the current road
  elevation (z_i = -beta_i u / lambda_i).
* Input accounting (:class:`IntegratorCounters`).  The block's ``sequence``
  (samples the source sent before it) reveals samples lost in transport
  (``lost``).  Non-finite samples and stamps that do not increase are dropped
  and counted.  A malformed block (:func:`block_fault`: elevation and
  elevation_rate of different lengths, a sample period not in (0,
  :data:`MAX_SAMPLE_PERIOD_S`] s) is refused whole, its samples counted in
  ``dropped_malformed`` (its sequence still counts: nothing is lost).  A
  stamp more than ``max_gap`` (s) after the previous sample, or one that
  jumps back by more than ``max_gap`` (a looping bag), restarts the
  integration there (``resets``); the unfinished output period is
  emitted first.  A shorter hole (more than 1.5 sample periods) is bridged by
  the Hermite interpolant: counted in ``gaps`` (holes) and ``bridged`` (knots
  inside them), and each :class:`RideBlock` says how many of its knots were
  bridged.
* Model swaps: :meth:`swap` installs a model built elsewhere (a new speed or
  new parameters) at the current knot and carries the physical state (ring
  coefficients, Z_s and their rates) across: the output has no gap.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from .decimation import StreamingDecimator, design
from .hybrid import HybridModel

__all__ = ['RideIntegrator', 'IntegratorCounters', 'RideBlock', 'RideBlocks', 'RideSample', 'PushResult',
           'block_fault', 'knot_runs', 'runs', 'MAX_SAMPLE_PERIOD_S']

_GAP_FACTOR = 1.5         # a spacing above this many sample periods is a hole in the road stream
_CACHED_SAMPLES = 65      # blocks up to this many equally spaced samples interpolate with a cached matrix
_NO_BRIDGE = np.zeros(256, bool)
_FIRST = np.zeros(1, np.int64)      # the start of a single block
#: Longest sample period of a road block, s: the largest model.max_gap (a period above max_gap restarts the
#: run at every sample); beyond it a block is not a road stream (its stamps would overflow int64 ns).
MAX_SAMPLE_PERIOD_S = 3600.0


def block_fault(period, n_elevation: int, n_rate: int, n_distance: int | None = None,
                need_distance: bool = False) -> str | None:
    """Why a road block is malformed (refused whole), or None: one cheap check per block, the same for every
    consumer of ``road/profile``.

    ``elevation`` and ``elevation_rate`` must be of one length (sample i is both); ``distance`` (if its
    length is given) of that length too, or empty where the consumer does not need it (the model runs on
    time; the roughness, ``need_distance``, on distance); the sample period finite and in (0,
    MAX_SAMPLE_PERIOD_S] s (RoadProfile.msg: > 0; a NaN fails the comparison).
    """
    if n_elevation != n_rate:
        return f'elevation has {n_elevation} samples but elevation_rate {n_rate}'
    if n_distance is not None and n_distance != n_elevation and (need_distance or n_distance):
        return f'elevation has {n_elevation} samples but distance {n_distance}'
    if not 0.0 < period <= MAX_SAMPLE_PERIOD_S:
        return f'sample_period {period!r} s is outside the allowed range (0, {MAX_SAMPLE_PERIOD_S:g}] s'
    return None


@dataclass
class IntegratorCounters:
    """What the integrator received, lost, dropped, bridged and restarted."""

    messages: int = 0
    samples: int = 0
    lost: int = 0
    dropped_nonfinite: int = 0
    dropped_backwards: int = 0
    dropped_malformed: int = 0
    gaps: int = 0
    bridged: int = 0
    resets: int = 0
    swaps: int = 0
    steps: int = 0
    blocks: int = 0
    outputs: int = 0

    #: the counters that mean the results are not those of the complete road
    LOSS = ('lost', 'dropped_nonfinite', 'dropped_backwards', 'dropped_malformed', 'gaps', 'resets')

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class RideBlock:
    """Consecutive knots of one output period: what one ``ride/state`` message carries.

    ``t0_ns`` stamp of the first knot (ns, the push time base), ``h`` step (s),
    ``y`` (knots x outputs, ``names`` order), ``u`` road elevation at the knots
    (m), ``speed`` / ``omega_bar`` of the model at the last knot, ``road_speed``
    the speed the road stream asked for, ``bridged`` knots integrated across a
    hole of the road stream, ``sequence`` knots emitted before this block.
    """

    t0_ns: int
    h: float
    y: np.ndarray
    u: np.ndarray
    names: tuple
    speed: float
    omega_bar: float
    road_speed: float
    bridged: int
    sequence: int

    @property
    def n(self) -> int:
        return self.y.shape[0]

    def stamps_ns(self) -> np.ndarray:
        return self.t0_ns + np.round(np.arange(self.n) * self.h * 1e9).astype(np.int64)

    def column(self, name: str) -> np.ndarray:
        return self.y[:, self.names.index(name)]


@dataclass
class RideSample:
    """One decimated output for the instant ``t_ns`` (D knots before an output knot): y in ``names`` order."""

    t_ns: int
    y: np.ndarray
    names: tuple

    def __getitem__(self, name):
        return float(self.y[self.names.index(name)])


@dataclass
class RideBlocks:
    """Consecutive RideBlocks of one run, as arrays: the knots of several output periods at once.

    ``y`` (knots x outputs) and ``u`` (knots) hold every knot of the blocks in
    order; block i is rows ``ends[i-1] .. ends[i]`` (from 0 for i = 0), stamped
    ``t0_ns[i]`` (its first knot, ns), with ``bridged[i]`` bridged knots;
    ``sequence`` counts the knots emitted before the first block.  ``h``,
    ``names``, ``speed``, ``omega_bar`` and ``road_speed`` are those of every
    block (see :class:`RideBlock`).
    """

    t0_ns: np.ndarray
    ends: np.ndarray
    bridged: np.ndarray
    h: float
    y: np.ndarray
    u: np.ndarray
    names: tuple
    speed: float
    omega_bar: float
    road_speed: float
    sequence: int

    def __len__(self) -> int:
        return self.ends.size

    @property
    def starts(self) -> np.ndarray:
        return _block_starts(self.ends)

    @property
    def sequences(self) -> np.ndarray:
        """Each block's ``sequence`` (knots emitted before it)."""
        return self.sequence + self.starts

    def blocks(self) -> list:
        """The same knots as one :class:`RideBlock` per output period."""
        if self.ends.size == 1:
            return [RideBlock(int(self.t0_ns[0]), self.h, self.y, self.u, self.names, self.speed, self.omega_bar,
                              self.road_speed, int(self.bridged[0]), self.sequence)]
        return [RideBlock(t0, self.h, self.y[a:b], self.u[a:b], self.names, self.speed, self.omega_bar,
                          self.road_speed, n_bridged, self.sequence + a)
                for t0, a, b, n_bridged in zip(self.t0_ns.tolist(), self.starts.tolist(), self.ends.tolist(),
                                               self.bridged.tolist())]

    def equal_runs(self):
        """``(i, j)`` of the runs of blocks i .. j-1 of one length, in order (for messages encoded at once)."""
        lengths = np.diff(self.ends, prepend=0)
        cuts = np.flatnonzero(np.diff(lengths)) + 1
        edges = [0, *cuts.tolist(), lengths.size]
        return list(zip(edges[:-1], edges[1:]))

    def last_ns(self) -> int:
        """The stamp one step after the last knot (where a continuing run's first knot sits)."""
        n_last = int(self.ends[-1] - (self.ends[-2] if self.ends.size > 1 else 0))
        return int(self.t0_ns[-1]) + round(n_last * self.h * 1e9)


def _block_starts(ends: np.ndarray) -> np.ndarray:
    """First rows of the blocks that end at rows ``ends`` (the first block from row 0); not to be written."""
    return np.concatenate(([0], ends[:-1])) if ends.size > 1 else _FIRST


def runs(items, together):
    """``items`` cut into lists of consecutive ones: ``together(run, x)`` says whether ``x`` joins the run so
    far (a non-empty list)."""
    run = []
    for x in items:
        if run and not together(run, x):
            yield run
            run = []
        run.append(x)
    if run:
        yield run


def _continues(run, b) -> bool:
    a = run[-1]
    return b.names == a.names and b.h == a.h and int(b.t0_ns[0]) == a.last_ns()


def knot_runs(batches):
    """:class:`RideBlocks` joined where each continues the one before (its first knot one step after the
    other's last, the same outputs): ``(t0_ns, knots, names)`` per run, for consumers of consecutive knots
    (the sensor stream, one push per run)."""
    for run in runs(batches, _continues):
        yield int(run[0].t0_ns[0]), np.concatenate([r.y for r in run]) if len(run) > 1 else run[0].y, run[0].names


class PushResult:
    """What a push completed: ``batches`` of ride blocks (:class:`RideBlocks`, in order) and the decimated
    samples (``sample_ns`` their instants, ``sample_y`` a row of outputs each); :attr:`blocks` and
    :attr:`samples` give the same one message at a time."""

    def __init__(self, names: tuple = ()):
        self.names = tuple(names)
        self.batches = []
        self._sample_ns, self._sample_y = [], []

    def add_samples(self, t_ns: np.ndarray, y: np.ndarray) -> None:
        if t_ns.size:
            self._sample_ns.append(t_ns)
            self._sample_y.append(y)

    @property
    def sample_ns(self) -> np.ndarray:
        return np.concatenate(self._sample_ns) if self._sample_ns else np.empty(0, np.int64)

    @property
    def sample_y(self) -> np.ndarray:
        return np.concatenate(self._sample_y) if self._sample_y else np.empty((0, len(self.names)))

    @property
    def blocks(self) -> list:
        """The :class:`RideBlock` of each output period, in order."""
        return [b for batch in self.batches for b in batch.blocks()]

    @property
    def samples(self) -> list:
        """The decimated outputs as :class:`RideSample`, in order."""
        if len(self._sample_ns) == 1 and self._sample_ns[0].size == 1:       # (the node's one a push)
            return [RideSample(int(self._sample_ns[0][0]), self._sample_y[0][0], self.names)]
        return [RideSample(t, y, self.names) for ts, Y in zip(self._sample_ns, self._sample_y)
                for t, y in zip(ts.tolist(), Y)]


def _hermite_basis(a: np.ndarray) -> np.ndarray:
    """Cubic Hermite basis at a in [0, 1]: rows h00, h10, h01, h11 and their derivatives d/da."""
    a2, a3 = a * a, a * a * a
    return np.stack([2 * a3 - 3 * a2 + 1, a3 - 2 * a2 + a, -2 * a3 + 3 * a2, a3 - a2,
                     6 * a2 - 6 * a, 3 * a2 - 4 * a + 1, -6 * a2 + 6 * a, 3 * a2 - 2 * a])


class RideIntegrator:
    """Streams road blocks into the discretized modal model; see the module doc."""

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
        self.fir = design(float(integration_rate), self.decimation)
        self.counters = IntegratorCounters()
        self._install(model)
        self.decimator = StreamingDecimator(self.fir, len(self.names))
        self._origin_ns = None    # first stamp seen: times are kept relative to it (float s)
        self._prev = None         # last road sample (t, z, zd) of the run
        self._t0 = None           # grid origin of the run, s
        self._k = 0               # index of the current knot
        self._z = None            # modal state at the current knot
        self._u = (0.0, 0.0)      # road (elevation, rate) at the current knot
        self._phase = 0           # knot k is an output knot if (k + phase) % decimation == 0
        self._seq_next = None     # sequence number expected next
        self._road_speed = math.nan
        self._period = None       # the source's sample period, s
        self._period_from_spacing = False   # no source period given: the smallest spacing seen
        self._hermite_cache = {}
        self._sent = 0            # knots emitted in blocks
        self._pend_k = 0          # index of the first knot not yet in a block
        self._pend_y = []         # rows of y (and u, bridged flags) of the unfinished output period
        self._pend_u = []
        self._pend_b = []

    def _install(self, model: HybridModel):
        self.model = model
        self.discrete = model.discretize(self.h)
        self.names = self.discrete.names
        self._fused = {}          # products of _integrate_uniform for this model

    # ---- state
    @property
    def model_speed(self) -> float:
        return self.model.params.speed

    @property
    def last_stamp_ns(self) -> int | None:
        """Stamp of the last road sample integrated (ns), None before the first."""
        return None if self._prev is None else self._ns(self._prev[0])

    @property
    def run_start_ns(self) -> int | None:
        """Stamp (ns) of the sample that started the current run."""
        return None if self._t0 is None else self._ns(self._t0)

    @property
    def delay_s(self) -> float:
        """Group delay of the decimated samples: each comes this long after its instant."""
        return self.fir.delay_s

    def _ns(self, t: float) -> int:
        return self._origin_ns + int(round(t * 1e9))

    def _equilibrium(self, u: float) -> np.ndarray:
        m = self.model.modal
        return -m.beta * u / m.lam

    def _output_phase(self, t0: float) -> int:
        """Phase of the output knots for a grid starting at ``t0`` (s, relative to the origin).

        Knot k sits at absolute time T = T0 + k h, i.e. at index q + k of the
        absolute integration grid, q = T0 / h.  The output knots are those at,
        or the last before, a multiple of the output period (decimation x h):
        ceil(q + k) % decimation == 0, i.e. (k + ceil(q)) % decimation == 0.
        Integer arithmetic on the ns stamp (q reaches 4e12 for wall-clock
        stamps), with 1e-3 h of slack for stamps rounded to the ns.
        """
        t0_abs_ns = self._ns(t0)
        n, d = self._rate.numerator, self._rate.denominator
        den = d * 10 ** 12                          # q - 1e-3 = (T0 n 1e3 - d 1e9) / den
        q_ceil = -(-(t0_abs_ns * n * 1000 - d * 10 ** 9) // den)
        return q_ceil % self.decimation

    def swap(self, model: HybridModel):
        """Install ``model`` at the current knot, carrying the physical state across."""
        if self._z is not None:
            st = self.model.physical_state(self._z, *self._u)
            self._install(model)
            self._z = model.modal_state(st, *self._u)
        else:
            self._install(model)
        self.counters.swaps += 1

    def reset(self) -> PushResult:
        """Forget the road and the state (the unfinished period is returned); the next sample starts a run."""
        out = PushResult(self.names)
        self._flush(out)
        self._prev, self._t0, self._z = None, None, None
        return out

    # ---- input
    def push_block(self, t0_ns: int, period: float, z, zd, speed: float,
                   sequence: int | None = None) -> PushResult:
        """One road message: samples at ``t0_ns + i * period`` (s), elevation ``z`` (m), rate ``zd`` (m/s).

        A malformed block (:func:`block_fault`) is refused whole (:meth:`refuse_block`)."""
        z = np.asarray(z, float)
        zd = np.asarray(zd, float)
        n = z.size
        if block_fault(period, n, zd.size) is not None:
            self.refuse_block(n, sequence)
            return PushResult(self.names)
        prev = self._prev
        # the steady case (a regular stream continuing the run) goes straight to one fused product
        if (prev is not None and n and sequence is not None and sequence == self._seq_next
                and isinstance(speed, float) and math.isfinite(speed) and 0 < period <= self.max_gap
                and np.isfinite(z).all() and np.isfinite(zd).all()):
            t0 = (int(t0_ns) - self._origin_ns) * 1e-9
            if 0 < t0 - prev[0] <= self.max_gap and abs((t0 - prev[0]) - period) <= 1e-9 * self.h \
                    and n + 1 <= _CACHED_SAMPLES:
                c = self.counters
                c.messages += 1
                c.samples += n
                self._seq_next += n
                self._period, self._period_from_spacing = float(period), False
                self._road_speed = speed
                out = PushResult(self.names)
                t_last = (int(t0_ns) + round((n - 1) * period * 1e9) - self._origin_ns) * 1e-9
                self._integrate_uniform(t0, t_last, float(period), z, zd, out)
                return out
        t_ns = int(t0_ns) + np.round(np.arange(n) * (float(period) * 1e9)).astype(np.int64)
        return self.push(t_ns, z, zd, speed, period=period, sequence=sequence)

    def refuse_block(self, n: int, sequence: int | None = None) -> None:
        """Count a road message of ``n`` samples refused whole (malformed): its sequence still counts."""
        c = self.counters
        c.messages += 1
        if sequence is not None:
            if self._seq_next is not None and sequence > self._seq_next:
                c.lost += int(sequence - self._seq_next)
            self._seq_next = int(sequence) + int(n)
        c.dropped_malformed += int(n)

    def push(self, t_ns, z, zd, speed: float, period: float | None = None,
             sequence: int | None = None) -> PushResult:
        """Road samples at stamps ``t_ns`` (integer ns); returns the completed blocks and samples.

        ``period`` (s): the source's sample period (holes are spacings above 1.5
        of it; default: the smallest spacing seen); ``sequence``: samples the
        source sent before these (for loss counting).
        """
        c = self.counters
        t_ns = np.asarray(t_ns, dtype=np.int64)
        z = np.asarray(z, float)
        zd = np.asarray(zd, float)
        n = t_ns.size
        c.messages += 1
        if sequence is not None:
            if self._seq_next is not None and sequence > self._seq_next:
                c.lost += int(sequence - self._seq_next)
            self._seq_next = int(sequence) + n
        if n == 0:
            return PushResult(self.names)
        if not (isinstance(speed, (int, float)) and math.isfinite(speed)):
            c.dropped_nonfinite += n
            return PushResult(self.names)
        if period is not None and period > 0 and math.isfinite(period):
            self._period, self._period_from_spacing = float(period), False
        self._road_speed = float(speed)
        if self._origin_ns is None:
            self._origin_ns = int(t_ns[0])
        t = (t_ns - self._origin_ns) * 1e-9
        ok = np.isfinite(z) & np.isfinite(zd)
        if not ok.all():
            c.dropped_nonfinite += int(n - ok.sum())
            t, z, zd = t[ok], z[ok], zd[ok]
        out = PushResult(self.names)
        start = 0
        m = t.size
        while start < m:
            if self._prev is None:
                self._restart(t[start], z[start], zd[start], out)
                c.samples += 1
                start += 1
                continue
            # the samples that continue the run: increasing, each within max_gap of the one before
            prev_t = self._prev[0]
            d = np.diff(np.concatenate([[prev_t], t[start:]]))
            bad = np.nonzero((d <= 0) | (d > self.max_gap))[0]
            stop = start + (int(bad[0]) if bad.size else m - start)
            if stop > start:
                self._integrate(t[start:stop], z[start:stop], zd[start:stop], out)
                c.samples += stop - start
                start = stop
                continue
            dt = d[0]                  # sample `start` breaks the run
            if dt <= 0 and dt >= -self.max_gap:
                c.dropped_backwards += 1
                start += 1
                continue
            c.resets += 1              # a long hole, or a jump back (bag loop): new run there
            self._flush(out)
            self._restart(t[start], z[start], zd[start], out)
            c.samples += 1
            start += 1
        return out

    def _restart(self, t: float, z: float, zd: float, out: PushResult):
        self._t0, self._k = float(t), 0
        self._phase = self._output_phase(self._t0)
        self._z = self._equilibrium(z)
        self._u = (float(z), float(zd))
        self._prev = (float(t), float(z), float(zd))
        self._pend_k = 0
        self._pend_y, self._pend_u, self._pend_b = [], [], []
        # decimated instants D knots before the output knots: their filter window ends on an output knot
        self.decimator.reset(self._phase + self.fir.delay)
        y0 = self.discrete.output(self._z, z, zd, 0.0)
        self._append(y0[None, :], np.array([z]), np.zeros(1, bool), out)

    def _integrate_uniform(self, t0: float, t_last: float, period: float, zs, zds, out: PushResult):
        """The samples t0 + i period (s) up to t_last, the first one period after the previous sample: one product.

        Knots (u, h u') are linear in the samples' (Z, Z' s) through the Hermite
        interpolant, and the outputs and the next state are linear in those knots
        and the modal state (:meth:`DiscreteModalModel._lifted_steps`): the two maps
        are multiplied once per pattern of knots (cached until the model changes).
        """
        h = self.h
        n = zs.size
        t_cur = self._t0 + self._k * h
        prev_t, prev_z, prev_zd = self._prev
        n_new = int(math.floor((t_last - t_cur) / h + 1e-9))
        self._prev = (t_last, float(zs[-1]), float(zds[-1]))
        if n_new <= 0:
            return
        key = (n + 1, n_new, round((t_cur - prev_t) / period * 1e9), round(h / period * 1e9))
        fused = self._fused.get(key)
        if fused is None:
            fused = self._fused[key] = self._fuse(n + 1, n_new, (t_cur - prev_t) / period, h / period, period)
        Fy, Fz, Fu, phin = fused
        w = np.empty(2 * n + 4)
        w[0], w[1] = self._u[0], h * self._u[1]
        w[2], w[3:n + 3] = prev_z, zs
        w[n + 3], w[n + 4:] = prev_zd * period, zds * period
        zc = self._z
        y = (np.concatenate((w, zc.real, zc.imag)) @ Fy).reshape(n_new, -1)
        self._z = phin * zc + w @ Fz
        uk = w[2:] @ Fu                            # road elevation at the knots, and h u' at the last
        self._u = (float(uk[n_new - 1]), float(uk[n_new]) / h)
        self._k += n_new
        self.counters.steps += n_new
        self._append(y, uk[:n_new], _NO_BRIDGE[:n_new] if n_new <= _NO_BRIDGE.size else np.zeros(n_new, bool),
                     out)

    def _fuse(self, m: int, n_new: int, offset: float, ratio: float, s: float):
        """(Fy, Fz, Fu, phi^n) of :meth:`_integrate_uniform` for one pattern of knots."""
        A = self._hermite_matrix(m, n_new, offset, ratio)      # [u; u' s] at the knots from [Z; Z' s]
        M, Rz, phin = self.discrete._lifted_steps(n_new)
        h = self.h
        E = np.zeros((2 * (n_new + 1), 2 + 2 * m))            # knots [u, h u'] from [u_cur, h u'_cur, Z, Z' s]
        E[0, 0] = E[1, 1] = 1.0
        E[2::2, 2:] = A[:n_new]
        E[3::2, 2:] = (h / s) * A[n_new:]
        nx = 2 * (n_new + 1)
        Fy = np.vstack([E.T @ M[:nx], M[nx:]])
        Fz = E.T @ Rz
        Fu = np.vstack([A[:n_new], (h / s) * A[-1:]]).T       # u at the knots, h u' at the last
        return Fy, Fz, Fu, phin

    def _integrate(self, ts, zs, zds, out: PushResult):
        """Advance over the samples ``ts`` (s, increasing, the first after the previous sample)."""
        c = self.counters
        h = self.h
        t_cur = self._t0 + self._k * h
        n_new = int(math.floor((ts[-1] - t_cur) / h + 1e-9))
        prev_t, prev_z, prev_zd = self._prev
        T = np.concatenate(([prev_t], ts))
        Z = np.concatenate(([prev_z], zs))
        ZD = np.concatenate(([prev_zd], zds))
        self._prev = (float(ts[-1]), float(zs[-1]), float(zds[-1]))
        span = np.diff(T)
        if self._period is None or self._period_from_spacing:
            self._period_from_spacing = True
            self._period = min(self._period or math.inf, float(span.min()))
        lo, hi = float(span.min()), float(span.max())
        uniform = T.size <= _CACHED_SAMPLES and hi - lo <= 1e-9 * h
        if uniform:
            n_holes = span.size if lo > _GAP_FACTOR * self._period else 0
        else:
            holes = span > _GAP_FACTOR * self._period
            n_holes = int(holes.sum())
        c.gaps += n_holes
        if n_new <= 0:
            return
        if uniform:
            # the same pattern of knots in every block of a regular stream: one cached product
            A = self._hermite_matrix(T.size, n_new, (t_cur - prev_t) / lo, h / lo)
            uv = A @ np.concatenate((Z, ZD * lo))
            u, ud = uv[:n_new], uv[n_new:] / lo
            bridged = np.full(n_new, n_holes > 0)
        else:
            tk = t_cur + h * np.arange(1, n_new + 1)
            i = np.clip(np.searchsorted(T, tk - 1e-12 * h, side='left'), 1, T.size - 1)   # T[i-1] < tk <= T[i]
            s = span[i - 1]
            a = (tk - T[i - 1]) / s
            hb = _hermite_basis(a)
            u = hb[0] * Z[i - 1] + hb[1] * ZD[i - 1] * s + hb[2] * Z[i] + hb[3] * ZD[i] * s
            ud = (hb[4] * Z[i - 1] + hb[5] * ZD[i - 1] * s + hb[6] * Z[i] + hb[7] * ZD[i] * s) / s
            bridged = holes[i - 1]
        c.bridged += int(bridged.sum()) if n_holes else 0
        y, self._z = self.discrete.advance(np.concatenate(([self._u[0]], u)),
                                           np.concatenate(([self._u[1]], ud)), self._z)
        self._u = (float(u[-1]), float(ud[-1]))
        self._k += n_new
        c.steps += n_new
        self._append(y, u, bridged, out)

    def _hermite_matrix(self, m: int, n_new: int, offset: float, ratio: float) -> np.ndarray:
        """[u; u' s] at n_new knots from [Z; Z' s] at m equally spaced samples (spacing s).

        The first knot is (offset + ratio) s after sample 0, the next ones ratio s apart.
        """
        key = (m, n_new, round(offset * 1e9), round(ratio * 1e9))
        A = self._hermite_cache.get(key)
        if A is None:
            x = offset + ratio * np.arange(1, n_new + 1)            # in sample spacings from sample 0
            i = np.clip(np.ceil(x - 1e-9).astype(int), 1, m - 1)   # piece (i-1, i)
            hb = _hermite_basis(x - (i - 1))
            A = np.zeros((2 * n_new, 2 * m))
            r = np.arange(n_new)
            for row, basis in ((r, hb[:4]), (r + n_new, hb[4:])):
                A[row, i - 1] = basis[0]
                A[row, m + i - 1] = basis[1]
                A[row, i] = basis[2]
                A[row, m + i] = basis[3]
            if len(self._hermite_cache) > 64:
                self._hermite_cache.clear()
            self._hermite_cache[key] = A
        return A

    # ---- output
    def _append(self, y, u, bridged, out: PushResult):
        """Knots up to the current one (``y`` the newest rows): complete blocks and decimated samples."""
        idx, vals = self.decimator.push(y)
        if idx.size:
            out.add_samples(self._stamps_ns(idx), vals)
            self.counters.outputs += int(idx.size)
        self._pend_y.append(y)
        self._pend_u.append(u)
        self._pend_b.append(bridged)
        k_first, k_last = self._pend_k, self._k
        R = self.decimation
        # output knots in [k_first, k_last]: the ends of complete periods
        first_out = k_first + ((-(k_first + self._phase)) % R)
        if first_out > k_last:
            return
        Y = np.concatenate(self._pend_y)
        U = np.concatenate(self._pend_u)
        B = np.concatenate(self._pend_b)
        ends = np.arange(first_out - k_first + 1, k_last - k_first + 2, R)      # the complete periods
        stop = int(ends[-1])
        self._emit(Y[:stop], U[:stop], B[:stop], ends, out)
        self._pend_y, self._pend_u, self._pend_b = [Y[stop:]], [U[stop:]], [B[stop:]]
        self._pend_k = k_first + stop

    def _stamps_ns(self, k: np.ndarray) -> np.ndarray:
        """Stamps (ns) of the knots ``k`` of the run (:meth:`_ns` of each)."""
        if k.size == 1:                    # (the node's one block or sample a push)
            return np.array([self._ns(self._t0 + int(k[0]) * self.h)], np.int64)
        return self._origin_ns + np.rint((self._t0 + k * self.h) * 1e9).astype(np.int64)     # (round's ties)

    def _emit(self, Y, U, B, ends, out: PushResult) -> None:
        """The pending knots ``Y`` (from knot ``_pend_k`` on) as the blocks ending at rows ``ends``."""
        starts = _block_starts(ends)
        bridged = np.add.reduceat(B, starts).astype(np.int64) if B.any() else np.zeros(ends.size, np.int64)
        out.batches.append(RideBlocks(self._stamps_ns(self._pend_k + starts), ends, bridged, self.h, Y, U,
                                      self.names, self.model_speed, self.model.params.omega_bar, self._road_speed,
                                      self._sent))
        self._sent += int(ends[-1])
        self.counters.blocks += int(ends.size)

    def _flush(self, out: PushResult) -> None:
        """The unfinished period as a (short) block, before a restart."""
        if self._t0 is None or not self._pend_y:
            return
        Y = np.concatenate(self._pend_y)
        if not Y.shape[0]:
            return
        self._emit(Y, np.concatenate(self._pend_u), np.concatenate(self._pend_b), np.array([Y.shape[0]]), out)
        self._pend_y, self._pend_u, self._pend_b = [], [], []
