"""road_profile_publisher: the road under the tire, from a road PSD, at the vehicle's speed.

The road is synthesized once in the distance domain
(:func:`ros2_tire_ride.model.road_events.road_from_values`, seeded, periodic
with ``road.length``), so it is the same road at any speed; the node samples
it at x(t) = integral of v dt at ``road.sample_rate`` on whole multiples of
1 / rate of ROS time and publishes ``road/profile`` blocks (RoadProfile:
the samples stamped in (T - publish_period, T] for T a multiple of
``publish_period``, with the first sample's stamp, the sample period and the
count of samples sent before, for loss detection).

Time.
* ``publish_clock: true``: the node is the suite's clock.  A drive thread
  publishes the blocks from simulated time 1.0 s on, each followed by
  ``/clock`` (at least every 10 ms of simulated time), in lockstep with the
  consumers (:mod:`ros2_tire_ride.nodes.lockstep`): never more than
  ``lockstep.lead`` ahead of the slowest; ``clock_rate`` is an upper bound
  (simulated s per wall s), 0 = as fast as the consumers allow.  The drive
  starts when ``lockstep.consumers`` consumers have joined and road/profile
  has ``wait_for_subscribers`` subscriptions, and stops after ``end_time``
  (the drive has ended, and says so, once every consumer has processed up to there).
  The achieved real-time factor is logged every 10 s of wall time and at the end.
* On the system clock (real time): a pacing thread sends each block at the
  multiple of ``publish_period`` its last sample is stamped with (an rcl timer
  run by the executor woke 0.5-1 ms late here; a thread sleeping to an
  absolute deadline wakes within ~0.3 ms); each block is built after the one
  before is sent, so its deadline only sends it (a parameter change in
  between rebuilds it).  The hybrid-model node outputs on the same absolute
  grid, so the road each output needs leaves as soon as it is due.
* ``use_sim_time`` without ``publish_clock`` (a bag player's ``/clock``): an
  rcl timer on that clock sends the blocks that are complete; a clock that
  jumps back (bag loop) restarts the sample grid at the new time.

Runtime changes: ``speed`` (from the next block on; the distance keeps
integrating), the road model, seed and band (the road is re-synthesized, the
distance kept), ``road.sample_rate`` (a new grid from the next block).

Roughness: at start-up and whenever the road is rebuilt the node logs the IRI
(ASTM E1926) of the road it synthesized or loaded, whole and its spread over
100-m segments (min / median / max), and its ISO 8608 class, computed once by
:mod:`ros2_tire_ride.model.roughness` on the road sampled at 25 mm over its
first min(length, 20 km) (a measured profile: over its own distances).  The
running values of what is actually driven are the spectral node's
``road/roughness``.
"""
from __future__ import annotations

import math
import threading
import time
from fractions import Fraction

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from ros2_tire_ride_msgs.msg import RoadProfile

from ..model.parameters import ParameterError, check_road_band
from ..model.road_events import MeasuredProfile, plausibility_warnings, road_from_values
from ..model.roughness import DEFAULT_RESAMPLE_DX, profile_roughness
from .common import ROAD_TOPIC, STREAM_QOS, SchemaParameters, run_node
from .lockstep import LockstepGate, endpoints_matched

ROAD_PARAMS = ('speed', 'road.model', 'road.seed', 'road.sample_rate', 'road.length',
               'road.n_min', 'road.n_max', 'road.events', 'road.profile_csv', 'road.profile_mode',
               'road.profile_interpolation', 'publish_clock', 'clock_rate', 'publish_period',
               'wait_for_subscribers', 'lockstep.consumers', 'lockstep.lead', 'lockstep.timeout', 'end_time')
READ_ONLY = ('publish_clock', 'clock_rate', 'publish_period', 'wait_for_subscribers', 'lockstep.consumers',
             'lockstep.lead', 'lockstep.timeout', 'end_time')
ROAD_SHAPE = {'road.model', 'road.seed', 'road.length', 'road.n_min', 'road.n_max', 'road.events',
              'road.profile_csv', 'road.profile_mode', 'road.profile_interpolation'}
ALIGN_S = 0.00005        # real time: blocks go this long after their multiple (clock-read slack)
CLOCK_START_S = 1.0      # simulated time of the first sample when driving /clock
CLOCK_EVERY_NS = 10_000_000      # /clock at least every 10 ms of simulated time
RTF_LOG_S = 10.0
ROUGHNESS_MAX_M = 20000.0        # the start-up roughness covers at most this much road
ROUGHNESS_SEGMENT_M = 100.0


