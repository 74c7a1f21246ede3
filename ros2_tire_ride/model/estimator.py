"""Streaming virtual sensor: the logic of ``ride_observer_node`` and of the offline ``tire-ride bag estimate``.

:class:`ObserverStream` turns sensor readings as they come (one sensor at a
time, any order between sensors, in chunks of any size) and speeds (road
blocks, odometry) into fixed-lag estimates (:class:`Estimate`) of the
:class:`~ros2_tire_ride.model.observer.RideObserver`.  Pure numpy/scipy, no
ROS imports: the node and the offline tool feed it the same readings and get the
same numbers.

Readings.  ``push_reading(sensor, t_ns, value)`` with ``sensor`` one of the
stream's sensors ('body', 'hub', 'travel': raw values with gravity as the
sensors give them) and ``t_ns`` the instant the reading represents, a
multiple of 1 / ``sensors.rate`` (a stamp off that grid by more than 1 us,
or an instant builtin_interfaces/Time cannot carry, 2^31 s on, is refused,
``dropped_offgrid``).  The instants are processed strictly in
time order, each one RideObserver step:

* an instant is processed when every sensor has a reading for it, or, when
  one is missing, once every sensor has a reading for a later instant (the
  missing one is then NaN, counted ``missing``), or by :meth:`flush` (end of
  data, a wall-clock timeout: the caller decides), or when it is more than
  ``model.max_gap`` older than the newest reading (a sensor that went
  silent);
* instants with no reading at all between two processed ones are
  predict-only steps (``gaps``; the std grows); a hole longer than
  ``model.max_gap``, or a reading more than ``model.max_gap`` before the
  last instant processed (a restarted source, a looping bag), restarts the
  filter from its prior (``resets``);
* a non-finite value is treated as missing (``dropped_nonfinite``), and so is
  one no such sensor reads (:data:`PLAUSIBLE_READING`, ``dropped_range``); a
  reading for an instant already processed is dropped (``dropped_late``),
  a second one for an instant pending too (``dropped_duplicate``);
* a reading more than ``model.max_gap`` ahead of the newest reading or behind
  the last instant processed is held, not acted on, until another reading
  within ``model.max_gap`` of it confirms the jump (then the restart or the
  hole above); if its own sensor's next reading is back on the old stamps, or
  the data end first, it was a lone outlier stamp (``dropped_outlier``): one
  bad stamp neither restarts the filter twice nor leaves every later instant
  short of that sensor.

Estimates.  Each step returns the fixed-lag estimate of the instant
``lag_steps`` = round(lag x rate) before it (:attr:`Estimate.t_ns`; before
the lag has filled nothing is returned), with the speed of the design used
and the missing sensors (bits: 0 body, 1 hub, 2 travel) and the NIS of the
newest step (as ``RideEstimate`` carries them).  When the filter restarts
or a new design is swapped in, the fixed-lag buffers of RideObserver start
again: the instants still held are returned then, each with the lag it has
(:attr:`Estimate.lag` smaller than the nominal one), so every processed
instant is estimated once.  ``flush(tail=True)`` returns them at the end of
the data too.

Speed.  ``push_speed(t_ns, speed)``: the speed in force from ``t_ns`` on.
The design is built at the first speed known; a change beyond
``model.speed_tolerance`` from the running design's speed (or
:meth:`set_values` with new model parameters) asks for a new one:
:meth:`needs_design` gives the speed, :meth:`build` builds it (pure, ~0.05-1
s: a node calls it in a worker thread), :meth:`install` puts it in.  With
``hold_for_design`` (a node under simulated time, the offline tool) the
instants wait from the first one at the new speed until :meth:`install`, so
the swap happens exactly there whatever the build time; otherwise the
running design goes on and the swap happens at the next instant processed
after :meth:`install`.  ``auto_build=True`` builds synchronously inside the
push calls (offline).  A speed the parameters refuse (not finite, <= 0, at
or above the ring's critical speed) is refused once (``refused_speeds``,
:attr:`refused` says why) and the running design kept.  With
``wait_for_speed`` (a node under simulated time, the offline tool) an
instant also waits until the speed stream has reached it (``push_speed``'s
``until_ns``: a road block its last sample, odometry its stamp), or until
the readings are more than ``model.max_gap`` past it (a silent speed
source), or :meth:`flush`: readings and speed come on other topics, and a
reading that overtakes the speed message of its instant must not run at the
old speed.
"""
from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .observer import RideObserver, build_observer
from .parameters import ParameterError, hybrid_from_flat
from .sensors import G0, SENSOR_OUTPUTS, noise_from_values, observer_sensors
from .statistics import MIN_PREDICTION_SPEED

