"""hybrid_model_node in its own process: outputs vs the offline integrator, refusals, bad input, lockstep.

The probe sends RoadProfile blocks as fast as it likes: the node's reliable
keep-last-1000 subscription holds far more than any test sends before it
waits, so nothing here depends on the node keeping up with wall time; every
wait is for a count the node publishes, with a generous timeout.
"""
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import AccelStamped, WrenchStamped

from ros2_tire_ride.model.hybrid import HybridModel
from ros2_tire_ride.model.integrator import RideIntegrator
from ros2_tire_ride.model.parameters import load_parameter_file
from ros2_tire_ride.model.road import road_psd_from_model, sample_at_speed, synthesize_road
from ros2_tire_ride.nodes.common import ACCEL_TOPIC, FORCE_TOPIC, ROAD_TOPIC, STATE_TOPIC, STREAM_QOS
from ros2_tire_ride.nodes.lockstep import LOCKSTEP_QOS, LOCKSTEP_TOPIC
from ros2_tire_ride_msgs.msg import LockstepProgress, RideState, RoadProfile

from ros_helpers import CONFIG, NodeProcess, Probe, parameter_client, set_parameter

pytestmark = pytest.mark.ros

SPEED = 19.2
T0_NS = 5_000_000_000        # first road stamp, 5 s
MS = 1_000_000
BLOCK = 5


@pytest.fixture(scope='module')
def road():
    r = synthesize_road(road_psd_from_model('thesis'), 2000.0, 0.02, 7, 0.01, 10.0)
    return sample_at_speed(r, SPEED, np.arange(6000) * 1e-3)


def block(k0, z, zd, speed=SPEED, t_ns=None, n=BLOCK, seq=None):
    m = RoadProfile()
    ns = T0_NS + k0 * MS if t_ns is None else t_ns
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    m.sample_period, m.sequence, m.speed = 1e-3, k0 if seq is None else seq, speed
    m.elevation, m.elevation_rate = np.asarray(z[k0:k0 + n], float), np.asarray(zd[k0:k0 + n], float)
    m.distance = np.arange(k0, k0 + n) * 1e-3 * speed
    return m


class Harness:
    def __init__(self, *ros_args, streams=()):
        """``streams``: more (type, topic, list) to take, subscribed before /diagnostics like the outputs."""
        self.proc = NodeProcess('hybrid_model_node', *ros_args)
        self.probe = Probe('hybrid_probe')
        n = self.probe.node
        self.pub = n.create_publisher(RoadProfile, ROAD_TOPIC, STREAM_QOS)
        self.states, self.forces, self.accels, self.diags, self.progress = [], [], [], [], []
        n.create_subscription(RideState, STATE_TOPIC, self.states.append, STREAM_QOS)
        n.create_subscription(WrenchStamped, FORCE_TOPIC, self.forces.append, STREAM_QOS)
        n.create_subscription(AccelStamped, ACCEL_TOPIC, self.accels.append, STREAM_QOS)
        for cls, topic, into in streams:
            n.create_subscription(cls, topic, into.append, STREAM_QOS)
        # the readers above are announced before this one: once the node's diagnostics reach us, it has
        # matched them too (discovery announces a participant's endpoints in order), so nothing it
        # publishes after that is lost to matching
        n.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append, 10)
        n.create_subscription(LockstepProgress, LOCKSTEP_TOPIC, self.progress.append, LOCKSTEP_QOS)
        # the node spins once its diagnostics arrive (its subscription then takes what we send)
        assert self.probe.spin_until(lambda: self.pub.get_subscription_count() > 0 and self.diags, 60.0), \
            self.proc.output()

    def send(self, k0, z, zd, **kw):
        self.pub.publish(block(k0, z, zd, **kw))

    def counters(self):
        for arr in reversed(self.diags):
            for st in arr.status:
                if 'road input' in st.name:
                    return {kv.key: kv.value for kv in st.values}
        return {}

    def wait_states(self, timeout=30.0):
        """Every ride/state block the node counted (``blocks``: final once all the input is counted, as the
        diagnostics come after the blocks they count; the blocks themselves travel on their own topic)."""
        n = int(self.counters()['blocks'])
        assert self.probe.spin_until(lambda: len(self.states) >= n, timeout), (len(self.states), n)
        self.probe.spin_for(0.2)
        assert len(self.states) == n

    def level(self):
        for arr in reversed(self.diags):
            for st in arr.status:
                if 'road input' in st.name:
                    return st.level
        return None

    def wait_counter(self, key, value, timeout=30.0):
        assert self.probe.spin_until(lambda: self.counters().get(key) == str(value), timeout), \
            (key, value, self.counters(), self.proc.output())

    def close(self):
        self.probe.destroy()
        return self.proc.stop()


