"""ride_observer_node: the virtual sensor, contact forces and road from the vehicle's sensors.

A thin adapter over :class:`~ros2_tire_ride.model.estimator.ObserverStream`
(the same code as the offline ``tire-ride bag estimate``): a Kalman filter with a
fixed lag on the hybrid quarter car (:mod:`~ros2_tire_ride.model.observer`,
``docs/observer.md``), the road unknown.

Inputs, by ``observer.sensors`` (body | body+hub | body+travel):

* ``imu/data`` (sensor_msgs/Imu, linear_acceleration.z: the body's specific
  force with gravity, z up), ``hub/imu`` (the hub's), ``suspension/travel``
  (sensor_msgs/JointState, position[0] the travel, m), each stamped with the
  instant it represents, a multiple of 1 / ``sensors.rate``;
* the speed: ``road/profile`` (RoadProfile: the block's speed from its stamp
  on; ``observer.speed_source: road``, the simulated suite) or ``odom``
  (nav_msgs/Odometry, twist.twist.linear.x from its header stamp on;
  ``observer.speed_source: odom``, a vehicle).

Outputs, one per estimated instant (stamped with that instant: ``lag``
before the newest reading used):

* ``ride/estimate`` (RideEstimate, frame ``frame_id``): every estimated
  quantity with its standard deviation, the lag, the model's speed, the
  sensor set, the missing sensors and the NIS of the newest step;
* ``ride/estimated_contact_force`` (WrenchStamped, frame
  ``contact_frame_id``): force.z = T_z_lp, force.x = T_x_lp, the contact
  forces through the observer's 4th-order low-pass at 0.3 x the rate (60 Hz
  at 200 Hz): what a 200 Hz estimate resolves (the instantaneous T_z holds
  ring modes above the sensors' Nyquist frequency; it is in ride/estimate
  with its larger std);
* ``road/estimated_profile`` (RoadProfile blocks of 10 estimates: the
  estimated road elevation Z_r and its rate, distance integrated from the
  speed, sample_period 1 / rate, sequence counting the estimates sent), the
  input the roughness of the spectral node reads.

Speed changes beyond ``model.speed_tolerance`` and changes of the tire,
vehicle, model or road-prior parameters build a new observer design in a
worker thread; under simulated time the readings wait for it (the swap at
the first instant at the new speed, as the offline tool does), on the wall
clock the running design goes on and the new one is swapped in at the next
instant.  On the wall clock an instant missing a sensor is processed once it
is more than 2 sample periods older than the newest reading (and when all
sensors went silent for 0.1 s); under simulated time once every sensor has
a later reading and the speed source has reached it (a reading may overtake
the road block or odometry message of its instant: it waits for it).
Counters on ``/diagnostics`` (WARN when input was lost); under simulated
time a lockstep consumer (progress: the newest instant
processed).  ``sensors.*`` and ``observer.*`` are read-only at runtime.
"""
from __future__ import annotations

import concurrent.futures
import math
import time

from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, JointState

from ros2_tire_ride_msgs.msg import RideEstimate, RoadProfile

from ..cdr import IMU_ACCEL_Z, HeaderDoubles, HeaderLayout, header_double
from ..model.estimator import ObserverStream
from ..model.integrator import block_fault
from ..model.parameters import check_road_band, hybrid_from_flat
from ..topics import ESTIMATE_FIELDS, SENSOR_LATENCY_NS, SENSOR_TOPICS, block_last_ns, travel_reading
from .common import (
    ESTIMATE_TOPIC,
    ESTIMATED_FORCE_TOPIC,
    ESTIMATED_ROAD_TOPIC,
    ODOM_TOPIC,
    ROAD_TOPIC,
    STREAM_QOS,
    InputDiagnostics,
    SchemaParameters,
    release_node,
    run_node,
)
from .lockstep import LockstepReporter

OBSERVER_PARAMS = ('speed', 'tire.a', 'tire.b', 'tire.h', 'tire.rho', 'tire.E', 'tire.p', 'tire.eta',
                   'vehicle.m_s', 'vehicle.m_w', 'vehicle.k', 'vehicle.c', 'model.harmonics', 'model.max_frequency',
                   'model.speed_tolerance', 'model.max_gap', 'road.model', 'road.n_min', 'road.n_max',
                   'sensors.rate', 'sensors.accel_density', 'sensors.accel_bias', 'sensors.accel_bias_walk',
                   'sensors.travel_noise', 'observer.sensors', 'observer.lag', 'observer.speed_source')