__all__ = ['Estimate', 'ObserverStream', 'MISSING_BITS', 'OFFGRID_NS', 'MAX_LAG_STEPS', 'design_values_changed',
           'stream_grid']

#: ``missing`` bits of an Estimate (and of ride_observer_node's RideEstimate)
MISSING_BITS = {'body': 1, 'hub': 2, 'travel': 4}
#: a reading stamped further than this from a multiple of 1 / rate is refused
OFFGRID_NS = 1000
_FAR = 2 ** 62
#: parameters the design depends on (a change asks for a new design)
DESIGN_KEYS = ('tire.', 'vehicle.', 'model.harmonics', 'model.max_frequency', 'road.model', 'road.n_min',
               'road.n_max')


#: most fixed-lag steps (observer.lag x sensors.rate): the lag buffers hold this many covariances of the outputs
MAX_LAG_STEPS = 400


def stream_grid(rate: float, lag: float) -> tuple:
    """(sample period in whole ns, fixed-lag steps) of an observer at ``rate`` Hz with ``lag`` s, or
    ParameterError: the readings sit on the multiples of the period, so it must be a whole number of ns (a
    period rounded to ns would drift off the readings' stamps: 300 Hz is 3333333.33 ns); the lag costs
    memory and time per step in proportion to its steps."""
    period = 1e9 / rate
    if abs(period - round(period)) > 1e-6:
        raise ParameterError('sensors.rate', f'{rate:g} Hz has a period of {period:.2f} ns; the observer needs a '
                             'whole number of ns (rates dividing 1e9: 100, 125, 200, 250, 400, 500, 1000 Hz, ...)')
    steps = int(round(lag * rate))
    if steps > MAX_LAG_STEPS:
        raise ParameterError('observer.lag', f'{lag:g} s at sensors.rate {rate:g} Hz is {steps} steps; allowed at '
                             f'most {MAX_LAG_STEPS} (a lag of {MAX_LAG_STEPS / rate:g} s at this rate)')
    return int(round(period)), steps


def design_values_changed(old: Mapping, new: Mapping) -> bool:
    """Whether the parameters an observer design is built from differ between ``old`` and ``new``."""
    keys = {k for k in set(old) | set(new) if any(k.startswith(p) if p.endswith('.') else k == p
                                                   for p in DESIGN_KEYS)}
    return any(old.get(k) != new.get(k) for k in keys)


@dataclass
class Estimate:
    """The fixed-lag estimate of one instant.

    ``t_ns``: the instant estimated (a multiple of 1 / rate); ``values`` /
    ``std``: by observer output name (``design.output_names``: T_z, T_x, Z_u,
    X_u, Z_s, hub, a_s, Z_r, Z_s_rate, hub_acc, travel, Z_r_rate, T_z_lp,
    T_x_lp, bias_*); ``lag`` (s): how much later the newest instant used is
    (the nominal lag, less for the instants returned at a restart or swap);
    ``speed`` (m/s) of the design used; ``missing`` (:data:`MISSING_BITS`) and
    ``nis`` (NaN without an update) of the newest step.
    """

    t_ns: int
    values: dict
    std: dict
    lag: float
    speed: float
    missing: int
    nis: float


#: the largest magnitude a reading can have (SI): 1000 g for the accelerometers (automotive crash sensors
#: saturate at 500 g, the ADXL313 of the defaults at 4 g), 10 m of suspension travel; beyond it a reading is
#: refused (``dropped_range``): a 1e20 m/s^2 reading kept the estimates off for seconds, 1e308 made them NaN
PLAUSIBLE_READING = {'body': 1000 * G0, 'hub': 1000 * G0, 'travel': 10.0}
#: instants at or beyond 2^31 s (either way) have no builtin_interfaces/Time (int32 seconds)
_TIME_LIMIT_NS = 2 ** 31 * 1_000_000_000