@pytest.fixture
def harness(ros):
    h = Harness()
    yield h
    h.probe.destroy()
    assert h.proc.stopped_cleanly(), h.proc.output()


def offline(values, z, zd, n, speed=SPEED):
    integ = RideIntegrator(HybridModel.from_values(values, speed), values['model.integration_rate'],
                           values['model.publish_rate'], values['model.max_gap'])
    blocks, samples = [], []
    for k0 in range(0, n, BLOCK):
        res = integ.push_block(T0_NS + k0 * MS, 1e-3, z[k0:k0 + BLOCK], zd[k0:k0 + BLOCK], speed, k0)
        blocks += res.blocks
        samples += res.samples
    return blocks, samples


def test_outputs_equal_the_offline_integrator(harness, road):
    z, zd = road
    n = 2000
    for k0 in range(0, n, BLOCK):
        harness.send(k0, z, zd)
    values = load_parameter_file(CONFIG)
    ref_blocks, ref_samples = offline(values, z, zd, n)
    # 1.999 s of road: knots 0..3998 at 2 kHz in blocks of one output period (the first: the lone start knot)
    assert len(ref_blocks) == 400
    harness.wait_counter('samples', n)
    # every stream asserted below is waited for: the three are published in turn, and on a loaded machine the
    # last can still be on its way when the first two are in (CI on 5d77b4a: accels 124 short)
    assert harness.probe.spin_until(lambda: len(harness.states) >= 400 and len(harness.forces) >= len(ref_samples)
                                    and len(harness.accels) >= len(ref_samples), 30.0), \
        (len(harness.states), len(harness.forces), len(harness.accels))
    harness.probe.spin_for(0.2)
    got = harness.states
    assert len(got) == 400
    assert [(s.header.stamp.sec * 10**9 + s.header.stamp.nanosec, s.sequence) for s in got] == \
        [(b.t0_ns, b.sequence) for b in ref_blocks]
    fields = {'t_z': 'T_z', 't_x': 'T_x', 'z_s': 'Z_s', 'a_s': 'a_s', 'hub_height': 'hub',
              'tire_deflection': 'Z_u', 'x_u': 'X_u', 'z_s_rate': 'Z_s_rate'}
    for field, name in fields.items():
        a = np.concatenate([np.asarray(getattr(s, field)) for s in got])
        b = np.concatenate([blk.column(name) for blk in ref_blocks])
        np.testing.assert_array_equal(a, b, err_msg=field)            # same code, same blocks, same floats
    np.testing.assert_array_equal(np.concatenate([s.road_elevation for s in got]),
                                  np.concatenate([b.u for b in ref_blocks]))
    assert all(s.sample_period == 5e-4 and s.speed == SPEED and s.road_speed == SPEED for s in got)
    assert got[0].omega_bar == pytest.approx(SPEED / 0.32) and got[0].header.frame_id == 'base_link'
    # the anti-aliased single samples: stamps 26 ms (the filter's delay) before the 5 ms grid, the
    # integrator's values
    f_ns = [f.header.stamp.sec * 10**9 + f.header.stamp.nanosec for f in harness.forces]
    assert f_ns == [s.t_ns for s in ref_samples] and all((t + 26 * MS) % (5 * MS) == 0 for t in f_ns)
    assert [f.wrench.force.z for f in harness.forces] == [s['T_z'] for s in ref_samples]
    assert [f.wrench.force.x for f in harness.forces] == [s['T_x'] for s in ref_samples]
    assert [a.accel.linear.z for a in harness.accels] == [s['a_s'] for s in ref_samples]
    assert harness.forces[0].header.frame_id == 'tire_contact'
    assert harness.level() == DiagnosticStatus.OK


