"""hybrid_model_node: the hybrid quarter car integrated in real (or simulated) time.

Subscribes ``road/profile`` (RoadProfile blocks) and integrates each block in
one call of a :class:`~ros2_tire_ride.model.integrator.RideIntegrator`
(exact discretization of the truncated modal model, the road interpolated by
stamp).  Publishes on the absolute 1 / ``model.publish_rate`` grid of ROS
time, so every node on one clock has the same stamps:

* ``ride/state`` (RideState): every integration knot, one block per output
  period, with the speed the model used, the road's speed, and how many knots
  were integrated across a hole in the road stream;
* ``ride/contact_force`` (WrenchStamped: force.x = T_x, force.z = T_z, dynamic
  parts, N) and ``ride/body_acceleration`` (AccelStamped: linear.z = a_s,
  m/s^2): single samples at the publish rate from the anti-alias decimation
  filter (:mod:`~ros2_tire_ride.model.decimation`), each stamped with the
  instant it represents: the group delay (26 ms at 2000 / 200 Hz) before a
  multiple of the output period, so its filter window ends on that multiple
  and it goes out with the road block that ends there.

Speed comes from the road blocks.  When it moves by more than
``model.speed_tolerance`` from the model's, and whenever a suspension, tire or
model parameter changes, a new model is built in a worker thread and swapped
in carrying the physical state across.  Under simulated time the road blocks
wait for it, so the swap happens at the first block with the new speed
(deterministic, like the offline ``bag simulate``); on the wall clock the
running model goes on and the swap happens at the first block after the
build.  A speed the parameters refuse (negative, at or above the ring's
critical speed) is decided once per change, logged once, and the node runs on
its last valid speed (``ride/state`` says both).  Lost, dropped, bridged and
restarted road samples are counted on ``/diagnostics`` (WARN when any); a
malformed block (elevation and elevation_rate of different lengths, a sample
period not in (0, 3600] s) is refused whole, counted in ``dropped_malformed``
and said with its numbers (at most every 10 s per kind), and the node goes on
with the next block.
Under simulated time the node reports its progress on ``/lockstep``.

Simulated sensors (``sensors.imu``, ``sensors.hub``, ``sensors.travel``; the
truth for the virtual sensor ``ride_observer_node``): ``imu/data`` (sensor_msgs/Imu
in ``imu_frame_id``, linear_acceleration.z the body's specific force, gravity
included, z up), ``hub/imu`` (the hub's, in ``hub_frame_id``) and
``suspension/travel`` (sensor_msgs/JointState, joint ``suspension``, position the
travel Z_s - hub height, m) at ``sensors.rate``, with the noise, bias and
bandwidth of :mod:`~ros2_tire_ride.model.sensors` (seeded by ``sensors.seed``),
stamped with the instant they represent (a multiple of 1 / ``sensors.rate``)
and the covariance of their noise filled in.
"""
from __future__ import annotations

import concurrent.futures
import dataclasses
import time
from collections import deque

import numpy as np
from geometry_msgs.msg import AccelStamped, WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from ros2_tire_ride_msgs.msg import RideState, RoadProfile

from ..cdr import IMU_ACCEL_Z, HeaderDoubles, HeaderLayout, accelerometer_imu
from ..model.hybrid import HybridModel
from ..model.integrator import IntegratorCounters, RideIntegrator, block_fault, knot_runs
from ..model.modal import DEFAULT_OUTPUTS
from ..model.parameters import ParameterError, check_rates, hybrid_from_flat
from ..model.road_events import PLAUSIBLE_ELEVATION_M, PLAUSIBLE_SLOPE, plausibility_warnings
from ..model.sensors import SENSOR_OUTPUTS, SensorStream, noise_from_values, simulated_sensors
from ..topics import ride_state_arrays, ride_state_scalars
from .common import (
    ACCEL_TOPIC,
    FORCE_TOPIC,
    HUB_IMU_TOPIC,
    IMU_TOPIC,
    ROAD_TOPIC,
    STATE_TOPIC,
    STREAM_QOS,
    TRAVEL_TOPIC,
    InputDiagnostics,
    SchemaParameters,
    release_node,
    run_node,
)
from .lockstep import LockstepReporter

