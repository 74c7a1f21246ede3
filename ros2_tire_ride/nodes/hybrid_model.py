"""hybrid_model_node: the hybrid quarter car integrated in real (or simulated) time.

Subscribes ``road/profile`` and feeds each sample to a
:class:`~ros2_tire_ride.model.integrator.RideIntegrator` (fixed-rate exact
discretization of the truncated modal model, road interpolated by stamp).
Publishes, on the multiples of ``1 / model.publish_rate`` of ROS time (road
stamps; the same stamps for every node on one clock) and stamped with that
time: ``ride/contact_force`` (WrenchStamped: force.x = T_x, force.z = T_z,
dynamic parts, N), ``ride/body_acceleration`` (AccelStamped: linear.z = a_s,
m/s^2) and ``ride/state`` (RideState).

Speed comes from the RoadProfile messages: when it moves by more than
``model.speed_tolerance`` from the model's speed, and whenever a suspension,
tire or model parameter changes, a new model is built in a worker thread
(off the road callback) and swapped in at the next sample, carrying the
physical state across.  Refused parameter changes leave the running model
untouched.  Dropped, bridged and restarted road samples are counted and
published on ``/diagnostics``.
"""
from __future__ import annotations

import concurrent.futures
import dataclasses

from geometry_msgs.msg import AccelStamped, WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from ros2_tire_ride_msgs.msg import RideState, RoadProfile

from ..model.hybrid import HybridModel
from ..model.integrator import RideIntegrator
from ..model.parameters import ParameterError, hybrid_from_flat
from .common import (ACCEL_TOPIC, FORCE_TOPIC, ROAD_TOPIC, STATE_TOPIC, STREAM_QOS, InputDiagnostics,
                     SchemaParameters, run_node)

MODEL_PARAMS = ('speed', 'tire.a', 'tire.b', 'tire.h', 'tire.rho', 'tire.E', 'tire.p', 'tire.eta',
                'vehicle.m_s', 'vehicle.m_w', 'vehicle.k', 'vehicle.c', 'model.harmonics',
                'model.max_frequency', 'model.integration_rate', 'model.publish_rate',
                'model.speed_tolerance', 'model.max_gap')
READ_ONLY = ('model.integration_rate', 'model.publish_rate')


def model_from_values(values: dict, speed: float) -> HybridModel:
    """HybridModel for schema ``values`` at ``speed`` (m/s); raises ParameterError."""
    params = hybrid_from_flat(values, speed=speed)
    return HybridModel(params, int(values['model.harmonics']), float(values['model.max_frequency']))