def test_bad_input_counted_and_survived(harness, road):
    z, zd = road
    for k0 in range(0, 300, BLOCK):
        harness.send(k0, z, zd)
    zz = z.copy()
    zz[301] = math.nan
    zzd = zd.copy()
    zzd[303] = math.inf
    harness.send(300, zz, zzd)                                        # two non-finite samples
    harness.send(100, z, zd, seq=305)                                 # a block going back 0.2 s
    for k0 in range(305, 1500, BLOCK):
        harness.send(k0, z, zd)
    harness.wait_counter('dropped_nonfinite', 2)
    harness.wait_counter('dropped_backwards', 5)
    c = harness.counters()
    assert c['gaps'] == '2' and c['lost'] == '0' and c['resets'] == '0'
    # a bag loop: time jumps back by 1.5 s, more than model.max_gap = 1 s -> a clean restart
    for k0 in range(0, 300, BLOCK):
        harness.send(k0, z, zd, seq=1500 + k0)
    harness.wait_counter('resets', 1)
    harness.wait_counter('messages', 361)                             # every block sent is counted
    harness.wait_states()
    assert harness.proc.alive() and harness.level() == DiagnosticStatus.WARN
    vals = np.concatenate([s.t_z for s in harness.states])
    assert np.all(np.isfinite(vals)) and len(harness.states) > 150


def test_lost_blocks_counted_from_the_sequence(harness, road):
    z, zd = road
    for k0 in range(0, 500, BLOCK):
        if k0 not in (200, 205, 210):                                # three blocks lost on the way
            harness.send(k0, z, zd)
    harness.wait_counter('samples', 485)
    c = harness.counters()
    assert c['lost'] == '15' and c['gaps'] == '1' and int(c['bridged']) == 32
    assert harness.level() == DiagnosticStatus.WARN
    harness.wait_states()
    bridged = sum(s.bridged for s in harness.states)
    assert bridged == 32


def test_parameter_refusals_keep_the_model(harness, road):
    client = parameter_client(harness.probe, 'hybrid_model_node')
    r = set_parameter(harness.probe, client, 'vehicle.k', -5.0)
    assert not r.successful and 'vehicle.k' in r.reason
    # a tire so soft that the running speed (60 rad/s) is above its critical speed sqrt(E/rho)/a
    r = set_parameter(harness.probe, client, 'tire.E', 1.2e5)
    assert not r.successful and 'critical speed' in r.reason, r.reason
    r = set_parameter(harness.probe, client, 'model.integration_rate', 1000.0)
    assert not r.successful                                            # read-only
    r = set_parameter(harness.probe, client, 'speed', 30.0)            # the model follows the road's speed:
    assert not r.successful and 'read-only' in r.reason, r.reason     # taken, it had no effect
    r = set_parameter(harness.probe, client, 'vehicle.k', 30000.0)
    assert r.successful, r.reason
    z, zd = road
    for k0 in range(0, 1500, BLOCK):
        harness.send(k0, z, zd)
    harness.wait_counter('swaps', 1)
    assert harness.proc.alive()


