"""road_profile_publisher: the road under the tire, from a road PSD, at the vehicle's speed.

The road is synthesized once in the distance domain
(:func:`ros2_tire_ride.model.road.synthesize_road`, seeded, periodic with
``road.length``), so it is the same road at any speed; the node samples it at
x(t) = integral of v dt at ``road.sample_rate`` and publishes
``road/profile`` (RoadProfile: distance, elevation Z_r, elevation rate
v dZ_r/dx, speed).

Time.  With ``publish_clock: true`` the node is the suite's clock: it advances
simulated time at ``clock_rate`` times wall time and publishes ``/clock``, so
nodes with ``use_sim_time: true`` run faster (or slower) than real time.
Otherwise samples are stamped on the node's clock (wall, or ``/clock`` from a
bag player when ``use_sim_time`` is set); a clock that jumps back (bag loop)
restarts the sample grid at the new time.

Publishing loop.  Samples that are due go out in bursts every
``publish_period`` of wall time.  On the system clock (no ``publish_clock``,
no ``use_sim_time``) the samples sit on whole multiples of 1 / sample rate of
ROS time, and a pacing thread fires the bursts at ``ALIGN_S`` past the
multiples of ``publish_period``, and once more one sample period before each
multiple: the earlier burst sends the samples due by then, the one at the
multiple only the sample stamped there (an rcl timer run by the executor
woke 0.5-1 ms late here; a thread sleeping to an absolute deadline wakes
within ~0.3 ms).  Under simulated time an rcl timer on the node's clock (or,
with ``publish_clock``, on the steady clock) drives the loop.  The
hybrid-model node outputs on the same absolute grid (1 /
``model.publish_rate``, 5 ms by default, equal to the default
``publish_period``), so the sample each output is computed from leaves here
as soon as it is due: road stamp to force publish is the transport and the
model's work (p50 0.6 ms, ``bench/bench_pipeline.py``), not the burst length.

Runtime changes: ``speed`` (the distance keeps integrating), the road model,
seed and band (the road is re-synthesized; the distance is kept).
"""
from __future__ import annotations

import threading
import time
from fractions import Fraction

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from rcl_interfaces.msg import ParameterDescriptor

from ros2_tire_ride_msgs.msg import RoadProfile

from ..model.parameters import ParameterError
from ..model.road_events import road_from_values
from .common import ROAD_TOPIC, STREAM_QOS, SchemaParameters, run_node

ROAD_PARAMS = ('speed', 'road.model', 'road.seed', 'road.sample_rate', 'road.length',
               'road.n_min', 'road.n_max', 'road.events', 'road.profile_csv', 'road.profile_mode',
               'road.profile_interpolation')
ROAD_SHAPE = {'road.model', 'road.seed', 'road.length', 'road.n_min', 'road.n_max', 'road.events',
              'road.profile_csv', 'road.profile_mode', 'road.profile_interpolation'}
TICK_S = 0.005           # wall period of the publishing loop
ALIGN_S = 0.00005        # bursts fire this long after the multiples of the period (clock-read slack)
CLOCK_START_S = 1.0      # simulated time of the first sample when driving /clock


def build_road(values: dict):
    """The road for the ``road.*`` values: synthesized (dx = 0.2 / n_max), measured profile, events.

    Raises ParameterError (bad event spec, unreadable profile) so a change can be refused.
    """
    return road_from_values(values)