def build_road(values: dict):
    """The road for the ``road.*`` values: synthesized (dx = 0.2 / n_max), measured profile, events.

    Raises ParameterError (bad event spec, unreadable profile) so a change can be refused.
    """
    return road_from_values(values)


def road_warnings(road, values: dict) -> list[str]:
    """Plausibility of the road over its first 5 km (or its length): elevations and slopes, with the numbers."""
    length = min(float(values['road.length']), 5000.0)
    x = np.arange(0.0, length, 0.2 / float(values['road.n_max']))
    z, slope = road.evaluate(x)
    return plausibility_warnings(z, slope, 'road')


def roughness_extent(road, values: dict) -> tuple[float, float]:
    """(start, end) m of the road the start-up roughness covers: a measured profile's own distances,
    else [0, road.length], at most :data:`ROUGHNESS_MAX_M` of it."""
    base = getattr(road, 'base', road)
    if isinstance(base, MeasuredProfile):
        x0, x1 = float(base.distance_m[0]), float(base.distance_m[-1])
    else:
        x0, x1 = 0.0, float(values['road.length'])
    return x0, min(x1, x0 + ROUGHNESS_MAX_M)


def road_roughness(road, values: dict) -> dict:
    """IRI (whole, per 100-m segment) and ISO 8608 class of ``road`` sampled at 25 mm over
    :func:`roughness_extent` (:func:`~ros2_tire_ride.model.roughness.profile_roughness`)."""
    x0, x1 = roughness_extent(road, values)
    dx = DEFAULT_RESAMPLE_DX
    x = x0 + np.arange(int(math.floor((x1 - x0) / dx + 1e-9)) + 1) * dx
    z, _ = road.evaluate(x)
    out = profile_roughness(x, np.asarray(z, float), ROUGHNESS_SEGMENT_M)
    out['extent_m'] = (x0, float(x[-1]))
    return out


def roughness_text(road, values: dict) -> str:
    """The log line of :func:`road_roughness`: IRI, its spread over 100-m segments, the ISO 8608 class."""
    try:
        r = road_roughness(road, values)
    except ValueError as exc:                      # a profile too short for the IRI
        return f'road roughness: not computed ({exc})'
    x0, x1 = r['extent_m']
    segs = r['segments']
    full = [s['iri_m_per_km'] for s in segs if s['end_m'] - s['start_m'] >= 0.9 * ROUGHNESS_SEGMENT_M]
    v = np.array(full or [s['iri_m_per_km'] for s in segs])
    text = (f'road roughness over {x0:g}-{x1:g} m (sampled at {DEFAULT_RESAMPLE_DX * 1e3:g} mm): '
            f'IRI {r["iri_m_per_km"]:.4g} m/km, per {ROUGHNESS_SEGMENT_M:g} m min {v.min():.4g} / median '
            f'{np.median(v):.4g} / max {v.max():.4g} m/km ({v.size} segments); ')
    iso = r['iso8608']
    if iso is None:
        return text + f'ISO 8608 class: none ({r["iso8608_error"]})'
    lo, hi = iso['band_cycle_per_m']
    return text + (f'ISO 8608 class {iso["class"]} (G_d(n0) = {iso["gd_n0_m3"]:.3g} m^3, w = 2 fit over '
                   f'{lo:.3g}-{hi:.3g} cycle/m)')