def test_a_refused_road_speed_keeps_the_last_valid_one_and_says_so(harness, road):
    z, zd = road
    for k0 in range(0, 400, BLOCK):
        harness.send(k0, z, zd, speed=SPEED if k0 < 200 else 900.0)   # 900 m/s: above the critical speed
    harness.wait_counter('samples', 400)
    assert harness.probe.spin_until(lambda: len(harness.states) >= 79, 20.0)
    late = [s for s in harness.states if s.header.stamp.sec * 10**9 + s.header.stamp.nanosec > T0_NS + 250 * MS]
    assert late and all(s.speed == SPEED and s.road_speed == 900.0 for s in late)
    assert np.all(np.isfinite(np.concatenate([s.t_z for s in late])))
    out = harness.proc.output()
    assert out.count('road speed 900 m/s refused') == 1, out                 # decided once, not per sample
    c = harness.counters()
    assert c['refused_road_speed'] == '900' and c['swaps'] == '0'


def test_simulated_time_swaps_exactly_at_the_new_speed_and_reports_progress(ros, road):
    """Under use_sim_time the block with a new speed waits for its model: the swap instant is that
    block, as in the offline bag simulate, and the node reports its progress on /lockstep."""
    h = Harness('-p', 'use_sim_time:=true')
    try:
        assert h.probe.spin_until(lambda: any(p.state == LockstepProgress.JOINING for p in h.progress), 30.0), \
            ([p.state for p in h.progress], h.proc.output())
        assert h.progress[0].node == '/hybrid_model_node'
        z, zd = road
        v2 = 25.6
        for k0 in range(0, 1000, BLOCK):
            h.send(k0, z, zd, speed=SPEED if k0 < 500 else v2)
        h.wait_counter('swaps', 1)
        h.wait_counter('samples', 1000)
        assert h.probe.spin_until(lambda: len(h.states) >= 200, 20.0)
        # the swap sits at the block with the new speed, in the ride block (495, 500] ms whose last knots
        # it produced; an offline integrator swapping there gives the same knots
        switch = [s for s in h.states if s.speed == v2][0]
        assert switch.header.stamp.sec * 10**9 + switch.header.stamp.nanosec == T0_NS + 495 * MS + 500_000
        values = load_parameter_file(CONFIG)
        integ = RideIntegrator(HybridModel.from_values(values, SPEED), 2000.0, 200.0, values['model.max_gap'])
        ref = []
        for k0 in range(0, 1000, BLOCK):
            if k0 == 500:
                integ.swap(HybridModel.from_values(values, v2))
            ref += integ.push_block(T0_NS + k0 * MS, 1e-3, z[k0:k0 + BLOCK], zd[k0:k0 + BLOCK],
                                    SPEED if k0 < 500 else v2, k0).blocks
        got = np.concatenate([s.t_z for s in h.states[:len(ref)]])
        want = np.concatenate([b.column('T_z') for b in ref])
        assert got.size == want.size and np.max(np.abs(got - want)) <= 1e-12 * np.abs(want).max()
        def last_running():
            r = [p.stamp.sec * 10**9 + p.stamp.nanosec for p in h.progress if p.state == LockstepProgress.RUNNING]
            return r
        # progress reports (every 40 ms of stream), in order, up to the last block
        assert h.probe.spin_until(lambda: last_running() and last_running()[-1] >= T0_NS + 980 * MS, 10.0), \
            last_running()[-3:]
        assert last_running() == sorted(last_running())
        rc = h.proc.stop()
        assert h.probe.spin_until(lambda: h.progress[-1].state == LockstepProgress.LEAVING, 10.0)   # says it left
        assert rc == 0, h.proc.output()
    finally:
        h.close()