class RoadProfilePublisher(Node):
    """Publishes RoadProfile samples at a fixed rate; optionally drives /clock."""

    def __init__(self):
        super().__init__('road_profile_publisher')
        self.publish_clock = self.declare_parameter(
            'publish_clock', False, ParameterDescriptor(
                description='drive /clock with simulated time (the other nodes set use_sim_time)',
                read_only=True)).value
        self.clock_rate = self.declare_parameter(
            'clock_rate', 1.0, ParameterDescriptor(
                description='simulated seconds per wall second when publish_clock is true [-]',
                read_only=True)).value
        if not (isinstance(self.clock_rate, (int, float)) and 0 < self.clock_rate <= 1000):
            raise ParameterError('clock_rate', f'{self.clock_rate!r} is outside the allowed range (0, 1000]')
        self.frame_id = self.declare_parameter(
            'frame_id', 'road', ParameterDescriptor(description='frame_id of road/profile')).value
        self.tick = self.declare_parameter(
            'publish_period', TICK_S, ParameterDescriptor(
                description='wall period of the publishing loop: samples due are sent in bursts this long, '
                            'phased to its multiples on the system clock; 1 / model.publish_rate (or a divisor) '
                            'sends each output sample when due [s]', read_only=True)).value
        self.wait_for_subscribers = self.declare_parameter(
            'wait_for_subscribers', 0, ParameterDescriptor(
                description='hold the first sample (and /clock) until road/profile has this many '
                            'matched subscriptions [-]', read_only=True)).value
        if not (isinstance(self.tick, float) and 1e-4 <= self.tick <= 0.1):
            raise ParameterError('publish_period', f'{self.tick!r} is outside the allowed range [0.0001, 0.1] s')
        self.road = None
        self.params = SchemaParameters(self, ROAD_PARAMS, self._check, self._apply)
        self.road = build_road(self.params.values)
        self.speed = float(self.params.values['speed'])
        self.rate = float(self.params.values['road.sample_rate'])
        self.pub = self.create_publisher(RoadProfile, ROAD_TOPIC, STREAM_QOS)
        self.clock_pub = self.create_publisher(Clock, '/clock', 10) if self.publish_clock else None
        self.distance = 0.0
        self.t_next = None        # time of the next sample, s
        self.k = 0
        self._grid_rate = self.rate   # the rate the current grid (origin, k) was laid out with
        self.published = 0
        self.wall_start = time.monotonic()
        self.sim_now = CLOCK_START_S
        self._lock = threading.Lock()     # the burst vs. parameter changes from the executor thread
        self.timer = self._pacer = None
        if self.publish_clock or self.get_parameter('use_sim_time').value:
            self.timer = self.create_timer(self.tick, self._burst, clock=self._wall_clock())
        else:
            self._pacer = _Pacer(self.tick, ALIGN_S, self._burst, self.get_logger(),
                                 lead=lambda: 1.0 / self.rate)
            self._pacer.start()
        self.get_logger().info(
            f'road {self.params.values["road.model"]} seed {getattr(self.road, "seed", None)}, {self.rate:g} Hz, '
            f'speed {self.speed:g} m/s' + (f', driving /clock at {self.clock_rate:g}x' if self.publish_clock else ''))

    def _wall_clock(self):
        from rclpy.clock import Clock as RClock, ClockType
        return RClock(clock_type=ClockType.STEADY_TIME) if self.publish_clock else None

    # ---- parameters
    def _check(self, values):
        n_min, n_max = float(values['road.n_min']), float(values['road.n_max'])
        if not n_min < n_max:
            raise ParameterError('road.n_min', f'{n_min:g} must be below road.n_max = {n_max:g} cycle/m')
        if float(values['road.length']) * n_min < 1.0:
            raise ParameterError('road.length', f'{values["road.length"]:g} m is shorter than one wavelength '
                                 f'of road.n_min = {n_min:g} cycle/m')
        if self.road is not None and ({k: values[k] for k in ROAD_SHAPE} !=
                                      {k: self.params.values[k] for k in ROAD_SHAPE}):
            self._candidate_road = build_road(values)      # refuse what cannot be built, keep the old road

    def _apply(self, values, changed):
        with self._lock:
            self._apply_locked(values, changed)

    def _apply_locked(self, values, changed):
        if changed & ROAD_SHAPE:
            road = getattr(self, '_candidate_road', None)
            self.road = road if road is not None else build_road(values)
            self._candidate_road = None
            self.get_logger().info(f'road rebuilt: {values["road.model"]}, seed {values["road.seed"]}, '
                                   f'events {values["road.events"]!r}, profile {values["road.profile_csv"]!r}')
        self.speed = float(values['speed'])
        if 'road.sample_rate' in changed:
            self.rate = float(values['road.sample_rate'])
            if self.t_next is not None:     # new grid from the next sample on, no jump in time
                self._origin_ns += int(round(self.k * 1e9 / self._grid_rate))
                self.k = 0
            self._grid_rate = self.rate

    # ---- publishing
    def _now(self) -> float:
        if self.publish_clock:
            wall = time.monotonic() - self.wall_start
            return CLOCK_START_S + self.clock_rate * wall
        return self.get_clock().now().nanoseconds * 1e-9

    def _burst(self):
        with self._lock:
            self._tick()

    def destroy_node(self):
        pacer = getattr(self, '_pacer', None)      # None too when __init__ failed (bad parameter)
        if pacer is not None:
            pacer.stop()
        return super().destroy_node()

    def _tick(self):
        if self.t_next is None and self.pub.get_subscription_count() < self.wait_for_subscribers:
            self.wall_start = time.monotonic()     # the simulated clock starts with the drive
            return
        now = self._now()
        rate = self.rate
        # sample k of the current grid is at origin + k / rate (integer ns, no drift)
        if self.t_next is None or now < self.t_next - 1.0:
            if self.t_next is not None:
                self.get_logger().warning(f'clock jumped back to {now:.3f} s: restarting the sample grid')
            if self.publish_clock:
                self._origin_ns = int(round(CLOCK_START_S * 1e9))
            else:                           # whole multiples of 1 / rate of ROS time, in integer ns
                self._origin_ns = _grid_ceil_ns(self.get_clock().now().nanoseconds, rate)
            self.k, self._grid_rate = 0, rate
            self.t_next = self._origin_ns * 1e-9
        dt = 1.0 / rate
        max_batch = int(rate * 0.25) + 1       # never more than 0.25 s of samples per tick
        n = 0
        msg = RoadProfile()
        msg.header.frame_id = self.frame_id
        while self.t_next <= now and n < max_batch:
            z, slope = self.road.evaluate(self.distance)
            ns = self._origin_ns + int(round(self.k * 1e9 / rate))
            msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
            msg.distance = float(self.distance)
            msg.elevation = float(z)
            msg.elevation_rate = float(self.speed * slope)
            msg.speed = self.speed
            self.pub.publish(msg)
            self.distance += self.speed * dt
            self.k += 1
            self.t_next = (self._origin_ns + self.k * 1e9 / rate) * 1e-9
            n += 1
        self.published += n
        if self.clock_pub is not None and n:
            c = Clock()
            ns = self._origin_ns + int(round((self.k - 1) * 1e9 / rate))
            c.clock.sec, c.clock.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
            self.clock_pub.publish(c)