MODEL_PARAMS = ('speed', 'tire.a', 'tire.b', 'tire.h', 'tire.rho', 'tire.E', 'tire.p', 'tire.eta',
                'vehicle.m_s', 'vehicle.m_w', 'vehicle.k', 'vehicle.c', 'model.harmonics',
                'model.max_frequency', 'model.integration_rate', 'model.publish_rate',
                'model.speed_tolerance', 'model.max_gap', 'sensors.imu', 'sensors.hub', 'sensors.travel',
                'sensors.rate', 'sensors.seed', 'sensors.accel_density', 'sensors.accel_bias',
                'sensors.accel_bias_walk', 'sensors.travel_noise')
SENSOR_PARAMS = tuple(p for p in MODEL_PARAMS if p.startswith('sensors.'))
#: set at start only: the rates shape every stream; ``speed`` is the model's speed before the first road block,
#: after which the model follows the road's speed (a runtime set was taken and silently had no effect)
READ_ONLY = ('speed', 'model.integration_rate', 'model.publish_rate') + SENSOR_PARAMS
POLL_S = 0.005            # while a model is being built: how often to look whether it is ready
REFUSAL_LOG_S = 10.0      # a kind of malformed road block is said at most this often (wall time)


class HybridModelNode(Node):
    """Thin adapter: RoadProfile blocks in, ride outputs out; the physics is in the model layer."""

    def __init__(self):
        super().__init__('hybrid_model_node')
        self.frame_id = self.declare_parameter(
            'frame_id', 'base_link', ParameterDescriptor(description='frame_id of the ride outputs')).value
        self.contact_frame_id = self.declare_parameter(
            'contact_frame_id', 'tire_contact',
            ParameterDescriptor(description='frame_id of ride/contact_force')).value
        self.imu_frame_id = self.declare_parameter(
            'imu_frame_id', 'imu_link', ParameterDescriptor(description='frame_id of imu/data')).value
        self.hub_frame_id = self.declare_parameter(
            'hub_frame_id', 'hub_link', ParameterDescriptor(description='frame_id of hub/imu')).value
        self.integrator = None
        self.params = SchemaParameters(self, MODEL_PARAMS, self._check, self._apply, READ_ONLY)
        v = self.params.values
        sensors = simulated_sensors(v)
        # the sensors see outputs the ride streams do not carry (hub acceleration, travel)
        self.outputs = DEFAULT_OUTPUTS + tuple(SENSOR_OUTPUTS[s] for s in sensors
                                               if SENSOR_OUTPUTS[s] not in DEFAULT_OUTPUTS)
        self.integrator = RideIntegrator(HybridModel.from_values(v, v['speed'], outputs=self.outputs),
                                         v['model.integration_rate'], v['model.publish_rate'], v['model.max_gap'])
        self.sensors = SensorStream(sensors, 1.0 / v['model.integration_rate'], v['sensors.rate'],
                                    noise_from_values(v), v['sensors.seed']) if sensors else None
        self.sim = bool(self.get_parameter('use_sim_time').value)
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
        self._pending = None            # (future, speed) of a model being built
        self._wanted_speed = None
        self._dirty = False             # parameters changed since the last build started
        self._refused = None            # (speed, reason) of the last refused road speed
        self._held = deque()            # road blocks waiting for a model (simulated time)
        self._said = set()              # implausible road input already reported (elevation, slope)
        self._last_reading_ns = None    # stamp of the newest simulated sensor reading published
        self._refusal_said = {}         # kind of malformed block -> (monotonic time said, blocks since)
        self.pub_force = self.create_publisher(WrenchStamped, FORCE_TOPIC, STREAM_QOS)
        self.pub_accel = self.create_publisher(AccelStamped, ACCEL_TOPIC, STREAM_QOS)
        self.pub_state = self.create_publisher(RideState, STATE_TOPIC, STREAM_QOS)
        self.pub_sensors = self._sensor_publishers() if self.sensors is not None else []
        self.diagnostics = InputDiagnostics(self, 'road input', 'hybrid_model', IntegratorCounters.LOSS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._poll = self.create_timer(POLL_S, self._poll_pending, clock=steady)
        self._poll.cancel()
        self.diag_timer = self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        # the outputs published serialized (cdr.py: rclpy's message conversion costs more than the model)
        self._state_cdr = HeaderLayout(RideState.get_fields_and_field_types())
        self._force_cdr = HeaderDoubles(self.contact_frame_id, 6)         # force x y z, torque x y z
        self._accel_cdr = HeaderDoubles(self.frame_id, 6)                 # linear x y z, angular x y z
        names = self.integrator.names
        self._i_tx, self._i_tz, self._i_as = names.index('T_x'), names.index('T_z'), names.index('a_s')
        self.sub = self.create_subscription(RoadProfile, ROAD_TOPIC, self._on_road, STREAM_QOS)
        outs = [self.pub_state, self.pub_force, self.pub_accel] + [p for p, _ in self.pub_sensors]
        self.lockstep = LockstepReporter(self, [self.sub], outs) if self.sim else None
        m = self.integrator.model
        self.get_logger().info(
            f'hybrid model: {m.harmonics} harmonics, {m.modal.n_modes} modes kept below '
            f'{m.max_frequency:g} rad/s, {v["model.integration_rate"]:g} Hz integration, '
            f'{v["model.publish_rate"]:g} Hz output (decimation filter {self.integrator.fir.taps.size} taps, '
            f'delay {self.integrator.delay_s * 1e3:g} ms)' + (', lockstep on /lockstep' if self.sim else '')
            + (f'; simulated sensors {"+".join(self.sensors.names)} at {v["sensors.rate"]:g} Hz'
               if self.sensors is not None else ''))

    def _sensor_publishers(self) -> list:
        """(publisher, message) per simulated sensor, in the sensor stream's order, reused for every reading:
        a JointState, or an Imu as a serialized template (:class:`~ros2_tire_ride.cdr.HeaderDoubles`)."""
        out = []
        var = self.sensors.variance()
        for j, name in enumerate(self.sensors.names):
            if name == 'travel':
                m = JointState()
                m.name = ['suspension']
                m.header.frame_id = self.frame_id
                out.append((self.create_publisher(JointState, TRAVEL_TOPIC, STREAM_QOS), m))
                continue
            frame = self.imu_frame_id if name == 'body' else self.hub_frame_id
            topic = IMU_TOPIC if name == 'body' else HUB_IMU_TOPIC
            out.append((self.create_publisher(Imu, topic, STREAM_QOS), accelerometer_imu(frame, var[j])))
        return out
    # ---- parameters
    def _check(self, values):
        # build the parameter objects (cheap): range, critical speed etc. are checked there
        params = hybrid_from_flat(values, speed=values['speed'])
        if self.integrator is not None:
            # the running speed must stay below the critical speed of the new tire (eq. 2.2)
            dataclasses.replace(params, omega_bar=self.integrator.model_speed / params.tire.a)
        check_rates(values)

    def _apply(self, values, changed):
        if self.integrator is not None and changed - {'speed', 'model.speed_tolerance', 'model.max_gap'}:
            self._dirty = True
            self._refused = None
            self._request(self.integrator.model_speed)
        if self.integrator is not None:
            self.integrator.max_gap = float(values['model.max_gap'])

    # ---- model rebuilds off the hot path
    def _request(self, speed: float):
        self._wanted_speed = speed
        if self._pending is None:
            values = dict(self.params.values)
            self._dirty = False
            self._pending = (self._pool.submit(self._build, values, speed, self.outputs), speed)
            self._poll.reset()

    @staticmethod
    def _build(values, speed, outputs=DEFAULT_OUTPUTS):
        model = HybridModel.from_values(values, speed, outputs=outputs)
        model.discretize(1.0 / float(values['model.integration_rate']))._lifted_steps(10)   # warm caches
        return model

    def _poll_pending(self):
        """Swap a finished model in; under simulated time, go on with the blocks that waited for it."""
        if self._pending is None:
            self._poll.cancel()
            return
        fut, speed = self._pending
        if not fut.done():
            return
        self._pending = None
        try:
            model = fut.result()
        except (ParameterError, ValueError) as exc:
            self._refused = (speed, str(exc))
            self.get_logger().error(f'model rebuild for {speed:g} m/s refused: {exc}; keeping the running model')
        else:
            self.integrator.swap(model)
            self.get_logger().info(f'model swapped in: {speed:g} m/s (omega_bar {model.params.omega_bar:.2f} rad/s)')
        tol = float(self.params.values['model.speed_tolerance'])
        wanted = self._wanted_speed
        if self._dirty or (wanted is not None and abs(wanted - self.integrator.model_speed) > tol):
            self._request(self._wanted_speed)
        if self._pending is None:
            self._poll.cancel()
            if self.sim:
                self._drain()

    def _wants_model(self, speed: float) -> bool:
        """Whether road ``speed`` needs another model; refused speeds are decided once per change."""
        tol = float(self.params.values['model.speed_tolerance'])
        if not speed == speed or abs(speed - self.integrator.model_speed) <= tol:
            return False
        if self._pending is not None and abs(self._pending[1] - speed) <= tol:
            return False
        if self._refused is not None and abs(self._refused[0] - speed) <= tol:
            return False
        try:
            hybrid_from_flat(self.params.values, speed=speed)
        except ParameterError as exc:
            self._refused = (speed, str(exc))
            self.get_logger().warning(f'road speed {speed:g} m/s refused: {exc}; running on '
                                      f'{self.integrator.model_speed:g} m/s')
            return False
        self._refused = None
        return True

    # ---- road in, ride out
    def _refuse_malformed(self, msg: RoadProfile) -> bool:
        """Refuse a malformed block whole (counted, said with its numbers): True if it was."""
        n = len(msg.elevation)
        fault = block_fault(msg.sample_period, n, len(msg.elevation_rate), len(msg.distance))
        if fault is None:
            return False
        self.integrator.refuse_block(n, msg.sequence)
        kind = fault.split(' ', 1)[0]
        now = time.monotonic()
        said, since = self._refusal_said.get(kind, (None, 0))
        if said is None or now - said >= REFUSAL_LOG_S:
            self._refusal_said[kind] = (now, 0)
            self.get_logger().warning(
                f'road/profile block refused: {fault} (sequence {msg.sequence}, stamp '
                f'{msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d} s, speed {msg.speed:g} m/s); '
                f'{self.integrator.counters.dropped_malformed} samples refused so far'
                + (f', {since} more such blocks since last said' if since else '')
                + f' (said at most every {REFUSAL_LOG_S:g} s)')
        else:
            self._refusal_said[kind] = (said, since + 1)
        if self.lockstep is not None and self.integrator.last_stamp_ns is not None:
            self.lockstep.progress(self.integrator.last_stamp_ns)
        return True

    def _on_road(self, msg: RoadProfile):
        if self.sim:
            self._held.append(msg)
            self._drain()
            return
        if self._pending is not None:
            self._poll_pending()
        if self._refuse_malformed(msg):      # before its speed is looked at: it changes nothing
            return
        if self._wants_model(msg.speed):
            self._request(msg.speed)         # the running model goes on meanwhile
        self._integrate(msg)

    def _drain(self):
        """Simulated time: integrate the waiting blocks in order; a speed change waits for its model."""
        while self._held and self._pending is None:
            msg = self._held[0]
            if self._refuse_malformed(msg):
                self._held.popleft()
                continue
            if self._wants_model(msg.speed):
                self._request(msg.speed)
                return                       # the swap happens exactly at this block
            self._held.popleft()
            self._integrate(msg)

    def _integrate(self, msg: RoadProfile):
        z, zd = np.frombuffer(msg.elevation, float), np.frombuffer(msg.elevation_rate, float)
        if len(self._said) < 2 and z.size:
            self._check_plausible(z, zd, msg.speed)
        res = self.integrator.push_block(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                                         msg.sample_period, z, zd, msg.speed, msg.sequence)
        # the decimated samples first: what a vehicle stack waits for (the ride/state blocks are for analysis)
        if res.samples and (self.pub_force.get_subscription_count() or self.pub_accel.get_subscription_count()):
            for sample in res.samples:              # (nothing to fill when no one listens)
                self._publish_sample(sample)
        for block in res.blocks:
            self._publish_block(block)
        if self.sensors is not None:                # (one push per run of blocks: its readings at once)
            for t0_ns, y, names in knot_runs(res.batches):
                stamps, values = self.sensors.push_arrays(t0_ns, y, names)
                for t_ns, v in zip(stamps.tolist(), values):
                    self._publish_reading(t_ns, v)
        if self.lockstep is not None and self.integrator.last_stamp_ns is not None:
            self.lockstep.progress(self.integrator.last_stamp_ns)

    def _check_plausible(self, z, zd, speed):
        """Elevations and slopes no road has (a profile in mm read as m): each kind said once, with numbers."""
        v = max(abs(speed), 1e-3)
        for kind, bad, words in (('elevation', np.abs(z).max() > PLAUSIBLE_ELEVATION_M, 'elevations'),
                                 ('slope', np.abs(zd).max() > PLAUSIBLE_SLOPE * v, 'slopes')):
            if bad and kind not in self._said:
                self._said.add(kind)
                for w in plausibility_warnings(z if kind == 'elevation' else (),
                                               zd / v if kind == 'slope' else None, 'road/profile', about_mean=False):
                    if words in w:
                        self.get_logger().warning(w + ' (said once)')

    def _publish_block(self, block):
        self.pub_state.publish(self._state_cdr.encode_arrays(block.t0_ns, self.frame_id, ride_state_scalars(block),
                                                             ride_state_arrays(block)))

    def _publish_reading(self, t_ns: int, values):
        self._last_reading_ns = t_ns
        sec, nsec = divmod(t_ns, 1_000_000_000)
        for (pub, m), name, val in zip(self.pub_sensors, self.sensors.names, values):
            if name == 'travel':
                m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
                m.position = [float(val)]
                pub.publish(m)
            else:
                pub.publish(m.message(t_ns, {IMU_ACCEL_Z: float(val)}))

    def _publish_sample(self, sample):
        y = sample.y
        force = {0: float(y[self._i_tx]), 2: float(y[self._i_tz])}         # force.x = T_x, force.z = T_z
        self.pub_force.publish(self._force_cdr.message(sample.t_ns, force))
        self.pub_accel.publish(self._accel_cdr.message(sample.t_ns, {2: float(y[self._i_as])}))

    def _publish_diagnostics(self):
        integ = self.integrator
        extra = {'model_speed': f'{integ.model_speed:.6g}', 'decimation_delay_s': f'{integ.delay_s:.6g}'}
        if integ.last_stamp_ns is not None:
            extra['last_stamp_ns'] = str(integ.last_stamp_ns)
        if integ.run_start_ns is not None:
            extra['run_start_ns'] = str(integ.run_start_ns)
        if self._refused is not None:
            extra['refused_road_speed'] = f'{self._refused[0]:.6g}'
        if self._held:
            extra['held_blocks'] = str(len(self._held))
        if self._last_reading_ns is not None:
            extra['last_reading_ns'] = str(self._last_reading_ns)     # the simulated sensors' newest instant
        self.diagnostics.publish(integ.counters.as_dict(), extra)

    def destroy_node(self):
        release_node(self)
        return super().destroy_node()


def main(args=None):
    return run_node(HybridModelNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