class SampleGrid:
    """Samples k at origin + k / rate (integer ns, no drift) cut into blocks at multiples of a period."""

    def __init__(self, origin_ns: int, rate: float, period_ns: int):
        self.origin_ns, self.rate, self.period_ns = int(origin_ns), float(rate), int(period_ns)
        self._r = Fraction(self.rate)
        self.k = 0                 # next sample to send

    def stamp_ns(self, k: int) -> int:
        n, d = self._r.numerator, self._r.denominator
        return self.origin_ns + (int(k) * d * 10 ** 9 + n // 2) // n

    def last_k_at(self, t_ns: int) -> int:
        """Index of the last sample stamped at or before ``t_ns``."""
        n, d = self._r.numerator, self._r.denominator
        return ((int(t_ns) - self.origin_ns) * n) // (d * 10 ** 9)

    def next_block(self) -> tuple[int, int, int]:
        """(first k, end k exclusive, block end T ns) of the block holding the next sample."""
        t_first = self.stamp_ns(self.k)
        T = -(-t_first // self.period_ns) * self.period_ns        # the multiple at or after it
        return self.k, self.last_k_at(T) + 1, T


class RoadProfilePublisher(Node):
    """Publishes RoadProfile blocks; optionally drives /clock in lockstep with its consumers."""

    def __init__(self):
        super().__init__('road_profile_publisher')
        self.frame_id = self.declare_parameter(
            'frame_id', 'road', ParameterDescriptor(description='frame_id of road/profile')).value
        self.road = None
        self._lock = threading.Lock()     # blocks vs. parameter changes from the executor thread
        self.params = SchemaParameters(self, ROAD_PARAMS, self._check, self._apply, READ_ONLY)
        v = self.params.values
        self.publish_clock = bool(v['publish_clock'])
        self.clock_rate = float(v['clock_rate'])
        self.period_ns = int(round(float(v['publish_period']) * 1e9))
        self.end_ns = int(round(float(v['end_time']) * 1e9))
        self.road = build_road(v)
        for w in road_warnings(self.road, v):
            self.get_logger().warning(w)
        self.get_logger().info(roughness_text(self.road, v))
        self.speed = float(v['speed'])
        self.rate = float(v['road.sample_rate'])
        self.pub = self.create_publisher(RoadProfile, ROAD_TOPIC, STREAM_QOS)
        self.clock_pub = self.create_publisher(Clock, '/clock', 10) if self.publish_clock else None
        self.grid = None
        self._ready_block = None          # the next block built ahead of its deadline (real time)
        self._x0, self._k0 = 0.0, 0       # distance at sample k0 of the current speed and grid
        self.published = 0                # samples sent
        self._clock_ns = None
        self._halt = threading.Event()
        self.timer = self._pacer = self._drive = self.gate = None
        if self.publish_clock:
            self.gate = LockstepGate(self, v['lockstep.lead'], v['lockstep.timeout'], v['lockstep.consumers'])
            self._drive = threading.Thread(target=self._drive_loop, name='road_drive', daemon=True)
            self._drive.start()
        elif self.get_parameter('use_sim_time').value:
            self.timer = self.create_timer(self.period_ns * 1e-9, self._on_sim_timer)
        else:
            self._pacer = _Pacer(self.period_ns * 1e-9, ALIGN_S, self._on_wall_deadline, self.get_logger())
            self._pacer.start()
        self.get_logger().info(
            f'road {v["road.model"]} seed {getattr(self.road, "seed", None)}, {self.rate:g} Hz in blocks of '
            f'{self.period_ns * 1e-6:g} ms, speed {self.speed:g} m/s'
            + (f', driving /clock at up to {self.clock_rate:g}x (lockstep lead {v["lockstep.lead"]:g} s, '
               f'{v["lockstep.consumers"]} consumers awaited)' if self.publish_clock else ''))

    # ---- parameters
    def _check(self, values):
        n_min, _ = check_road_band(values)
        if float(values['road.length']) * n_min < 1.0:
            raise ParameterError('road.length', f'{values["road.length"]:g} m is shorter than one wavelength '
                                 f'of road.n_min = {n_min:g} cycle/m')
        if self.road is not None and ({k: values[k] for k in ROAD_SHAPE} !=
                                      {k: self.params.values[k] for k in ROAD_SHAPE}):
            self._candidate_road = build_road(values)      # refuse what cannot be built, keep the old road

    def _apply(self, values, changed):
        with self._lock:
            rebuilt = bool(changed & ROAD_SHAPE)
            if rebuilt:
                road = getattr(self, '_candidate_road', None)
                self.road = road if road is not None else build_road(values)
                self._candidate_road = None
                self.get_logger().info(f'road rebuilt: {values["road.model"]}, seed {values["road.seed"]}, '
                                       f'events {values["road.events"]!r}, profile {values["road.profile_csv"]!r}')
                for w in road_warnings(self.road, values):
                    self.get_logger().warning(w)
            if float(values['speed']) != self.speed and self.grid is not None:
                self._x0, self._k0 = self._distance(self.grid.k), self.grid.k
            self.speed = float(values['speed'])
            if 'road.sample_rate' in changed:
                self.rate = float(values['road.sample_rate'])
                if self.grid is not None:          # a new grid from the next sample on, no jump in time
                    self._new_grid(self.grid.stamp_ns(self.grid.k))
            road = self.road
        if rebuilt:                                # outside the lock: the blocks go on meanwhile
            self.get_logger().info(roughness_text(road, values))

    # ---- blocks
    def _distance(self, k) -> np.ndarray:
        return self._x0 + self.speed * (np.asarray(k) - self._k0) / self.grid.rate

    def _new_grid(self, origin_ns: int):
        x = self._distance(self.grid.k) if self.grid is not None else 0.0
        self.grid = SampleGrid(origin_ns, self.rate, self.period_ns)
        self._x0, self._k0 = float(x), 0

    def _block(self, k_end: int | None = None) -> RoadProfile | None:
        """The next block (or the samples up to ``k_end``), advancing the grid; None if empty."""
        g = self.grid
        k0, k1, _ = g.next_block()
        if k_end is not None:
            k1 = min(k1, k_end)
        if k1 <= k0:
            return None
        ready, self._ready_block = self._ready_block, None
        fresh = ready is not None and ready[0] is g and ready[1] is self.road and \
            ready[2] == (k0, k1, self.speed, self._x0, self._k0)
        m = ready[3] if fresh else self._make_block(k0, k1)
        m.sequence = self.published
        g.k = k1
        self.published += k1 - k0
        return m

    def _make_block(self, k0: int, k1: int) -> RoadProfile:
        """The message of samples k0 .. k1 - 1 of the grid (the state is not advanced)."""
        g = self.grid
        x = self._distance(np.arange(k0, k1))
        z, slope = self.road.evaluate(x)
        m = RoadProfile()
        m.header.frame_id = self.frame_id
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(g.stamp_ns(k0), 1_000_000_000)
        m.sample_period = 1.0 / g.rate
        m.speed = self.speed
        m.distance = np.asarray(x, float)
        m.elevation = np.asarray(z, float)
        m.elevation_rate = self.speed * np.asarray(slope, float)
        return m

    def _prepare_next(self):
        """Build the next block now, so its deadline only sends it.  It is used only if nothing it was built
        from (grid, samples, speed, road, distance origin) has changed by then."""
        g = self.grid
        k0, k1, _ = g.next_block()
        self._ready_block = (g, self.road, (k0, k1, self.speed, self._x0, self._k0), self._make_block(k0, k1))

    def _send(self, m: RoadProfile):
        self.pub.publish(m)

    def _last_stamp_ns(self) -> int:
        return self.grid.stamp_ns(self.grid.k - 1)

    # ---- simulated time: the drive thread (the suite's clock)
    def _drive_loop(self):
        log = self.get_logger()
        try:
            self._drive_run(log)
        except Exception as exc:  # noqa: BLE001 - reported, not swallowed
            import rclpy
            if rclpy.ok():
                log.error(f'drive failed: {exc!r}')

    def _drive_run(self, log):
        v = self.params.values
        halt = self._halt
        while not halt.is_set():                 # the start gate: consumers and subscriptions
            if self.gate.wait_joined(time.monotonic() + 0.2, halt) and \
                    self.pub.get_subscription_count() >= int(v['wait_for_subscribers']) and \
                    endpoints_matched(self, (), (self.pub, self.clock_pub)):
                break
        if halt.is_set():
            return
        start_ns = int(round(CLOCK_START_S * 1e9))
        with self._lock:
            self._new_grid(start_ns)
        wall0 = time.monotonic()
        self._wall0 = wall0
        last_log = wall0
        while not halt.is_set():
            with self._lock:
                k0, k1, T = self.grid.next_block()
                k_end = self.grid.last_k_at(self.end_ns) + 1 if self.end_ns else None
            if k_end is not None and k0 >= k_end:
                break
            t_last = min(T, self.end_ns) if self.end_ns else T
            due = wall0 + (t_last - start_ns) * 1e-9 / self.clock_rate if self.clock_rate > 0 else 0.0
            while not halt.is_set():
                now = time.monotonic()
                if now >= due and self.gate.wait(t_last, start_ns, now + 0.1, halt):
                    break
                if now < due:
                    halt.wait(min(due - now, 0.1))
            if halt.is_set():
                break
            with self._lock:
                m = self._block(k_end)
            if m is None:
                continue
            self._send(m)
            t = self._last_stamp_ns()
            if self._clock_ns is None or t - self._clock_ns >= CLOCK_EVERY_NS or t >= T:
                self._publish_clock(t)
            now = time.monotonic()
            if now - last_log >= RTF_LOG_S:
                last_log = now
                log.info(self.rtf_text())
        if not halt.is_set() and self.grid is not None and self.grid.k:
            t_end = self._last_stamp_ns()
            self._publish_clock(t_end)
            # the drive has ended once every consumer has taken it all
            while not halt.is_set() and not self.gate.wait(t_end + self.gate.book.lead_ns, start_ns,
                                                            time.monotonic() + 0.1, halt):
                pass
            log.info(f'drive ended at {t_end * 1e-9:.3f} s: ' + self.rtf_text())

    def rtf_text(self) -> str:
        sim = (self._last_stamp_ns() - int(round(CLOCK_START_S * 1e9))) * 1e-9
        wall = time.monotonic() - self._wall0
        return (f'{sim:.1f} s simulated in {wall:.1f} s wall ({sim / wall if wall > 0 else 0:.2f}x real time), '
                f'{self.published} samples')

    def _publish_clock(self, t_ns: int):
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
        self.clock_pub.publish(c)
        self._clock_ns = int(t_ns)

    # ---- real time and external simulated time
    def _ready(self) -> bool:
        return self.pub.get_subscription_count() >= int(self.params.values['wait_for_subscribers'])

    def _on_wall_deadline(self):
        """At (just after) a multiple of publish_period of the system clock: the block ending there."""
        with self._lock:
            now = self.get_clock().now().nanoseconds
            if self.grid is None:
                if not self._ready():
                    return
                self._new_grid(_grid_ceil_ns(now, self.rate))
            self._send_due(now)
            self._prepare_next()

    def _on_sim_timer(self):
        with self._lock:
            now = self.get_clock().now().nanoseconds
            if now == 0:
                return                           # no /clock yet
            if self.grid is None and not self._ready():
                return
            if self.grid is None or now < self._last_stamp_ns() - 1_000_000_000:
                if self.grid is not None:
                    self.get_logger().warning(f'clock jumped back to {now * 1e-9:.3f} s: restarting the sample grid')
                self._new_grid(_grid_ceil_ns(now, self.rate))      # the distance goes on
            self._send_due(now)

    def _send_due(self, now_ns: int):
        """Every complete block up to ``now_ns`` (at most 0.25 s of them at once)."""
        g = self.grid
        for _ in range(int(0.25e9 // self.period_ns) + 1):
            k0, k1, T = g.next_block()
            if T > now_ns:
                return
            m = self._block()
            if m is not None:
                self._send(m)

    def destroy_node(self):
        halt = getattr(self, '_halt', None)          # None when __init__ failed (a bad parameter)
        if halt is not None:
            halt.set()
        for thread in (getattr(self, '_pacer', None), getattr(self, '_drive', None)):
            if thread is not None and thread.is_alive() and threading.current_thread() is not thread:
                if isinstance(thread, _Pacer):
                    thread.stop()
                thread.join(timeout=2.0)
        if getattr(self, 'grid', None) is not None and self.publish_clock and getattr(self, '_wall0', None):
            self.get_logger().info('stopped: ' + self.rtf_text())
        return super().destroy_node()


def _grid_ceil_ns(t_ns: int, rate: float) -> int:
    """The first instant k / rate (integer k, absolute) at or after ``t_ns``, in integer ns."""
    r = Fraction(rate)
    k = -(-t_ns * r.numerator // (r.denominator * 10 ** 9))
    return (k * r.denominator * 10 ** 9 + r.numerator // 2) // r.numerator


class _Pacer(threading.Thread):
    """Calls ``burst`` at ``offset`` (s) past every multiple of ``period`` (s) of the system clock.

    Deadlines are served in order, a burst that runs past the next one is
    followed by that one at once; more than a period behind, the pacer
    resynchronises to the clock (the burst sends whatever is due).  An
    exception from ``burst`` is logged (throttled) and the loop goes on; once
    rclpy has shut down (publish raises) the thread ends.
    """

    def __init__(self, period: float, offset: float, burst, logger):
        super().__init__(name='road_pacer', daemon=True)
        self._period_ns, self._offset_ns = int(round(period * 1e9)), int(round(offset * 1e9))
        self._burst, self._logger = burst, logger
        self._halt = threading.Event()

    def _next_deadline(self, t: int) -> int:
        """The first deadline (ns, system clock) after ``t``."""
        p, off = self._period_ns, self._offset_ns
        return t - (t - off) % p + p

    def run(self):
        import rclpy
        deadline = self._next_deadline(time.time_ns())
        while not self._halt.wait(max(0, deadline - time.time_ns()) * 1e-9):
            try:
                self._burst()
            except Exception as exc:        # noqa: BLE001 - keep publishing; report it
                if not rclpy.ok():
                    break
                self._logger.error(f'road block failed: {exc!r}', throttle_duration_sec=5.0)
            deadline = self._next_deadline(deadline)
            now = time.time_ns()
            if deadline < now - self._period_ns:
                deadline = self._next_deadline(now)

    def stop(self):
        self._halt.set()
        if self.is_alive() and threading.current_thread() is not self:
            self.join(timeout=1.0)


def main(args=None):
    return run_node(RoadProfilePublisher, args)


if __name__ == '__main__':
    raise SystemExit(main())
