"""ride_observer_node in its own process: estimates equal to the offline ObserverStream, bad input, the live suite.

Under a simulated clock the probe is the source of /clock and of the sensor
readings (those of ``simulate_ride``) and road/profile speed blocks (or
odometry), and waits for the node's lockstep progress: it never sends more
than LEAD of stream ahead of what the node has processed, so nothing is lost
however slow the machine is, and the node holds the readings while a design
for a new speed is built, as the offline stream with ``hold_for_design``
does: the estimates are the offline ones to rounding (1e-9).  The live test
runs the real road publisher (the clock, lockstep), hybrid_model_node (its
simulated body IMU) and the observer; the probe takes the estimates, the
IMU readings and ride/state as a third lockstep consumer.  Every wait is for
a count or a condition; timeouts are failure guards only.
"""
import math
import os
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from ros2_tire_ride.model.estimator import ObserverStream
from ros2_tire_ride.model.observer import TZ_BAND, band_error, reference_truth
from ros2_tire_ride.model.parameters import load_parameter_file
from ros2_tire_ride.model.sensors import noise_from_values, simulate_ride
from ros2_tire_ride.nodes.common import (
    ESTIMATE_TOPIC,
    ESTIMATED_FORCE_TOPIC,
    ESTIMATED_ROAD_TOPIC,
    IMU_TOPIC,
    ODOM_TOPIC,
    ROAD_TOPIC,
    STATE_TOPIC,
    STREAM_QOS,
)
from ros2_tire_ride.nodes.lockstep import LOCKSTEP_QOS, LOCKSTEP_TOPIC
from ros2_tire_ride.nodes.ride_observer import SENSOR_LATENCY_NS
from ros2_tire_ride.topics import ESTIMATE_FIELDS, SENSOR_TOPICS
from ros2_tire_ride_msgs.msg import LockstepProgress, RideEstimate, RideState, RoadProfile

from ros_helpers import CONFIG, NodeProcess, Probe

pytestmark = pytest.mark.ros

SPEED = 19.2
V2 = 25.6
T0 = 3_000_000_000           # first reading, 3 s
P = 5_000_000                # 200 Hz
L = 5                        # observer.lag 25 ms
LEAD_NS = 150_000_000        # the probe sends at most this far ahead of the node's progress
NAME = '/ride_observer_node'
WARMUP = 5.0                 # s: the accelerometer bias settles from its 75 mg prior


def stamp(m):
    return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec


def set_stamp(m, t_ns):
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(t_ns), 1_000_000_000)


@pytest.fixture(scope='module')
def values():
    return load_parameter_file(CONFIG)


@pytest.fixture(scope='module')
def truth(values):
    return simulate_ride(values, SPEED, 12.0, sensors=('body', 'hub'), noise=noise_from_values(values), seed=7)