class HybridModelNode(Node):
    """Thin adapter: RoadProfile in, ride outputs out; the physics is in the model layer."""

    def __init__(self):
        super().__init__('hybrid_model_node')
        self.frame_id = self.declare_parameter(
            'frame_id', 'base_link', ParameterDescriptor(description='frame_id of the ride outputs')).value
        self.contact_frame_id = self.declare_parameter(
            'contact_frame_id', 'tire_contact',
            ParameterDescriptor(description='frame_id of ride/contact_force')).value
        self.integrator = None
        self.params = SchemaParameters(self, MODEL_PARAMS, self._check, self._apply, READ_ONLY)
        v = self.params.values
        self.integrator = RideIntegrator(model_from_values(v, v['speed']), v['model.integration_rate'],
                                         v['model.publish_rate'], v['model.max_gap'])
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
        self._pending = None            # (future, speed) of a model being built
        self._wanted_speed = None
        self._dirty = False             # parameters changed since the last build started
        self.pub_force = self.create_publisher(WrenchStamped, FORCE_TOPIC, STREAM_QOS)
        self.pub_accel = self.create_publisher(AccelStamped, ACCEL_TOPIC, STREAM_QOS)
        self.pub_state = self.create_publisher(RideState, STATE_TOPIC, STREAM_QOS)
        self.diagnostics = InputDiagnostics(self, 'road input', 'hybrid_model',
                                            ('dropped_nonfinite', 'dropped_backwards', 'gaps', 'resets'))
        self.sub = self.create_subscription(RoadProfile, ROAD_TOPIC, self._on_road, STREAM_QOS)
        self.diag_timer = self.create_timer(1.0, self._publish_diagnostics)
        m = self.integrator.model
        self.get_logger().info(
            f'hybrid model: {m.harmonics} harmonics, {m.modal.n_modes} modes kept below '
            f'{m.max_frequency:g} rad/s, {v["model.integration_rate"]:g} Hz integration, '
            f'{v["model.publish_rate"]:g} Hz output')

    # ---- parameters
    def _check(self, values):
        # build the parameter objects (cheap): range, critical speed etc. are checked there
        params = hybrid_from_flat(values, speed=values['speed'])
        if self.integrator is not None:
            # the running speed must stay below the critical speed of the new tire (eq. 2.2)
            dataclasses.replace(params, omega_bar=self.integrator.model_speed / params.tire.a)
        ratio = values['model.integration_rate'] / values['model.publish_rate']
        if abs(ratio - round(ratio)) > 1e-9:
            raise ParameterError('model.publish_rate', f'{values["model.publish_rate"]:g} Hz must divide '
                                 f'model.integration_rate = {values["model.integration_rate"]:g} Hz')

    def _apply(self, values, changed):
        if self.integrator is not None and changed - {'speed', 'model.speed_tolerance', 'model.max_gap'}:
            self._dirty = True
            self._request(self.integrator.model_speed)
        if self.integrator is not None:
            self.integrator.max_gap = float(values['model.max_gap'])

    # ---- model rebuilds off the hot path
    def _request(self, speed: float):
        self._wanted_speed = speed
        if self._pending is None:
            values = dict(self.params.values)
            self._dirty = False
            self._pending = (self._pool.submit(self._build, values, speed), speed)

    @staticmethod
    def _build(values, speed):
        model = model_from_values(values, speed)
        model.discretize(1.0 / float(values['model.integration_rate']))._lifted  # noqa: B018 - warm caches
        _ = model.modal
        return model

    def _poll_pending(self):
        fut, speed = self._pending
        if not fut.done():
            return
        self._pending = None
        try:
            model = fut.result()
        except (ParameterError, ValueError) as exc:
            self.get_logger().error(f'model rebuild for {speed:g} m/s refused: {exc}; keeping the running model')
        else:
            self.integrator.swap(model)
            self.get_logger().info(f'model swapped in: {speed:g} m/s (omega_bar {model.params.omega_bar:.2f} rad/s)')
        tol = float(self.params.values['model.speed_tolerance'])
        if self._dirty or (self._wanted_speed is not None and abs(self._wanted_speed - self.integrator.model_speed) > tol):
            self._request(self._wanted_speed)

    # ---- road in, ride out
    def _on_road(self, msg: RoadProfile):
        integ = self.integrator
        if self._pending is not None:
            self._poll_pending()
        speed = msg.speed
        tol = float(self.params.values['model.speed_tolerance'])
        if speed == speed and abs(speed - integ.model_speed) > tol and \
                (self._pending is None or abs(self._pending[1] - speed) > tol):
            try:
                hybrid_from_flat(self.params.values, speed=speed)
            except ParameterError as exc:
                self.get_logger().warning(f'road speed {speed:g} m/s refused: {exc}', throttle_duration_sec=5.0)
            else:
                self._request(speed)
        outs = integ.push_ns(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                            msg.elevation, msg.elevation_rate, speed)
        for out in outs:
            self._publish(out)

    def _publish(self, out):
        y = dict(zip(out.names, out.y.tolist()))
        w = WrenchStamped()
        w.header.stamp.sec, w.header.stamp.nanosec = divmod(out.t_ns, 1_000_000_000)
        w.header.frame_id = self.contact_frame_id
        w.wrench.force.x, w.wrench.force.z = y['T_x'], y['T_z']
        a = AccelStamped()
        a.header.stamp = w.header.stamp
        a.header.frame_id = self.frame_id
        a.accel.linear.z = y['a_s']
        s = RideState()
        s.header.stamp = w.header.stamp
        s.header.frame_id = self.frame_id
        s.speed, s.omega_bar = out.speed, out.omega_bar
        s.z_s, s.z_s_rate, s.hub_height = y['Z_s'], y['Z_s_rate'], y['hub']
        s.tire_deflection, s.x_u = y['Z_u'], y['X_u']
        s.t_z, s.t_x, s.a_s = y['T_z'], y['T_x'], y['a_s']
        self.pub_force.publish(w)
        self.pub_accel.publish(a)
        self.pub_state.publish(s)

    def _publish_diagnostics(self):
        integ = self.integrator
        extra = {'model_speed': f'{integ.model_speed:.6g}'}
        if integ.run_start_ns is not None:
            extra['run_start_ns'] = str(integ.run_start_ns)
        self.diagnostics.publish(integ.counters.as_dict(), extra)

    def destroy_node(self):
        if getattr(self, '_pool', None) is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
        return super().destroy_node()


def main(args=None):
    return run_node(HybridModelNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