READ_ONLY = tuple(p for p in OBSERVER_PARAMS if p.startswith(('sensors.', 'observer.')))
POLL_S = 0.005            # while a design is being built: how often to look whether it is ready
ROAD_BLOCK = 10           # estimates per road/estimated_profile block
REFUSAL_LOG_S = 10.0      # a malformed road block is said at most this often (wall time)
SILENCE_S = 0.1           # wall clock: pending instants are processed after this long without a reading
_NS = 1_000_000_000


class RideObserverNode(Node):
    """Thin adapter: sensor readings and speed in, estimates out; the filter is in the model layer."""

    def __init__(self):
        super().__init__('ride_observer_node')
        self.frame_id = self.declare_parameter(
            'frame_id', 'base_link', ParameterDescriptor(description='frame_id of ride/estimate')).value
        self.contact_frame_id = self.declare_parameter(
            'contact_frame_id', 'tire_contact',
            ParameterDescriptor(description='frame_id of ride/estimated_contact_force')).value
        self.road_frame_id = self.declare_parameter(
            'road_frame_id', 'road', ParameterDescriptor(description='frame_id of road/estimated_profile')).value
        self.stream = None
        self.params = SchemaParameters(self, OBSERVER_PARAMS, self._check, self._apply, READ_ONLY)
        v = self.params.values
        self.sim = bool(self.get_parameter('use_sim_time').value)
        self.stream = ObserverStream(v, hold_for_design=self.sim, wait_for_speed=self.sim)
        st = self.stream
        self.sensor_set = '+'.join(st.sensors)
        self.period_ns = st.period_ns
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
        self._pending = None                # (future, speed) of a design being built
        self._refused_seen = 0
        self._first_design = True
        self._last_arrival = None           # monotonic time of the last reading (wall-clock flush)
        self._road_ns = None                # last road sample taken (lockstep progress)
        self._malformed = 0                 # malformed road blocks refused
        self._malformed_said = None         # monotonic time that was last logged
        # outputs; one message object each, refilled for every publish
        self.pub_est = self.create_publisher(RideEstimate, ESTIMATE_TOPIC, STREAM_QOS)
        self.pub_force = self.create_publisher(WrenchStamped, ESTIMATED_FORCE_TOPIC, STREAM_QOS)
        self.pub_road = self.create_publisher(RoadProfile, ESTIMATED_ROAD_TOPIC, STREAM_QOS)
        # published serialized (cdr.py: rclpy's message conversion costs more than the filter step)
        self._est_cdr = HeaderLayout(RideEstimate.get_fields_and_field_types())
        self._force_cdr = HeaderDoubles(self.contact_frame_id, 6)        # force x y z, torque x y z
        self._fields = [(f, f + '_std', name) for f, name in ESTIMATE_FIELDS.items()]
        self._block = None                  # road block being filled: [t0_ns, speed, distance, elevation, rate]
        self._road_seq = 0                  # estimates in the road blocks sent
        self._distance = None               # integrated distance at the last estimate
        self._last_est = None               # (t_ns, speed) of the last estimate
        self.diagnostics = InputDiagnostics(self, 'sensor input', 'ride_observer', ObserverStream.LOSS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._poll = self.create_timer(POLL_S, self._poll_pending, clock=steady)
        self._poll.cancel()
        self.diag_timer = self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.flush_timer = None if self.sim else self.create_timer(SILENCE_S / 2, self._on_silence, clock=steady)
        # inputs
        self.subs = []
        for name in st.sensors:
            topic = SENSOR_TOPICS[name]
            if name == 'travel':
                cb = self._on_travel
                self.subs.append(self.create_subscription(JointState, topic, cb, STREAM_QOS))
            else:
                self.subs.append(self.create_subscription(Imu, topic, self._imu_callback(name), STREAM_QOS,
                                                          raw=True))
        self.speed_source = v['observer.speed_source']
        if self.speed_source == 'odom':
            self.speed_sub = self.create_subscription(Odometry, ODOM_TOPIC, self._on_odom, STREAM_QOS)
        else:
            self.speed_sub = self.create_subscription(RoadProfile, ROAD_TOPIC, self._on_road, STREAM_QOS)
        self.subs.append(self.speed_sub)
        outs = [self.pub_est, self.pub_force, self.pub_road]
        self.lockstep = LockstepReporter(self, self.subs, outs) if self.sim else None
        self.get_logger().info(
            f'ride observer: sensors {self.sensor_set} ({", ".join(s.topic_name for s in self.subs[:-1])}) at '
            f'{st.rate:g} Hz, fixed lag {st.lag * 1e3:g} ms ({st.lag_steps} samples), speed from '
            f'{self.speed_sub.topic_name}' + (', lockstep on /lockstep' if self.sim else ''))
        if st._check_speed(float(v['speed'])) is None:
            self._request(float(v['speed']))    # the likely first design, built while the inputs connect

    # ---- parameters
    def _check(self, values):
        speed = self.stream.design.speed if self.stream is not None and self.stream.design is not None \
            else float(values['speed'])
        hybrid_from_flat(values, speed=speed)       # ranges, and the running speed below the critical one
        check_road_band(values)

    def _apply(self, values, changed):
        if self.stream is not None:
            self._after(self.stream.set_values(values))

    # ---- designs off the hot path
    def _request(self, speed: float):
        if self._pending is None:
            self._pending = (self._pool.submit(self.stream.build, speed), speed)
            self._poll.reset()

    def _poll_pending(self):
        if self._pending is None:
            self._poll.cancel()
            return
        fut, speed = self._pending
        if not fut.done():
            return
        self._pending = None
        self._poll.cancel()
        try:
            design = fut.result()
        except ValueError as exc:
            self.get_logger().error(f'observer design for {speed:g} m/s refused: {exc}; keeping the running one')
            out = self.stream.refuse(speed, str(exc))
        else:
            self._log_design(design)
            out = self.stream.install(design)
        self._after(out)

    def _log_design(self, d):
        st = self.stream
        i_tz, i_zr = d.output_index('T_z_lp'), d.output_index('Z_r')
        if st.lag_steps:
            cov = d.lag_gains(st.lag_steps)[1][-1]
            tz, zr = math.sqrt(cov[i_tz, i_tz]), math.sqrt(cov[i_zr, i_zr])
        else:
            tz, zr = d.steady_std[i_tz], d.steady_std[i_zr]
        what = 'observer design' if self._first_design else 'observer design swapped in'
        self._first_design = False
        self.get_logger().info(
            f'{what}: {d.speed:g} m/s, sensors {"+".join(d.measurement_names)} at {d.rate:g} Hz, lag '
            f'{st.lag * 1e3:g} ms, {d.n_states} states; steady-state std T_z_lp {tz:.4g} N, Z_r {zr * 1e3:.4g} mm '
            f'(filter without lag {d.steady_std[i_tz]:.4g} N, {d.steady_std[i_zr] * 1e3:.4g} mm); '
            f'built in {d.build_seconds:.2f} s')

    # ---- inputs
    def _imu_callback(self, name):
        def cb(raw: bytes):                 # serialized: only the stamp and linear_acceleration.z are read
            t_ns, z = imu_stamp_and_accel_z(raw)
            self._reading_ns(name, t_ns, z)
        return cb

    def _on_travel(self, msg: JointState):
        self._reading('travel', msg.header.stamp, travel_reading(msg))

    def _reading(self, name, stamp, value):
        self._reading_ns(name, stamp.sec * _NS + stamp.nanosec, value)

    def _reading_ns(self, name, t_ns, value):
        st = self.stream
        out = st.push_reading(name, t_ns, value)
        if not self.sim:
            self._last_arrival = time.monotonic()
            if st.pending and st.newest_ns is not None:
                out += st.flush(st.newest_ns - 2 * self.period_ns - 1)
        self._after(out)

    def _on_road(self, msg: RoadProfile):
        t = msg.header.stamp.sec * _NS + msg.header.stamp.nanosec
        n = len(msg.elevation)
        fault = block_fault(msg.sample_period, n, len(msg.elevation_rate), len(msg.distance))
        if fault is not None:                 # as the hybrid node: refused whole, its speed not taken
            self._malformed += 1
            now = time.monotonic()
            if self._malformed_said is None or now - self._malformed_said >= REFUSAL_LOG_S:
                self._malformed_said = now
                self.get_logger().warning(f'{ROAD_TOPIC} block refused: {fault} (sequence {msg.sequence}); '
                                          f'{self._malformed} refused so far (said at most every '
                                          f'{REFUSAL_LOG_S:g} s)')
            return
        self._road_ns = block_last_ns(t, n, msg.sample_period)
        self._after(self.stream.push_speed(t, msg.speed, self._road_ns))

    def _on_odom(self, msg: Odometry):
        self._after(self.stream.push_speed(msg.header.stamp.sec * _NS + msg.header.stamp.nanosec,
                                           msg.twist.twist.linear.x))

    def _on_silence(self):
        """Wall clock: every sensor silent for SILENCE_S: the pending instants are processed."""
        if self._last_arrival is not None and self.stream.pending and \
                time.monotonic() - self._last_arrival > SILENCE_S:
            self._after(self.stream.flush())

    def _after(self, out):
        """Publish the estimates released, ask for a design if one is wanted, report progress."""
        for e in out:
            self._publish(e)
        st = self.stream
        if st.counters['refused_speeds'] != self._refused_seen:
            self._refused_seen = st.counters['refused_speeds']
            v, why = st.refused
            running = f'{st.design.speed:g} m/s' if st.design is not None else 'no design yet'
            self.get_logger().warning(f'speed {v:g} m/s refused: {why}; running on {running}')
        if self._pending is None:
            v = st.needs_design()
            if v is not None:
                self._request(v)
        if self.lockstep is not None and st.last_ns is not None:
            t = st.last_ns
            if self._road_ns is not None and not st.holding:
                t = max(t, min(t + SENSOR_LATENCY_NS, self._road_ns))
            self.lockstep.progress(t)

    # ---- outputs
    def _publish(self, e):
        vals, std = e.values, e.std
        if self.pub_est.get_subscription_count():        # (nothing to fill when no one listens)
            m = {'lag': e.lag, 'speed': e.speed, 'sensors': self.sensor_set, 'missing': e.missing, 'nis': e.nis}
            for f, fs, name in self._fields:
                m[f], m[fs] = vals[name], std[name]
            self.pub_est.publish(self._est_cdr.encode(e.t_ns, self.frame_id, m))
        if self.pub_force.get_subscription_count():
            self.pub_force.publish(self._force_cdr.message(e.t_ns, {0: vals['T_x_lp'], 2: vals['T_z_lp']}))
        self._road_sample(e)

    def _road_sample(self, e):
        last = self._last_est
        if last is None or e.t_ns <= last[0]:
            self._distance = 0.0              # the first estimate, or a restart (the stamps went back)
        else:
            self._distance += e.speed * (e.t_ns - last[0]) * 1e-9
        b = self._block
        if b is not None and (e.t_ns != last[0] + self.period_ns or e.speed != b[1]):
            self._send_block()                # not consecutive (a hole, a restart) or another speed
            b = None
        if b is None:
            b = self._block = [e.t_ns, e.speed, [], [], []]
        b[2].append(self._distance)
        b[3].append(e.values['Z_r'])
        b[4].append(e.values['Z_r_rate'])
        self._last_est = (e.t_ns, e.speed)
        if len(b[2]) >= ROAD_BLOCK:
            self._send_block()

    def _send_block(self):
        b = self._block
        self._block = None
        if not b or not b[2]:
            return
        n = len(b[2])
        self._road_seq += n
        if not self.pub_road.get_subscription_count():
            return                            # (counted in the sequence all the same)
        m = RoadProfile()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(b[0], _NS)
        m.header.frame_id = self.road_frame_id
        m.sample_period = self.period_ns * 1e-9
        m.sequence = self._road_seq - n
        m.speed = float(b[1])
        m.distance, m.elevation, m.elevation_rate = b[2], b[3], b[4]
        self.pub_road.publish(m)

    def _publish_diagnostics(self):
        st = self.stream
        extra = {'sensors': self.sensor_set, 'speed_source': self.speed_source}
        if st.design is not None:
            extra['design_speed'] = f'{st.design.speed:.6g}'
        if st.last_ns is not None:
            extra['last_stamp_ns'] = str(st.last_ns)
        if st.pending:
            extra['pending_instants'] = str(st.pending)
        if st.holding:
            extra['holding'] = 'true'
        if st.refused is not None:
            extra['refused_speed'] = f'{st.refused[0]:.6g}'
        if self._malformed:
            extra['malformed_road_blocks'] = str(self._malformed)
        self.diagnostics.publish(st.counters, extra)

    def destroy_node(self):
        release_node(self)
        return super().destroy_node()


def imu_stamp_and_accel_z(raw: bytes) -> tuple:
    """(header stamp in ns, linear_acceleration.z) of a serialized sensor_msgs/Imu, read in place: the node
    needs two numbers of 40, and building the message object costs more than the filter step (cdr.py).
    Any other encoding is deserialized in full."""
    got = header_double(raw, IMU_ACCEL_Z)
    if got is not None:
        return got
    msg = deserialize_message(raw, Imu)
    return msg.header.stamp.sec * _NS + msg.header.stamp.nanosec, msg.linear_acceleration.z


def main(args=None):
    return run_node(RideObserverNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