class Harness:
    """The node under use_sim_time, the probe as its clock and its inputs' source."""

    count = 0

    def __init__(self, *ros_args):
        self.proc = NodeProcess('ride_observer_node', '-p', 'use_sim_time:=true', *ros_args)
        Harness.count += 1
        self.probe = Probe(f'observer_probe_{Harness.count}')
        n = self.probe.node
        self.clock = n.create_publisher(Clock, '/clock', 10)
        self.pubs = {'body': n.create_publisher(Imu, SENSOR_TOPICS['body'], STREAM_QOS),
                     'hub': n.create_publisher(Imu, SENSOR_TOPICS['hub'], STREAM_QOS),
                     'travel': n.create_publisher(JointState, SENSOR_TOPICS['travel'], STREAM_QOS),
                     'road': n.create_publisher(RoadProfile, ROAD_TOPIC, STREAM_QOS),
                     'odom': n.create_publisher(Odometry, ODOM_TOPIC, STREAM_QOS)}
        self.est, self.force, self.road, self.diags, self.progress = [], [], [], [], []
        n.create_subscription(RideEstimate, ESTIMATE_TOPIC, self.est.append, STREAM_QOS)
        n.create_subscription(WrenchStamped, ESTIMATED_FORCE_TOPIC, self.force.append, STREAM_QOS)
        n.create_subscription(RoadProfile, ESTIMATED_ROAD_TOPIC, self.road.append, STREAM_QOS)
        n.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append, 10)
        n.create_subscription(LockstepProgress, LOCKSTEP_TOPIC, self._on_progress, LOCKSTEP_QOS)
        self.joined = False
        self.latest = None           # the node's latest RUNNING progress (ns)
        self._clock_ns = None
        assert self.probe.spin_until(lambda: self.joined and self.diags, 60.0), self.proc.output()

    def _on_progress(self, m):
        if m.node != NAME:
            return
        if m.state == LockstepProgress.JOINING:
            self.joined = True
        elif m.state == LockstepProgress.RUNNING:
            self.latest = m.stamp.sec * 10**9 + m.stamp.nanosec

    def publish(self, ev):
        t, kind, val = ev
        if self._clock_ns is None or t > self._clock_ns:
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(int(t), 1_000_000_000)
            self.clock.publish(c)
            self._clock_ns = t
        if kind in ('body', 'hub'):
            m = Imu()
            m.linear_acceleration.z = float(val)
        elif kind == 'travel':
            m = JointState()
            m.name, m.position = ['suspension'], [float(val)]
        elif kind == 'road':
            m = RoadProfile()
            m.sample_period, m.speed = 1e-3, float(val)
            m.distance = m.elevation = m.elevation_rate = [0.0] * 20
        elif kind == 'badroad':                 # malformed: a sample period NaN, lengths that differ
            m = RoadProfile()
            m.sample_period, m.speed = float('nan'), float(val)
            m.distance = m.elevation = [0.0] * 20
            m.elevation_rate = [0.0] * 7
            set_stamp(m, t)
            self.pubs['road'].publish(m)
            return
        elif kind == 'odom':
            m = Odometry()
            m.twist.twist.linear.x = float(val)
        elif kind == 'offgrid':
            m = Imu()
            m.linear_acceleration.z = float(val[1])
            set_stamp(m, t + 3000)
            self.pubs[val[0]].publish(m)
            return
        else:
            raise ValueError(kind)
        set_stamp(m, t)
        self.pubs[kind].publish(m)

    def drive(self, events, timeout=300.0):
        """Publish ``events`` ((t_ns, kind, value), in order), never more than LEAD_NS ahead of the node's
        progress; an event ('wait', t) waits until the node has processed instant t.  A progress beyond
        these events is an earlier pass's (a bag loop sends stamps from T0 again; the node's heartbeat may
        still repeat the old progress after its restart): the horizon then counts from the first event, so
        one sensor's topic never runs more than LEAD_NS ahead of another's in any pass."""
        deadline = time.monotonic() + timeout
        first, last = events[0][0], max(ev[0] for ev in events)
        i = 0
        while i < len(events):
            assert time.monotonic() < deadline, (i, events[i], self.latest, self.proc.output()[-3000:])
            latest = self.latest
            base = first - 1 if latest is None or latest > last + LEAD_NS else max(latest, first - 1)
            horizon = base + LEAD_NS
            while i < len(events) and events[i][0] <= horizon:
                if events[i][1] == 'wait':
                    if self.processed() < events[i][2]:
                        break
                else:
                    self.publish(events[i])
                i += 1
            self.probe._step(0.005)

    def processed(self) -> int:
        """The newest instant the node has processed: L after its latest estimate (the progress it reports
        runs somewhat ahead of it)."""
        return stamp(self.est[-1]) + L * P if self.est else 0

    def counters(self):
        for arr in reversed(self.diags):
            for st in arr.status:
                if 'sensor input' in st.name:
                    return {kv.key: kv.value for kv in st.values}, st.level
        return {}, None

    def wait_counters(self, want, timeout=30.0):
        def ok():
            c, _ = self.counters()
            return all(c.get(k) == str(v) for k, v in want.items())
        assert self.probe.spin_until(ok, timeout), (want, self.counters(), self.proc.output()[-3000:])

    def close(self):
        self.probe.destroy()
        return self.proc.stopped_cleanly()


