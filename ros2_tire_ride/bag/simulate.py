"""``tire-ride bag simulate``: the hybrid-model node, offline, over a recorded road (what-if runs).

Same road, other suspension: the RoadProfile samples of a bag are fed to a
:class:`~ros2_tire_ride.model.integrator.RideIntegrator` exactly as
:class:`ros2_tire_ride.nodes.hybrid_model.HybridModelNode` feeds its own
(``push_ns`` with the integer-ns header stamp, elevation, elevation rate,
speed; outputs stamped with their integer-ns ``t_ns``), with a
:class:`~ros2_tire_ride.model.hybrid.HybridModel` built from the parameter
file (``model.harmonics``, ``model.max_frequency``; integration and publish
rates, ``model.max_gap``).  The first model is built at the first message's
speed; when a message's speed moves by more than ``model.speed_tolerance``
from the model's, a model for that speed is built and swapped in before the
sample is pushed (the node does this in a worker thread and swaps at a later
sample; here it is synchronous, so the swap instant is deterministic).  A
speed that the parameters refuse (e.g. above the ring's critical speed,
eq. 2.2) keeps the running model, as in the node.

The output bag holds what the node publishes, with the same fields, frame
ids and stamps: ``ride/contact_force`` (WrenchStamped, force.x = T_x,
force.z = T_z), ``ride/body_acceleration`` (AccelStamped, linear.z = a_s),
``ride/state`` (RideState), in the road topic's namespace; message times in
the bag are the header stamps.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..model.hybrid import HybridModel
from ..model.integrator import RideIntegrator
from ..model.parameters import ParameterError, hybrid_from_flat
from .errors import BagError
from .reader import BagReader
from .typestore import (ACCEL_TOPIC, ACCEL_TYPE, FORCE_TOPIC, ROAD_TOPIC, ROAD_TYPE, STATE_TOPIC, STATE_TYPE,
                        WRENCH_TYPE, suite_typestore)
from .writer import BagWriter, default_qos

__all__ = ['simulate_bag', 'SimulationSummary', 'model_from_values', 'node_parameter', 'OutputEncoder']


def model_from_values(values: dict, speed: float):
    """HybridModel for schema ``values`` at ``speed`` (m/s), as the node's ``model_from_values``."""
    params = hybrid_from_flat(values, speed=speed)
    return HybridModel(params, int(values['model.harmonics']), float(values['model.max_frequency']))


def node_parameter(params_file, node: str, name: str, default):
    """A non-schema parameter (e.g. ``frame_id``) of ``node`` in a ROS params file (``/**`` then the node)."""
    import yaml
    if params_file is None:
        return default
    try:
        doc = yaml.safe_load(Path(params_file).read_text()) or {}
    except (OSError, yaml.YAMLError):
        return default
    value = default
    for key in ('/**', node, '/' + node):
        sec = doc.get(key) if isinstance(doc, dict) else None
        if isinstance(sec, dict) and isinstance(sec.get('ros__parameters'), dict) and \
                name in sec['ros__parameters']:
            value = sec['ros__parameters'][name]
    return value


class OutputEncoder:
    """Serializes one RideOutput into the node's three messages (rosbags CDR)."""

    def __init__(self, typestore, frame_id: str = 'base_link', contact_frame_id: str = 'tire_contact'):
        self.ts = typestore
        T = typestore.types
        self.Time, self.Header = T['builtin_interfaces/msg/Time'], T['std_msgs/msg/Header']
        self.Vector3 = T['geometry_msgs/msg/Vector3']
        self.Wrench, self.WrenchStamped = T['geometry_msgs/msg/Wrench'], T[WRENCH_TYPE]
        self.Accel, self.AccelStamped = T['geometry_msgs/msg/Accel'], T[ACCEL_TYPE]
        self.RideState = T[STATE_TYPE]
        self.frame_id, self.contact_frame_id = frame_id, contact_frame_id

    def encode(self, out):
        """(t_ns, wrench bytes, accel bytes, state bytes) for RideOutput ``out``."""
        y = dict(zip(out.names, out.y.tolist()))
        ns = out.t_ns if out.t_ns is not None else int(round(out.t * 1e9))
        stamp = self.Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        V = self.Vector3
        w = self.WrenchStamped(header=self.Header(stamp=stamp, frame_id=self.contact_frame_id),
                               wrench=self.Wrench(force=V(x=y['T_x'], y=0.0, z=y['T_z']),
                                                  torque=V(x=0.0, y=0.0, z=0.0)))
        a = self.AccelStamped(header=self.Header(stamp=stamp, frame_id=self.frame_id),
                              accel=self.Accel(linear=V(x=0.0, y=0.0, z=y['a_s']), angular=V(x=0.0, y=0.0, z=0.0)))
        s = self.RideState(header=self.Header(stamp=stamp, frame_id=self.frame_id),
                           speed=out.speed, omega_bar=out.omega_bar, z_s=y['Z_s'], z_s_rate=y['Z_s_rate'],
                           hub_height=y['hub'], tire_deflection=y['Z_u'], x_u=y['X_u'],
                           t_z=y['T_z'], t_x=y['T_x'], a_s=y['a_s'])
        ser = self.ts.serialize_cdr
        return ns, bytes(ser(w, WRENCH_TYPE)), bytes(ser(a, ACCEL_TYPE)), bytes(ser(s, STATE_TYPE))