def _new_counters(sensors) -> dict:
    c = {f'received_{s}': 0 for s in SENSOR_OUTPUTS}
    c.update(instants=0, estimates=0, missing=0, gaps=0, resets=0, swaps=0, refused_speeds=0,
             dropped_nonfinite=0, dropped_range=0, dropped_late=0, dropped_duplicate=0, dropped_offgrid=0,
             dropped_no_design=0, dropped_outlier=0, ignored=0)
    return c


class ObserverStream:
    """Readings and speeds in, :class:`Estimate` lists out (module doc).

    ``values``: flat parameter values (``load_parameter_file``, a node's
    parameters): ``sensors.rate``, ``sensors.*`` noise, ``observer.sensors`` /
    ``observer.lag`` (unless ``sensors`` / ``lag`` given), ``road.model``,
    ``road.n_min`` / ``road.n_max`` (the road prior), the model and
    ``model.speed_tolerance``, ``model.max_gap``.  ``speed``: a speed in force
    from the start (else the first :meth:`push_speed`).
    """

    #: counters that mean input was lost (dropped, missing, bridged by prediction, restarted)
    LOSS = ('missing', 'gaps', 'resets', 'dropped_nonfinite', 'dropped_range', 'dropped_late', 'dropped_duplicate',
            'dropped_offgrid', 'dropped_no_design', 'dropped_outlier')

    def __init__(self, values: Mapping, sensors: Sequence[str] | str | None = None, lag: float | None = None,
                 speed: float | None = None, *, hold_for_design: bool = False, auto_build: bool = False,
                 record: bool = False, wait_for_speed: bool = False):
        self.values = dict(values)
        if sensors is None:
            sensors = observer_sensors(self.values)
        elif isinstance(sensors, str):
            sensors = tuple(sensors.split('+'))
        self.sensors = tuple(sensors)
        for s in self.sensors:
            if s not in SENSOR_OUTPUTS:
                raise ValueError(f'sensors: {s!r} is not allowed; allowed: ' + ', '.join(SENSOR_OUTPUTS))
        if len(set(self.sensors)) != len(self.sensors) or not self.sensors:
            raise ValueError(f'sensors: {self.sensors!r}: one or more distinct sensors')
        self.lag = float(self.values['observer.lag'] if lag is None else lag)
        self.rate = float(self.values['sensors.rate'])
        self.period_ns, self.lag_steps = stream_grid(self.rate, self.lag)
        self.noise = noise_from_values(self.values)
        self.hold_for_design = bool(hold_for_design)
        #: an instant waits until the speed stream has reached it (``push_speed``'s ``until_ns``): under a
        #: simulated clock the readings and the speed come on other topics, in either order
        self.wait_for_speed = bool(wait_for_speed)
        self._covered = None                       # the speed stream has reached this stamp (ns)
        self.auto_build = bool(auto_build)
        self.counters = _new_counters(self.sensors)
        #: with ``record``: (instant index, measurement row or None) of every step, what the filter used
        self.rows: list | None = [] if record else None
        self.design = None
        self.observer: RideObserver | None = None
        self.refused: tuple | None = None         # (speed, reason) of the last refused speed
        self._col = {s: j for j, s in enumerate(self.sensors)}
        self._n = len(self.sensors)
        self._all = (1 << self._n) - 1
        self._all_bits = sum(MISSING_BITS[s] for s in self.sensors)
        self._version = 0                          # bumped by set_values: designs built before are stale
        self._snapshot = (self.values, 0)          # (values, version) for build(): one assignment, thread-safe
        self._incoming = None                      # installed design waiting for the next instant
        self._speeds: list[tuple[int, float]] = []  # (t_ns, speed) in force from t_ns, sorted
        self._speed_ts: list[int] = []
        self._last_pushed = None                   # last valid speed pushed
        self._pending: dict[int, np.ndarray] = {}  # instant index -> readings (NaN: none yet)
        self._have: dict[int, int] = {}            # instant index -> readings present
        self._keys: list[int] = []                 # pending instant indices, sorted
        self._newest = {}                          # sensor -> newest instant index received
        self._jump = None                          # (sensor, k, value): a reading far from the stream, unconfirmed
        self._last_k = None                        # last instant index processed (stepped)
        self._base_k = None                        # instant of RideObserver step 0 (since reset/swap)
        self._steps = 0                            # RideObserver steps since reset/swap
        self._emitted = -1                         # last step index (since reset/swap) estimated
        self._holding = None                       # instant index held for a design
        self._names = ()
        self._missing_bits = 0
        if speed is not None:
            self.push_speed(None, speed)

    # ------------------------------------------------------------------ parameters
    @property
    def tolerance(self) -> float:
        return float(self.values.get('model.speed_tolerance', 0.1))

    @property
    def max_gap_steps(self) -> int:
        return int(math.floor(float(self.values.get('model.max_gap', 1.0)) * self.rate + 1e-9))

    def set_values(self, values: Mapping) -> list:
        """New parameter values (a node's runtime change).  The sensor set, rate, lag and noise stay those
        of the start; a change of what the design is built from (tire, vehicle, model, road prior) asks for
        a new design (:meth:`needs_design`).  Returns the estimates it released (none, usually)."""
        old, self.values = self.values, dict(values)
        if design_values_changed(old, self.values):
            self._version += 1
            self.refused = None
        self._snapshot = (self.values, self._version)
        return self._process()

    # ------------------------------------------------------------------ speed and designs
    def _check_speed(self, v: float) -> str | None:
        """Why the parameters refuse speed ``v`` (None: they take it)."""
        if not math.isfinite(v) or v <= 0:
            return f'speed {v!r} m/s: must be finite and > 0'
        if v < MIN_PREDICTION_SPEED:           # (the design's road prior degenerates: scipy's 'infs or NaNs')
            return (f'speed {v!r} m/s: below the {MIN_PREDICTION_SPEED:g} m/s the observer is designed for (its road '
                    'prior, the band v n_min .. v n_max, shrinks to nothing)')
        try:
            hybrid_from_flat(self.values, speed=v)
        except ValueError as exc:
            return str(exc)
        return None

    def _same_refusal(self, v: float) -> bool:
        """Whether ``v`` is the speed refused last (within the tolerance; any NaN is the same NaN)."""
        r = self.refused
        if r is None:
            return False
        if math.isnan(v) or math.isnan(r[0]):
            return math.isnan(v) and math.isnan(r[0])
        return r[0] == v or abs(r[0] - v) <= self.tolerance

    def _refuse(self, v: float, reason: str) -> bool:
        """Record a refused speed; True if it is a new refusal (counted)."""
        if self._same_refusal(v):
            return False
        self.refused = (v, reason)
        self.counters['refused_speeds'] += 1
        return True

    def push_speed(self, t_ns: int | None, speed: float, until_ns: int | None = None) -> list:
        """The speed (m/s) in force from ``t_ns`` on (None: from the start); ``until_ns``: the source has
        said everything up to there (a road block: its last sample; default ``t_ns``).  Returns released
        estimates."""
        v = float(speed)
        t = -(2 ** 62) if t_ns is None else int(t_ns)
        cov = t if until_ns is None else int(until_ns)
        if self._covered is None or t < (self._speed_ts[-1] if self._speed_ts else t) or cov > self._covered:
            self._covered = cov                    # (a source that went back starts again)
        last = self._last_pushed
        if last is None or v != last:
            ref = self.design.speed if self.design is not None else last
            if ref is None or not abs(v - ref) <= self.tolerance:
                if self._same_refusal(v):
                    return []                      # refused already: decided once per change
                why = self._check_speed(v)
                if why is not None:
                    self._refuse(v, why)
                    return []
                self.refused = None
            self._last_pushed = v
        if self._speeds and t < self._speed_ts[-1]:
            i = bisect.bisect_left(self._speed_ts, t)      # the source went back: later entries are void
            del self._speeds[i:], self._speed_ts[i:]
        if not self._speeds or self._speeds[-1][1] != v:
            self._speeds.append((t, v))
            self._speed_ts.append(t)
        return self._process()

    def speed_at(self, t_ns: int) -> float | None:
        """The speed in force at ``t_ns`` (the first one known before its stamp; None: none yet)."""
        if not self._speeds:
            return None
        i = bisect.bisect_right(self._speed_ts, int(t_ns)) - 1
        return self._speeds[max(i, 0)][1]

    def _prune_speeds(self, t_ns: int):
        i = bisect.bisect_right(self._speed_ts, int(t_ns)) - 1
        if i > 0:
            del self._speeds[:i], self._speed_ts[:i]


    def _wants(self, v: float | None) -> bool:
        """Whether the running design (or the one installed for the next instant) is not the one for ``v``."""
        if v is None or self._same_refusal(v):
            return False
        d = self._incoming or self.design
        if d is None or self._version != d._stream_version:
            return True
        return abs(v - d.speed) > self.tolerance

    def needs_design(self) -> float | None:
        """The speed a new design is wanted for (build it, :meth:`install` it), or None.

        Before the first design: the speed of the first instant received (else the newest one pushed).
        With ``hold_for_design``: the speed of the instant held for it (nothing ahead of time, so the swap
        instant never depends on how long a build takes); otherwise the newest speed pushed.
        """
        if self.design is None and self._incoming is None:
            v = self.speed_at(self._keys[0] * self.period_ns) if self._keys else self._newest_speed()
        elif self.hold_for_design:
            if self._holding is None:
                return None
            v = self.speed_at(self._holding * self.period_ns)
        else:
            v = self._newest_speed()
        return v if self._wants(v) else None

    def _newest_speed(self) -> float | None:
        return self._speeds[-1][1] if self._speeds else None

    def build(self, speed: float | None = None):
        """A design for ``speed`` (default :meth:`needs_design`) from the current values: pure, no state
        changed (safe in a worker thread).  Raises ValueError (ParameterError) for a refused speed."""
        values, version = self._snapshot
        v = self.needs_design() if speed is None else float(speed)
        if v is None:
            raise ValueError('no speed known: nothing to build a design for')
        d = build_observer(values, v, sensors=self.sensors, rate=self.rate, noise=self.noise)
        d._stream_version = version
        return d

    def refuse(self, speed: float, reason: str) -> list:
        """A design build for ``speed`` failed (the caller's worker): the speed is refused, the running
        design kept; the instants held for it go on.  Returns released estimates."""
        self._refuse(float(speed), reason)
        self._holding = None
        return self._process()

    def install(self, design) -> list:
        """Put ``design`` in: at once before the first step (or right after a restart), else swapped in at
        the next instant processed (carrying state and covariance).  Returns the estimates it released
        (the instants held for it)."""
        if getattr(design, '_stream_version', None) is None:
            design._stream_version = self._version
        if tuple(design.measurement_names) != self.sensors:
            raise ValueError(f"design sensors {design.measurement_names} are not the stream's {self.sensors}")
        if abs(design.rate - self.rate) > 1e-9:
            raise ValueError(f"design rate {design.rate:g} Hz is not the stream's {self.rate:g} Hz")
        self._put(design)
        self._holding = None
        return self._process()

    def _put(self, design):
        if self.observer is None or self._steps == 0:
            self._set_fresh(design)
        else:
            self._incoming = design

    def _set_fresh(self, design):
        """``design`` from scratch (the prior): no step since the start or the last restart."""
        self.design = design
        self.observer = RideObserver(design, lag=self.lag)
        self._names = design.output_names
        self._incoming = None
        self._steps = 0
        self._emitted = -1
        self._base_k = None

    # ------------------------------------------------------------------ readings
    def push_reading(self, sensor: str, t_ns: int, value: float) -> list:
        """One reading of ``sensor`` for the instant ``t_ns``; returns the estimates it completed."""
        c = self.counters
        j = self._col.get(sensor)
        if j is None:
            c['ignored'] += 1
            return []
        c[f'received_{sensor}'] += 1
        t_ns = int(t_ns)
        P = self.period_ns
        k = (t_ns + P // 2) // P
        if abs(t_ns - k * P) > OFFGRID_NS or not -_TIME_LIMIT_NS <= k * P < _TIME_LIMIT_NS:
            c['dropped_offgrid'] += 1
            return []
        out = []
        jump = self._jump
        if jump is not None:
            if abs(k - jump[1]) <= self.max_gap_steps:
                self._jump = None
                out += self._take(*jump)          # a second reading there: the jump is real (restart, hole)
            elif sensor == jump[0]:
                self._jump = None
                c['dropped_outlier'] += 1         # its sensor went on without it: a lone outlier stamp
        if self._far(k):
            if self._jump is not None:
                c['dropped_outlier'] += 1         # one unconfirmed jump at a time: the newer one waits
            self._jump = (sensor, k, value)       # acted on when a reading near it confirms it
            return out
        return out + self._take(sensor, k, value)

    def _far(self, k: int) -> bool:
        """Whether instant ``k`` is more than model.max_gap ahead of the newest reading or behind the last
        instant processed."""
        g = self.max_gap_steps
        return bool(self._newest) and k - max(self._newest.values()) > g or \
            self._last_k is not None and self._last_k - k > g

    def _take(self, sensor: str, k: int, value: float) -> list:
        c = self.counters
        j = self._col[sensor]
        out = []
        if self._last_k is not None and k <= self._last_k:
            if self._last_k - k <= self.max_gap_steps:
                c['dropped_late'] += 1
                return []
            out += self._restart_back()
        row = self._pending.get(k)
        if row is None:
            row = np.full(self._n, np.nan)
            self._pending[k] = row
            self._have[k] = 0
            if not self._keys or k > self._keys[-1]:
                self._keys.append(k)
            else:
                bisect.insort(self._keys, k)
        elif self._have[k] & (1 << j):
            c['dropped_duplicate'] += 1
            return out
        self._have[k] |= 1 << j
        v = float(value)
        if not math.isfinite(v):
            c['dropped_nonfinite'] += 1
        elif abs(v) > PLAUSIBLE_READING[sensor]:
            c['dropped_range'] += 1          # no such sensor reads that: one would throw the filter off for good
        else:
            row[j] = v
        if k > self._newest.get(sensor, -(2 ** 62)):
            self._newest[sensor] = k
        return out + self._process()

    def push_readings(self, sensor: str, t_ns, values) -> list:
        """Several readings of one sensor (sequences of stamps and values)."""
        out = []
        for t, v in zip(np.asarray(t_ns, np.int64).tolist(), np.asarray(values, float).tolist()):
            out += self.push_reading(sensor, t, v)
        return out

    def flush(self, up_to_ns: int | None = None, tail: bool = False) -> list:
        """Process the pending instants up to ``up_to_ns`` (None: all), missing readings NaN (under
        ``hold_for_design`` a design being waited for is still waited for).  ``tail``: then also return
        the instants the fixed lag still holds (end of data; each with the lag it has)."""
        limit = _FAR if up_to_ns is None else int(up_to_ns) // self.period_ns
        out = self._process(limit)
        if tail and self._jump is not None:
            self._jump = None                     # the data ended before anything confirmed it
            self.counters['dropped_outlier'] += 1
        if tail and not self._keys:
            out += self._tail()
        return out

    @property
    def newest_ns(self) -> int | None:
        """Stamp of the newest reading received (any sensor; since the last restart)."""
        return max(self._newest.values()) * self.period_ns if self._newest else None

    @property
    def last_ns(self) -> int | None:
        """Stamp of the last instant processed (None: none since the start or the last restart)."""
        return None if self._last_k is None else self._last_k * self.period_ns

    @property
    def pending(self) -> int:
        """Instants received and not processed yet."""
        return len(self._keys)

    @property
    def holding(self) -> bool:
        """Whether instants wait for a design (the first one, or a speed change under hold_for_design)."""
        return bool(self._keys) and (self._holding is not None or self.design is None)

    # ------------------------------------------------------------------ processing
    def _ready(self, k: int, limit: int | None) -> bool:
        if self._have[k] == self._all:
            return True
        if limit is not None and k <= limit:
            return True
        newest = self._newest
        if len(newest) == self._n and min(newest.values()) > k:
            return True
        return max(newest.values()) - k > self.max_gap_steps       # a silent sensor holds the others no longer

    def _process(self, limit: int | None = None, hold: bool = True) -> list:
        out = []
        c = self.counters
        while self._keys:
            k = self._keys[0]
            if not self._ready(k, limit):
                break
            if self.wait_for_speed and limit is None and (self._covered is None or self._covered < k * self.period_ns) \
                    and max(self._newest.values()) - k <= self.max_gap_steps:
                break                             # the speed of this instant may still come
            if self.design is None:
                if self.auto_build and self.needs_design() is not None:
                    self._auto(self.needs_design())
                    continue
                if max(self._newest.values()) - k > self.max_gap_steps or not hold:
                    self._pop(k)                  # nothing to run with, and no longer worth holding
                    c['dropped_no_design'] += 1
                    continue
                break
            v = self.speed_at(k * self.period_ns)
            if self._wants(v):
                if self.auto_build:
                    if self._auto(v):
                        continue                  # (swapped in just below, at this instant)
                elif self.hold_for_design and hold:
                    self._holding = k
                    break
            self._holding = None
            if self._incoming is not None:
                out += self._swap()
            self._prune_speeds(k * self.period_ns)
            if self._last_k is not None:          # the instants between: predict-only, or a restart
                gap = k - self._last_k - 1
                if gap > self.max_gap_steps:
                    out += self._restart(keep_newest=True)
                elif gap > 0:
                    for _ in range(gap):
                        out += self._step(self._last_k + 1, None, self._all_bits)
                    c['gaps'] += gap
            row, have = self._pop(k)
            bits = 0
            for s, j in self._col.items():
                if not have & (1 << j):
                    c['missing'] += 1
                    bits |= MISSING_BITS[s]
                elif row[j] != row[j]:
                    bits |= MISSING_BITS[s]
            out += self._step(k, None if bits == self._all_bits else row, bits)
        return out

    def _auto(self, v: float) -> bool:
        """auto_build: build the design for ``v`` and put it in now; False if the speed is refused."""
        try:
            d = self.build(v)
        except ValueError as exc:
            self._refuse(v, str(exc))
            return False
        self._put(d)
        return True

    def _pop(self, k: int):
        self._keys.pop(0)
        return self._pending.pop(k), self._have.pop(k)

    def _restart_back(self) -> list:
        """A reading far before the last instant (a restarted source, a looping bag): the old run's pending
        instants first, then a restart."""
        out = self._process(_FAR, hold=False)
        return out + self._restart(keep_newest=False)

    def _restart(self, keep_newest: bool) -> list:
        out = self._tail()
        if self._incoming is not None:
            self._set_fresh(self._incoming)
        elif self.observer is not None:
            self._set_fresh(self.design)
        self._last_k = None
        if not keep_newest:
            self._newest = {}
        self.counters['resets'] += 1
        return out

    def _swap(self) -> list:
        out = self._tail()
        d = self._incoming
        self._incoming = None
        self.observer.swap(d)
        self.design = d
        self._names = d.output_names
        self._steps = 0
        self._emitted = -1
        self._base_k = None
        self.counters['swaps'] += 1
        return out

    def _step(self, k: int, y, bits: int) -> list:
        """One RideObserver step at instant ``k`` (``y`` None: predict only); its estimate if any."""
        obs = self.observer
        if self._base_k is None:
            self._base_k = k
        obs.step(y)
        if self.rows is not None:
            self.rows.append((k, y))
        self._missing_bits = bits
        self._last_k = k
        self._steps += 1
        self.counters['instants'] += 1
        i = self._steps - 1                   # this step's index since the start, restart or swap
        L = self.lag_steps
        if L == 0:
            self._emitted = i
            return [self._estimate(k, obs.values, obs.std, 0.0)]
        if obs.lagged_index == i - L and i - L > self._emitted:
            self._emitted = i - L
            return [self._estimate(self._base_k + i - L, obs.lagged, obs.lagged_std, self.lag_steps / self.rate)]
        return []

    def _tail(self) -> list:
        """The instants the fixed lag still holds (oldest first), each with the lag it has."""
        obs = self.observer
        if obs is None or not self.lag_steps or self._steps == 0:
            return []
        # RideObserver's fixed-lag buffers: step index, estimate and covariance of each entry
        il, Yl, Pl = obs._il, obs._Yl, obs._Pl
        last = self._steps - 1
        out = []
        for e in np.argsort(il, kind='stable'):
            j = int(il[e])
            if j <= self._emitted or j < 0:
                continue
            std = np.sqrt(np.maximum(np.diag(Pl[e]), 0.0))
            out.append(self._estimate(self._base_k + j, Yl[e], std, (last - j) / self.rate))
            self._emitted = j
        return out

    def _estimate(self, k: int, vals, std, lag: float) -> Estimate:
        self.counters['estimates'] += 1
        names = self._names
        return Estimate(t_ns=k * self.period_ns, values=dict(zip(names, vals.tolist())),
                        std=dict(zip(names, std.tolist())), lag=lag, speed=float(self.design.speed),
                        missing=self._missing_bits, nis=float(self.observer.nis))