def reading_events(Y, sensors, rows=None, speed_kind='road', speeds=((T0, SPEED),)):
    """Readings of rows of Y at T0 + k P (sensor columns in ``sensors`` order) with the speed: road blocks
    every 20 ms (or odometry every 20 ms) from ``speeds`` [(from t_ns, speed)], each before the readings
    of its instant."""
    rows = range(Y.shape[0]) if rows is None else rows
    ev = []
    for k in rows:
        t = T0 + k * P
        if (t - T0) % 20_000_000 == 0:
            v = [s for t0, s in speeds if t0 <= t][-1]
            ev.append((t, speed_kind, v))
        for j, s in enumerate(sensors):
            ev.append((t, s, Y[k, j]))
    return ev


def offline(values, events, **overrides):
    """The offline stream fed the same events in the same order (what the node must give)."""
    v = dict(values)
    v.update(overrides)
    s = ObserverStream(v, hold_for_design=True, auto_build=True, wait_for_speed=True)
    out = []
    for t, kind, val in events:
        if kind == 'road':                          # (the probe's blocks: 20 samples at 1 ms)
            out += s.push_speed(t, val, t + 19_000_000)
        elif kind == 'odom':
            out += s.push_speed(t, val)
        elif kind == 'offgrid':
            out += s.push_reading(val[0], t + 3000, val[1])
        elif kind not in ('wait', 'badroad'):       # a malformed road block: refused, its speed not taken
            out += s.push_reading(kind, t, val)
    return s, out


def assert_estimates_equal(msgs, ref, tol=1e-9):
    assert [stamp(m) for m in msgs] == [e.t_ns for e in ref]
    for field, name in ESTIMATE_FIELDS.items():
        a = np.array([getattr(m, field) for m in msgs])
        b = np.array([e.values[name] for e in ref])
        np.testing.assert_allclose(a, b, rtol=tol, atol=tol * max(1e-300, np.abs(b).max()), err_msg=field)
        a = np.array([getattr(m, field + '_std') for m in msgs])
        b = np.array([e.std[name] for e in ref])
        np.testing.assert_allclose(a, b, rtol=tol, atol=0, err_msg=field + '_std')
    assert [m.speed for m in msgs] == [e.speed for e in ref]
    assert [m.missing for m in msgs] == [e.missing for e in ref]
    assert [m.lag for m in msgs] == pytest.approx([e.lag for e in ref], abs=1e-12)