@dataclass
class SimulationSummary:
    road_bag: str
    out_bag: str
    road_topic: str
    samples: int
    outputs: int
    swaps: int
    refused_speeds: int
    counters: dict
    simulated_s: float
    wall_s: float
    speeds: list = field(default_factory=list)

    @property
    def real_time_factor(self) -> float:
        return self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d['real_time_factor'] = self.real_time_factor
        return d


def simulate_bag(road_bag, values: dict, out_bag, *, topic: str | None = None, storage: str = 'mcap',
                 distro: str = 'kilted', frame_id: str = 'base_link', contact_frame_id: str = 'tire_contact',
                 copy_road: bool = False, log=None) -> SimulationSummary:
    """Run the hybrid model over the road of ``road_bag``; write the node's outputs to ``out_bag``."""
    t_wall = time.perf_counter()
    out_path = Path(out_bag)
    if out_path.exists():
        raise BagError(out_path, 'exists already; choose a new output bag')
    try:
        return _simulate(road_bag, values, out_path, topic, storage, distro, frame_id, contact_frame_id,
                         copy_road, log, t_wall)
    except BaseException:
        # no half-written output bag is left behind
        import shutil
        shutil.rmtree(out_path, ignore_errors=True)
        raise


def _simulate(road_bag, values, out_path, topic, storage, distro, frame_id, contact_frame_id, copy_road, log,
              t_wall):
    with BagReader(road_bag) as bag:
        name = bag.find_topic(ROAD_TYPE, topic, suffix=ROAD_TOPIC)
        bag.check_decodable(ROAD_TYPE, name)
        n_road = next(t.count for t in bag.topics() if t.name == name)
        if n_road == 0:
            raise BagError(bag.path, f'topic {name} has no messages')
        ns = name[:-len(ROAD_TOPIC)] if name.endswith(ROAD_TOPIC) else '/'
        ts = suite_typestore()
        enc = OutputEncoder(ts, frame_id, contact_frame_id)
        tol = float(values['model.speed_tolerance'])
        integ = None
        refused = 0
        speeds = []
        n = 0
        t_first = t_last = None
        qos = [default_qos(1000)]
        with BagWriter(out_path, storage=storage, distro=distro, typestore=ts) as w:
            c_force = w.add_connection(ns + FORCE_TOPIC, WRENCH_TYPE, qos)
            c_accel = w.add_connection(ns + ACCEL_TOPIC, ACCEL_TYPE, qos)
            c_state = w.add_connection(ns + STATE_TOPIC, STATE_TYPE, qos)
            c_road = w.add_connection(name, ROAD_TYPE, qos) if copy_road else None
            for _topic, typ, t_ns, raw in bag.messages([name]):
                msg = bag.decode(raw, typ, name)
                t_stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                speed = msg.speed
                if integ is None:
                    try:
                        model = model_from_values(values, speed)
                    except ParameterError as exc:
                        raise BagError(bag.path, f'first road sample: speed {speed:g} m/s is refused by the '
                                       f'parameters: {exc}') from None
                    integ = RideIntegrator(model, values['model.integration_rate'], values['model.publish_rate'],
                                           values['model.max_gap'])
                    speeds.append(float(speed))
                elif speed == speed and abs(speed - integ.model_speed) > tol:
                    try:
                        model = model_from_values(values, speed)
                    except ParameterError as exc:
                        refused += 1
                        if log and refused == 1:
                            log(f'road speed {speed:g} m/s refused: {exc}; keeping the running model')
                    else:
                        integ.swap(model)
                        speeds.append(float(speed))
                if copy_road:
                    w.write(c_road, t_ns, raw)
                for out in integ.push_ns(t_stamp, msg.elevation, msg.elevation_rate, speed):
                    o_ns, wb, ab, sb = enc.encode(out)
                    w.write(c_force, o_ns, wb)
                    w.write(c_accel, o_ns, ab)
                    w.write(c_state, o_ns, sb)
                n += 1
                if t_first is None:
                    t_first = t_stamp
                t_last = t_stamp
            outputs = w.counts[c_state.id]
    counters = integ.counters.as_dict()
    return SimulationSummary(str(road_bag), str(out_path), name, n, outputs, counters['swaps'], refused, counters,
                             (t_last - t_first) * 1e-9, time.perf_counter() - t_wall, speeds)