def test_simulated_sensors_are_the_sensor_model_on_the_integrated_ride(ros, road):
    """imu/data, hub/imu and suspension/travel equal model/sensors.SensorStream fed the offline
    integrator's blocks with the same seed (same code: bit for bit); their noise, taken against the
    same stream with the noise switched off, has the standard deviation the messages' covariance states
    (400 readings: the sample std within 3 of its own standard errors, 1/sqrt(2N) = 3.5 %)."""
    from dataclasses import replace

    from sensor_msgs.msg import Imu, JointState

    from ros2_tire_ride.model.modal import DEFAULT_OUTPUTS
    from ros2_tire_ride.model.sensors import G0, SensorStream, noise_from_values
    from ros2_tire_ride.nodes.common import HUB_IMU_TOPIC, IMU_TOPIC, TRAVEL_TOPIC
    got = {'body': [], 'hub': [], 'travel': []}
    h = Harness('-p', 'sensors.hub:=true', '-p', 'sensors.travel:=true', '-p', 'sensors.seed:=11',
                streams=[(Imu, IMU_TOPIC, got['body']), (Imu, HUB_IMU_TOPIC, got['hub']),
                         (JointState, TRAVEL_TOPIC, got['travel'])])
    z, zd = road
    n = 2000
    for k0 in range(0, n, BLOCK):
        h.send(k0, z, zd)
    values = load_parameter_file(CONFIG)
    outputs = DEFAULT_OUTPUTS + ('hub_acc', 'travel')
    integ = RideIntegrator(HybridModel.from_values(values, SPEED, outputs=outputs), values['model.integration_rate'],
                           values['model.publish_rate'], values['model.max_gap'])
    noise = noise_from_values(values)
    quiet = {k: replace(v, density=0.0, lsb=0.0, sample_sigma=0.0, bias_sigma=0.0, bias_rw=0.0)
             for k, v in noise.items()}
    streams = [SensorStream(('body', 'hub', 'travel'), 5e-4, values['sensors.rate'], nz, seed)
               for nz, seed in ((noise, 11), (quiet, 0))]
    want, clean = [], []
    for k0 in range(0, n, BLOCK):
        for b in integ.push_block(T0_NS + k0 * MS, 1e-3, z[k0:k0 + BLOCK], zd[k0:k0 + BLOCK], SPEED, k0).blocks:
            want += streams[0].push(b.t0_ns, b.y, b.names)
            clean += streams[1].push(b.t0_ns, b.y, b.names)
    assert len(want) > 380
    assert h.probe.spin_until(lambda: min(len(v) for v in got.values()) >= len(want), 30.0), \
        ({k: len(v) for k, v in got.items()}, len(want), h.proc.output())
    h.probe.spin_for(0.2)
    stamp_ns = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got['body']]
    assert stamp_ns == [t for t, _ in want] and all(t % 5_000_000 == 0 for t in stamp_ns)
    body = np.array([m.linear_acceleration.z for m in got['body']])
    hub = np.array([m.linear_acceleration.z for m in got['hub']])
    travel = np.array([m.position[0] for m in got['travel']])
    np.testing.assert_array_equal(np.column_stack([body, hub, travel]), np.array([v for _, v in want]))
    assert got['body'][0].header.frame_id == 'imu_link' and got['hub'][0].header.frame_id == 'hub_link'
    assert got['body'][0].orientation_covariance[0] == -1.0 and got['travel'][0].name == ['suspension']
    # the noise: readings minus the noise-free sensor, minus gravity and the (slowly walking) bias
    res = np.column_stack([body, hub, travel]) - np.array([v for _, v in clean]) - [G0, G0, 0.0]
    res -= res.mean(axis=0)
    stated = np.sqrt([got['body'][0].linear_acceleration_covariance[8], got['hub'][0].linear_acceleration_covariance[8],
                      noise['travel'].sample_sigma ** 2])
    se = 1.0 / math.sqrt(2 * res.shape[0])
    assert np.all(np.abs(res.std(axis=0) / stated - 1) < 3 * se + 0.02), (res.std(axis=0), stated)
    h.probe.destroy()
    assert h.proc.stopped_cleanly(), h.proc.output()