def test_estimates_equal_the_offline_stream_and_follow_the_truth(ros, values, truth):
    h = Harness('-p', 'road_frame_id:=odom_road')
    try:
        Y = truth.measurements.values[:, [0]]
        N = Y.shape[0] - 1                                  # 12 s of readings
        events = reading_events(Y, ('body',), range(N))
        h.drive(events)
        assert h.probe.spin_until(lambda: len(h.est) >= N - L and len(h.force) >= N - L, 60.0), \
            (len(h.est), h.proc.output()[-3000:])
        h.probe.spin_for(0.3)
        _, ref = offline(values, events)
        assert len(h.est) == N - L and len(ref) == N - L
        assert_estimates_equal(h.est, ref)
        e0 = h.est[0]
        assert e0.header.frame_id == 'base_link' and e0.sensors == 'body' and e0.lag == pytest.approx(0.025)
        assert all(m.speed == SPEED and m.missing == 0 and math.isfinite(m.nis) for m in h.est)
        # the contact force: the low-passed estimates, same stamps
        assert [stamp(f) for f in h.force] == [stamp(m) for m in h.est]
        assert [f.wrench.force.z for f in h.force] == [m.t_z_lp for m in h.est]
        np.testing.assert_allclose([f.wrench.force.x for f in h.force], [e.values['T_x_lp'] for e in ref],
                                   rtol=1e-9, atol=1e-9)
        assert h.force[0].header.frame_id == 'tire_contact'
        # the road: blocks of 10 estimates, sequence counting them, distance from the speed
        assert h.probe.spin_until(lambda: sum(len(b.elevation) for b in h.road) >= (N - L) // 10 * 10, 10.0)
        blocks = h.road
        assert all(len(b.elevation) == 10 and b.sample_period == 0.005 and b.speed == SPEED for b in blocks)
        assert {b.header.frame_id for b in blocks} == {'odom_road'}
        assert [b.sequence for b in blocks] == [10 * i for i in range(len(blocks))]
        n = 10 * len(blocks)
        assert [stamp(b) for b in blocks] == [stamp(m) for m in h.est[:n:10]]
        assert np.concatenate([b.elevation for b in blocks]).tolist() == [m.road_elevation for m in h.est[:n]]
        assert np.concatenate([b.elevation_rate for b in blocks]).tolist() == \
            [m.road_elevation_rate for m in h.est[:n]]
        x = np.concatenate([b.distance for b in blocks])
        assert x[0] == 0.0 and np.allclose(np.diff(x), SPEED * 0.005, rtol=1e-9)
        # against the truth: T_z_lp in 0.5-20 Hz after the bias settled, body IMU only, 25 ms lag
        tz = np.array([m.t_z_lp for m in h.est])
        ref_tz = reference_truth(truth.column('T_z'), truth.h, 200.0)[:tz.size]
        W = int(WARMUP * 200)
        err = band_error(ref_tz[W:], tz[W:], 200.0, TZ_BAND, skip=100)
        print(f'\nT_z_lp 0.5-20 Hz, body IMU, lag 25 ms, {(tz.size - W) / 200:g} s: {err["percent"]:.2f} % of '
              f'{err["rms_truth"]:.1f} N RMS')
        assert err['percent'] < 15.0, err
        h.wait_counters({'received_body': N, 'estimates': N - L, 'instants': N})
        c, level = h.counters()
        assert level == DiagnosticStatus.OK and not any(int(c[k]) for k in ObserverStream.LOSS), c
        out = h.proc.output()
        assert 'ride observer: sensors body' in out and 'observer design: 19.2 m/s' in out, out
        assert 'steady-state std T_z_lp' in out and '65 states' in out, out
    finally:
        assert h.close(), h.proc.output()


def test_speed_change_from_odometry_swaps_at_the_first_instant_at_the_new_speed(ros, values, truth):
    h = Harness('-p', 'observer.speed_source:=odom')
    try:
        Y = truth.measurements.values[:, [0]]
        N = 600
        t_change = T0 + 300 * P
        events = reading_events(Y, ('body',), range(N), 'odom', ((T0, SPEED), (t_change, V2)))
        h.drive(events)
        # (the last instants after the last odometry message wait for the next one, offline as live)
        s, ref = offline(values, events, **{'observer.speed_source': 'odom'})
        assert h.probe.spin_until(lambda: len(h.est) >= len(ref), 60.0), (len(h.est), h.proc.output()[-3000:])
        h.probe.spin_for(0.3)
        assert s.counters['swaps'] == 1
        assert_estimates_equal(h.est, ref)
        speeds = [m.speed for m in h.est]
        first_v2 = speeds.index(V2)
        assert stamp(h.est[first_v2]) == t_change and set(speeds[first_v2:]) == {V2}
        # the instants the fixed lag held at the swap: with the lag they had
        assert [round(m.lag / 0.005) for m in h.est[first_v2 - L:first_v2]] == [4, 3, 2, 1, 0]
        h.wait_counters({'swaps': 1, 'refused_speeds': 0})
        assert 'observer design swapped in: 25.6 m/s' in h.proc.output()
    finally:
        assert h.close(), h.proc.output()


def test_bad_sensor_messages_counted_and_survived(ros, values, truth):
    """body+hub: hub messages lost, a NaN, a stamp off the grid, a late reading, then a bag loop (stamps
    back by 5 s): counted on /diagnostics, the estimates those of the offline stream, the node publishing."""
    h = Harness('-p', 'observer.sensors:=body+hub')
    try:
        Y = truth.measurements.values.copy()
        Y[400, 0] = math.nan
        events = []
        for t, kind, val in reading_events(Y, ('body', 'hub'), range(1000)):
            k = (t - T0) // P
            if kind == 'hub' and 300 <= k < 303:
                continue                                  # lost on the way
            if kind == 'hub' and k == 500:
                events.append((t, 'offgrid', ('hub', val)))     # 3 us off the 5 ms grid
                continue
            events.append((t, kind, val))
            if kind == 'body' and k == 700:
                events.append((t, 'badroad', V2))               # refused whole: no swap to V2
            if kind == 'hub' and k == 620:
                events.append((t, 'wait', T0 + 600 * P))         # once the node has processed instant 600:
                events.append((T0 + 590 * P, 'body', 9.8))       # a reading for an instant gone by
        h.drive(events)
        assert h.probe.spin_until(lambda: h.processed() == T0 + 999 * P, 30.0), h.processed()
        # a bag loop: the readings again from T0, 5 s back (more than model.max_gap)
        again = reading_events(Y, ('body', 'hub'), range(300))
        h.drive(again)
        assert h.probe.spin_until(lambda: len(h.est) >= 1300 - L, 60.0), (len(h.est), h.proc.output()[-3000:])
        h.probe.spin_for(0.3)
        h.wait_counters({'missing': 4, 'dropped_nonfinite': 1, 'dropped_offgrid': 1, 'dropped_late': 1,
                         'resets': 1, 'received_body': 1301, 'received_hub': 1297, 'estimates': 1300 - L})
        assert h.counters()[1] == DiagnosticStatus.WARN
        s, ref = offline(values, events + again, **{'observer.sensors': 'body+hub'})
        assert s.counters['resets'] == 1 and len(ref) == 1300 - L
        assert_estimates_equal(h.est, ref)
        bits = [m.missing for m in h.est]
        assert bits.count(2) == 4 and bits.count(1) == 1
        assert h.est[0].sensors == 'body+hub' and h.proc.alive()
        assert set(m.speed for m in h.est) == {SPEED} and h.counters()[0]['malformed_road_blocks'] == '1'
        out = h.proc.output()
        assert 'sensor input: missing' in out, out
        assert 'road/profile block refused: sample_period nan' in out or 'elevation has 20 samples' in out, out
    finally:
        assert h.close(), h.proc.output()


def test_imu_read_in_place_equals_the_deserialized_message():
    """The node reads the stamp and linear_acceleration.z of a serialized Imu in place: the same numbers as
    rclpy's deserialization, whatever the frame id's length (its padding to the doubles) and values."""
    from rclpy.serialization import deserialize_message, serialize_message

    from ros2_tire_ride.nodes.ride_observer import imu_stamp_and_accel_z
    rng = np.random.default_rng(3)
    for n in range(0, 19):
        m = Imu()
        m.header.frame_id = 'f' * n
        m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(-2**31, 2**31)), int(rng.integers(0, 10**9))
        m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = rng.normal(size=3) * 10
        m.angular_velocity.z = 1.0
        m.linear_acceleration_covariance[8] = 0.5
        raw = serialize_message(m)
        back = deserialize_message(raw, Imu)
        assert imu_stamp_and_accel_z(raw) == (back.header.stamp.sec * 1_000_000_000 + back.header.stamp.nanosec,
                                              back.linear_acceleration.z), n