def _grid_ceil_ns(t_ns: int, rate: float) -> int:
    """The first instant k / rate (integer k, absolute) at or after ``t_ns``, in integer ns."""
    r = Fraction(rate)
    k = -(-t_ns * r.numerator // (r.denominator * 10 ** 9))
    return (k * r.denominator * 10 ** 9 + r.numerator // 2) // r.numerator


class _Pacer(threading.Thread):
    """Calls ``burst`` at ``offset`` (s) past every multiple of ``period`` (s) of the system clock,
    and once more ``lead()`` seconds before each multiple (if 0 < lead() < period).

    The extra call sends the samples due before the multiple, so the call at
    the multiple has only the sample stamped there to send (see the module
    doc).  Deadlines are served in order, a burst that runs past the next one
    is followed by that one at once; more than a period behind, the pacer
    resynchronises to the clock (the burst sends whatever is due).  An exception from
    ``burst`` is logged (throttled) and the loop goes on; once rclpy has shut
    down (publish raises) the thread ends.
    """

    def __init__(self, period: float, offset: float, burst, logger, lead=lambda: 0.0):
        super().__init__(name='road_pacer', daemon=True)
        self._period_ns, self._offset_ns = int(round(period * 1e9)), int(round(offset * 1e9))
        self._burst, self._logger, self._lead = burst, logger, lead
        self._halt = threading.Event()

    def _next_deadline(self, t: int) -> int:
        """The first deadline (ns, system clock) after ``t``."""
        p, off = self._period_ns, self._offset_ns
        base = t - (t - off) % p                     # last multiple + offset at or before t
        lead = int(round(self._lead() * 1e9))
        if 0 < lead < p and base + p - lead > t:
            return base + p - lead
        return base + p

    def run(self):
        import rclpy
        deadline = self._next_deadline(time.time_ns())
        while not self._halt.wait(max(0, deadline - time.time_ns()) * 1e-9):
            try:
                self._burst()
            except Exception as exc:        # noqa: BLE001 - keep publishing; report it
                if not rclpy.ok():
                    break
                self._logger.error(f'road burst failed: {exc!r}', throttle_duration_sec=5.0)
            # the deadline after the one just served, at once if a long burst ran past it (its
            # sample is due); more than a period behind, resynchronise to the clock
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
