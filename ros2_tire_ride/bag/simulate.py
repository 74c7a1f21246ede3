"""``tire-ride bag simulate``: the hybrid-model node, offline, over a recorded road (what-if runs).

Same road, other suspension: the RoadProfile blocks of a bag go into a
:class:`~ros2_tire_ride.model.integrator.RideIntegrator` as the node feeds it
(stamps in integer ns, elevation, rate, speed, sequence), with a
:class:`~ros2_tire_ride.model.hybrid.HybridModel` of the parameter file.
Consecutive blocks that continue each other (next stamp and sequence, same
speed, finite samples) are integrated together, up to :data:`BATCH_SAMPLES`
at a time: the same recurrence as block by block, to rounding, and several
times faster; the node's outputs of a batch come back as arrays
(:class:`~ros2_tire_ride.model.integrator.RideBlocks`) and are encoded and
written a run at a time.  The first model is built at the first block's
speed; a block whose speed moves by more than ``model.speed_tolerance`` gets
its model before it is integrated (the node does the same under simulated
time).  A speed the parameters refuse (above the ring's critical speed, eq.
2.2) keeps the running model, as in the node.

The output bag holds what the node publishes, with the same fields, frame
ids and stamps: ``ride/state`` (RideState blocks of the integration-rate
knots), ``ride/contact_force`` (WrenchStamped, force.x = T_x, force.z = T_z)
and ``ride/body_acceleration`` (AccelStamped, linear.z = a_s) from the
decimation filter, and the simulated sensors the parameters switch on
(``sensors.imu``, ``sensors.hub``, ``sensors.travel``: ``imu/data``, ``hub/imu``,
``suspension/travel``, the node's :class:`~ros2_tire_ride.model.sensors.SensorStream`
with the same seed), in the road topic's namespace; message times in the bag
are the header stamps.  The messages are the node's own bytes: serialized by
the encoders the node publishes with (:mod:`ros2_tire_ride.cdr`), a batch at a
time, and written a topic's batch at once (:meth:`BagWriter.write_many`); the
travel sensor's JointState goes through rosbags' serializer.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..cdr import IMU_ACCEL_Z, HeaderDoubles, HeaderLayout, accelerometer_imu
from ..model.hybrid import HybridModel
from ..model.integrator import MAX_SAMPLE_PERIOD_S, RideIntegrator, block_fault, knot_runs, runs
from ..model.modal import DEFAULT_OUTPUTS
from ..model.parameters import ParameterError, check_rates
from ..model.sensors import SENSOR_OUTPUTS, SensorStream, noise_from_values, simulated_sensors
from ..topics import SENSOR_TOPICS, ride_state_rows
from .errors import BagError
from .reader import BagReader, stamp_ns
from .typestore import (
    ACCEL_TOPIC,
    ACCEL_TYPE,
    FORCE_TOPIC,
    IMU_TYPE,
    JOINT_STATE_TYPE,
    ROAD_TOPIC,
    ROAD_TYPE,
    STATE_TOPIC,
    STATE_TYPE,
    TRAVEL_TOPIC,
    WRENCH_TYPE,
    field_types,
    suite_typestore,
)
from .writer import BagWriter, default_qos

__all__ = ['simulate_bag', 'SimulationSummary', 'node_parameter', 'OutputWriter']

BATCH_SAMPLES = 7680       # road samples integrated in one call at most (7.68 s at 1 kHz: 1.3x faster than 2000)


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


class OutputWriter:
    """The node's output messages of each integrated batch, serialized at once with the node's own encoders
    (:mod:`ros2_tire_ride.cdr`: the same bytes as the node publishes) and written to the bag."""

    def __init__(self, w: BagWriter, ns: str, qos, frame_id: str = 'base_link',
                 contact_frame_id: str = 'tire_contact', stream: SensorStream | None = None,
                 sensor_frames: dict | None = None):
        ts = w.typestore
        self.w, self.ts, self.frame_id, self.stream = w, ts, frame_id, stream
        self.c_force = w.add_connection(ns + FORCE_TOPIC, WRENCH_TYPE, qos)
        self.c_accel = w.add_connection(ns + ACCEL_TOPIC, ACCEL_TYPE, qos)
        self.c_state = w.add_connection(ns + STATE_TOPIC, STATE_TYPE, qos)
        self.state = HeaderLayout(field_types(ts, STATE_TYPE))
        self.force = HeaderDoubles(contact_frame_id, 6)          # force x y z, torque x y z
        self.accel = HeaderDoubles(frame_id, 6)                  # linear x y z, angular x y z
        frames = {'body': 'imu_link', 'hub': 'hub_link', **(sensor_frames or {})}
        self.sensors = []                                        # (connection, Imu template or None: travel)
        for name, var in zip(stream.names if stream else (), stream.variance() if stream else ()):
            if name == 'travel':
                self.sensors.append((w.add_connection(ns + TRAVEL_TOPIC, JOINT_STATE_TYPE, qos), None))
            else:
                self.sensors.append((w.add_connection(ns + SENSOR_TOPICS[name], IMU_TYPE, qos),
                                     accelerometer_imu(frames[name], var)))

    def write(self, res) -> None:
        """The ride blocks and decimated samples of one push (a
        :class:`~ros2_tire_ride.model.integrator.PushResult`), as arrays."""
        for batch in res.batches:
            for i, j in batch.equal_runs():
                stamps, fields = ride_state_rows(batch, i, j)
                self.w.write_many(self.c_state, stamps, self.state.encode_many(stamps, self.frame_id, fields))
        if self.stream is not None:
            for t0_ns, y, names in knot_runs(res.batches):
                stamps, values = self.stream.push_arrays(t0_ns, y, names)
                if stamps.size:
                    self._readings(stamps, values)
        stamps = res.sample_ns
        if stamps.size:
            Y, names = res.sample_y, res.names
            tx, tz, a_s = (Y[:, names.index(n)] for n in ('T_x', 'T_z', 'a_s'))
            self.w.write_many(self.c_force, stamps, self.force.messages(stamps, {0: tx, 2: tz}))
            self.w.write_many(self.c_accel, stamps, self.accel.messages(stamps, {2: a_s}))

    def _readings(self, stamps, values) -> None:
        for j, (conn, imu) in enumerate(self.sensors):
            if imu is not None:
                self.w.write_many(conn, stamps, imu.messages(stamps, {IMU_ACCEL_Z: values[:, j]}))
                continue
            JointState = self.ts.types[JOINT_STATE_TYPE]          # the travel sensor: rosbags' serializer
            Header, Time = self.ts.types['std_msgs/msg/Header'], self.ts.types['builtin_interfaces/msg/Time']
            for t_ns, v in zip(stamps.tolist(), values[:, j].tolist()):
                m = JointState(header=Header(stamp=Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000),
                                             frame_id=self.frame_id), name=['suspension'],
                               position=np.array([v]), velocity=np.zeros(0), effort=np.zeros(0))
                self.w.write(conn, t_ns, bytes(self.ts.serialize_cdr(m, JOINT_STATE_TYPE)))


@dataclass
class SimulationSummary:
    road_bag: str
    out_bag: str
    road_topic: str
    samples: int
    outputs: int
    blocks: int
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
                 distro: str | None = None, frame_id: str = 'base_link', contact_frame_id: str = 'tire_contact',
                 copy_road: bool = False, log=None, sensor_frames: dict | None = None) -> SimulationSummary:
    """Run the hybrid model over the road of ``road_bag``; write the node's outputs to ``out_bag``.

    ``sensor_frames``: frame ids of the accelerometers ({'body': 'imu_link', 'hub': 'hub_link'} by default).
    """
    t_wall = time.perf_counter()
    check_rates(values)
    out_path = Path(out_bag)
    if out_path.exists():
        raise BagError(out_path, 'exists already; choose a new output bag')
    try:
        return _simulate(road_bag, values, out_path, topic, storage, distro, frame_id, contact_frame_id,
                         copy_road, log, t_wall, sensor_frames)
    except BaseException:
        # no half-written output bag is left behind
        import shutil
        shutil.rmtree(out_path, ignore_errors=True)
        raise


def _road_message(layout: HeaderLayout, raw):
    """A RoadProfile read in place (:mod:`ros2_tire_ride.cdr`), or None: rosbags deserializes it (an encoding
    not read in place) or says what is wrong with it."""
    try:
        return layout.decode(raw)
    except ValueError:
        return None


class _Batch:
    """Consecutive road blocks that continue each other, integrated in one call: parts of one or more
    blocks of one length each, (first stamps (K,), elevations (K, n), rates (K, n))."""

    def __init__(self):
        self.parts = []
        self.n = 0

    def continues(self, t0: int, period: float, speed: float, sequence: int, z, zd) -> bool:
        if not self.parts:
            return True
        return (self.n + z.size <= BATCH_SAMPLES and speed == self.speed and period == self.period
                and sequence == self.seq_next and abs(t0 - self.last_t0 - self.last_n * period * 1e9) < 1.0
                and math.isfinite(z.sum() + zd.sum()))      # (a finite sum that overflows only cuts the batch)

    def add(self, t0s, Z, ZD, period: float, speed: float, sequence: int):
        """Blocks that continue each other and the batch (:meth:`continues` of the first; K of them from the
        block of ``sequence`` on)."""
        if not self.parts:
            self.seq0, self.period, self.speed = sequence, period, speed
        self.parts.append((t0s, Z, ZD))
        self.n += Z.size
        self.seq_next = sequence + Z.size
        self.last_t0, self.last_n = int(t0s[-1]), Z.shape[1]

    def push(self, integ):
        if not self.parts:
            return None
        if len(self.parts) == 1 and len(self.parts[0][0]) == 1:
            t0s, Z, ZD = self.parts[0]
            res = integ.push_block(int(t0s[0]), self.period, Z[0], ZD[0], self.speed, self.seq0)
        else:
            # each sample at its own block's stamp plus its index times the period, as one block alone has it
            t_ns = np.concatenate([(t0s[:, None] + np.round(np.arange(Z.shape[1]) * (self.period * 1e9))
                                    .astype(np.int64)).ravel() for t0s, Z, _ in self.parts])
            res = integ.push(t_ns, np.concatenate([Z.ravel() for _, Z, _ in self.parts]),
                             np.concatenate([ZD.ravel() for _, _, ZD in self.parts]), self.speed,
                             period=self.period, sequence=self.seq0)
        self.parts, self.n = [], 0
        return res


class _RoadRun:
    """Road messages of one byte length read at once (:meth:`HeaderLayout.decode_many`), and which of them
    continue each other: the blocks the block-by-block path would only batch are taken as arrays."""

    def __init__(self, layout: HeaderLayout, run):
        self.ok = False
        try:
            b = layout.decode_many([raw for _, raw, _ in run])
        except ValueError:
            return
        if b is None or int(b['sequence'].max()) >= 2**62:
            return
        self.t0, self.Z, self.ZD = b['stamp_ns'], b['elevation'], b['elevation_rate']
        self.period, self.speed, self.seq = b['sample_period'], b['speed'], b['sequence'].astype(np.int64)
        m = self.m = self.Z.shape[1]
        if not m or self.ZD.shape[1] != m or block_fault(1.0, m, m, b['distance'].shape[1]) is not None:
            return
        # a block is good alone: a sample period in range, finite samples and speed
        good = (self.period > 0) & (self.period <= MAX_SAMPLE_PERIOD_S) & np.isfinite(self.speed) & \
            np.isfinite(self.Z).all(axis=1) & np.isfinite(self.ZD).all(axis=1)
        # block i + 1 continues block i: good, the same period and speed, the next sequence and stamp
        nxt = good[1:] & (self.period[1:] == self.period[:-1]) & (self.speed[1:] == self.speed[:-1]) & \
            (np.diff(self.seq) == m) & (np.abs(np.diff(self.t0) - m * self.period[:-1] * 1e9) < 1.0)
        self.good, self.breaks = good, np.flatnonzero(~nxt)
        self.ok = True

    def regular(self, i: int, model_speed: float, tol: float) -> int | None:
        """The end j of the blocks i .. j-1 that continue block i, if block i needs nothing but batching
        (good, at a speed within ``tol`` of the running model's); else None."""
        if not (self.ok and self.good[i] and abs(float(self.speed[i]) - model_speed) <= tol):
            return None
        k = np.searchsorted(self.breaks, i)
        return int(self.breaks[k]) + 1 if k < self.breaks.size else self.t0.size


def _shape_runs(messages, most: int = BATCH_SAMPLES):
    """``(t_ns, raw, type)`` of the road messages in runs of one byte length (at most ``most`` messages)."""
    return runs(((t_ns, raw, typ) for _topic, typ, t_ns, raw in messages),
                lambda run, m: len(m[1]) == len(run[0][1]) and len(run) < most)


def _simulate(road_bag, values, out_path, topic, storage, distro, frame_id, contact_frame_id, copy_road, log,
              t_wall, sensor_frames=None):
    with BagReader(road_bag) as bag:
        name = bag.find_topic(ROAD_TYPE, topic, suffix=ROAD_TOPIC)
        bag.check_decodable(ROAD_TYPE, name)
        n_road = next(t.count for t in bag.topics() if t.name == name)
        if n_road == 0:
            raise BagError(bag.path, f'topic {name} has no messages')
        ns = name[:-len(ROAD_TOPIC)] if name.endswith(ROAD_TOPIC) else '/'
        ts = suite_typestore()
        tol = float(values['model.speed_tolerance'])
        integ = None
        refused = 0
        refused_speed = None
        speeds = []
        n = 0
        t_first = t_last = None
        qos = [default_qos(1000)]
        batch = _Batch()
        refused_first = []                    # malformed blocks before the first good one (samples, sequence)
        road_cdr = HeaderLayout(field_types(ts, ROAD_TYPE))
        with BagWriter(out_path, storage=storage, distro=distro, typestore=ts) as w:
            sensors = simulated_sensors(values)
            outputs = DEFAULT_OUTPUTS + tuple(SENSOR_OUTPUTS[s] for s in sensors
                                              if SENSOR_OUTPUTS[s] not in DEFAULT_OUTPUTS)
            stream = SensorStream(sensors, 1.0 / values['model.integration_rate'], values['sensors.rate'],
                                  noise_from_values(values), values['sensors.seed']) if sensors else None
            out = OutputWriter(w, ns, qos, frame_id, contact_frame_id, stream, sensor_frames)
            c_road = w.add_connection(name, ROAD_TYPE, qos) if copy_road else None

            def flush():
                res = batch.push(integ)
                if res is not None:
                    out.write(res)

            def _one(t_ns, raw, typ):
                """A road message read on its own: any shape, any fault, a speed change (the node's way)."""
                nonlocal integ, refused, refused_speed, n, t_first, t_last
                msg = _road_message(road_cdr, raw) or bag.decode(raw, typ, name)
                t0 = stamp_ns(msg.header.stamp)
                z = np.asarray(msg.elevation, float)
                zd = np.asarray(msg.elevation_rate, float)
                speed = float(msg.speed)
                n += z.size
                if copy_road:
                    w.write(c_road, t_ns, raw)
                fault = block_fault(msg.sample_period, z.size, zd.size, len(msg.distance))
                if fault is not None:
                    flush()                   # as the node: refused whole, its sequence counting, its speed not taken
                    if integ is None:
                        refused_first.append((z.size, msg.sequence, fault))
                    else:
                        integ.refuse_block(z.size, msg.sequence)
                    return
                if integ is None:
                    try:
                        model = HybridModel.from_values(values, speed, outputs=outputs)
                    except ParameterError as exc:
                        raise BagError(bag.path, f'first road block: speed {speed:g} m/s is refused by the '
                                       f'parameters: {exc}') from None
                    integ = RideIntegrator(model, values['model.integration_rate'], values['model.publish_rate'],
                                           values['model.max_gap'])
                    for k, seq, _fault in refused_first:
                        integ.refuse_block(k, seq)
                    speeds.append(speed)
                elif speed == speed and abs(speed - integ.model_speed) > tol and \
                        (refused_speed is None or abs(speed - refused_speed) > tol):
                    try:
                        model = HybridModel.from_values(values, speed, outputs=outputs)
                    except ParameterError as exc:
                        refused_speed = speed
                        if log:
                            log(f'road speed {speed:g} m/s refused: {exc}; keeping the model at '
                                f'{integ.model_speed:g} m/s')
                    else:
                        flush()
                        integ.swap(model)
                        refused_speed = None
                        speeds.append(speed)
                if refused_speed is not None and abs(speed - refused_speed) <= tol:
                    refused += z.size
                if not batch.continues(t0, msg.sample_period, speed, msg.sequence, z, zd):
                    flush()
                batch.add(np.array([t0], np.int64), z[None, :], zd[None, :], msg.sample_period, speed,
                          msg.sequence)
                if z.size:
                    t_first = t0 if t_first is None else t_first
                    t_last = t0 + int(round((z.size - 1) * msg.sample_period * 1e9))

            for run in _shape_runs(bag.messages([name])):
                arrays = _RoadRun(road_cdr, run) if len(run) > 1 else None
                i = 0
                while i < len(run):
                    j = arrays.regular(i, integ.model_speed, tol) \
                        if arrays is not None and integ is not None and refused_speed is None else None
                    if j is None:
                        _one(*run[i])
                        i += 1
                        continue
                    # blocks i .. j-1 of one shape that continue each other: as arrays, batched as one by one
                    period, speed, m = float(arrays.period[i]), float(arrays.speed[i]), arrays.m
                    n += (j - i) * m
                    if copy_road:
                        for t_ns, raw, _ in run[i:j]:
                            w.write(c_road, t_ns, raw)
                    while i < j:
                        seq = int(arrays.seq[i])
                        if not batch.continues(int(arrays.t0[i]), period, speed, seq, arrays.Z[i], arrays.ZD[i]):
                            flush()
                        k = min(j, i + max(1, (BATCH_SAMPLES - batch.n) // m))
                        batch.add(arrays.t0[i:k], arrays.Z[i:k], arrays.ZD[i:k], period, speed, seq)
                        t_first = int(arrays.t0[i]) if t_first is None else t_first
                        t_last = int(arrays.t0[k - 1]) + int(round((m - 1) * period * 1e9))
                        i = k
            if integ is None:
                raise BagError(bag.path, f'topic {name}: every road block is malformed, the first: '
                               f'{refused_first[0][2]}')
            flush()
            outputs = w.counts[out.c_force.id]
            blocks = w.counts[out.c_state.id]
    counters = integ.counters.as_dict()
    return SimulationSummary(str(road_bag), str(out_path), name, n, outputs, blocks, counters['swaps'], refused,
                             counters, ((t_last or 0) - (t_first or 0)) * 1e-9, time.perf_counter() - t_wall, speeds)