def _cpu_s(pid):
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def test_live_suite_estimates_the_whole_drive(ros, values, tmp_path):
    """road_profile_publisher (the clock) -> hybrid_model_node (imu/data) -> ride_observer_node, 10 s."""
    end = 11.0
    road = NodeProcess('road_profile_publisher', *[a for p in (
        'publish_clock:=true', 'clock_rate:=0.0', 'lockstep.consumers:=3', f'end_time:={end}',
        'publish_period:=0.02') for a in ('-p', f'road_profile_publisher:{p}')], log_dir=tmp_path)
    hybrid = NodeProcess('hybrid_model_node', '-p', 'use_sim_time:=true', log_dir=tmp_path)
    obs = NodeProcess('ride_observer_node', '-p', 'use_sim_time:=true', log_dir=tmp_path)
    probe = Probe('observer_live_probe')
    est, imu, states, diags = [], [], [], []
    subs = [probe.node.create_subscription(RideEstimate, ESTIMATE_TOPIC, est.append, STREAM_QOS),
            probe.node.create_subscription(Imu, IMU_TOPIC, imu.append, STREAM_QOS),
            probe.node.create_subscription(RideState, STATE_TOPIC, states.append, STREAM_QOS)]
    probe.node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 100)

    def last_reading():
        """The hybrid node's newest sensor instant once it has integrated the whole drive, else None."""
        for arr in reversed(diags):
            for st in arr.status:
                if st.name.endswith(': road input'):
                    kv = {x.key: x.value for x in st.values}
                    if int(kv.get('last_stamp_ns', 0)) >= round(end * 1e9) and 'last_reading_ns' in kv:
                        return int(kv['last_reading_ns'])
                    return None
        return None

    def taken():
        """Progress of the probe: the knots taken; the readings (and estimates) of an instant come some ms
        after its knot (the sensor filter's delay), so they count with the observer's allowance."""
        if not (est and imu and states):
            return 0
        m = states[-1]
        last_knot = stamp(m) + round((len(m.t_z) - 1) * m.sample_period * 1e9)
        return min(last_knot, stamp(imu[-1]) + SENSOR_LATENCY_NS, stamp(est[-1]) + L * P + SENSOR_LATENCY_NS)
    probe.join_lockstep(subs, taken)
    cpu = {}

    def mark():
        t = stamp(est[-1]) if est else 0
        if 'a' not in cpu and t >= 3_000_000_000:
            cpu['a'] = (t, _cpu_s(obs.proc.pid), time.monotonic())
        return False
    try:
        assert probe.spin_until(lambda: mark() or f'drive ended at {end:.3f} s' in road.output(), 300.0), \
            (len(est), road.output()[-2000:], obs.output()[-2000:])
        # the drive's end only says every consumer is within the lead of it: wait for the hybrid node's last
        # reading (its diagnostics, after the whole road) and its estimate, then the short spin finds extras
        assert probe.spin_until(lambda: last_reading() is not None, 30.0), diags[-1:] if diags else None
        r_ns = last_reading()
        assert probe.spin_until(lambda: imu and est and stamp(imu[-1]) == r_ns and stamp(est[-1]) == r_ns - L * P,
                                30.0), (len(est), len(imu), r_ns)
        t_b, cpu_b, wall_b = stamp(est[-1]), _cpu_s(obs.proc.pid), time.monotonic()
        probe.spin_for(0.3)
        # every reading the hybrid node published, on the 5 ms grid from the clock's start; an estimate for
        # each but the last L (the lag)
        t_imu = [stamp(m) for m in imu]
        assert t_imu[0] == 1_000_000_000 and np.all(np.diff(t_imu) == P) and len(imu) >= 1990, t_imu[-3:]
        assert [stamp(m) for m in est] == t_imu[:-L]
        assert all(m.speed == SPEED and m.missing == 0 for m in est)
        # the offline stream on the recorded readings gives the node's estimates
        s = ObserverStream(values, speed=SPEED, hold_for_design=True, auto_build=True)
        ref = []
        for m in imu:
            ref += s.push_reading('body', stamp(m), m.linear_acceleration.z)
        assert_estimates_equal(est, ref)
        # T_z_lp against the truth the hybrid node computed (ride/state, every 2 kHz knot from 1.0 s)
        tz_knots = np.concatenate([m.t_z for m in states])
        assert stamp(states[0]) == 1_000_000_000 and tz_knots.size >= 2 * 10_000
        truth_lp = reference_truth(tz_knots, 5e-4, 200.0)
        tz = np.array([m.t_z_lp for m in est])
        W = int(WARMUP * 200)
        err = band_error(truth_lp[W:tz.size], tz[W:], 200.0, TZ_BAND, skip=100)
        t_a, cpu_a, wall_a = cpu['a']
        sim = (t_b - t_a) * 1e-9
        print(f'\nlive: {len(est)} estimates; T_z_lp 0.5-20 Hz {err["percent"]:.2f} % of {err["rms_truth"]:.1f} N '
              f'RMS; observer CPU {100 * (cpu_b - cpu_a) / sim:.1f} % of a core per simulated second '
              f'({sim:.2f} s simulated in {wall_b - wall_a:.2f} s wall)')
        assert err['percent'] < 15.0, err
        # nobody held the clock's source up to its timeout (the drive's end included)
        assert 'has not progressed' not in road.output() and 'joined (3 of 3' in road.output(), road.output()
    finally:
        probe.destroy()
        ok = [p.stopped_cleanly() for p in (obs, hybrid, road)]
        assert all(ok), (ok, obs.output()[-3000:])
