"""road_profile_publisher in its own process: parameters, refusals, block content, the lockstep clock.

Nothing here measures the wall-clock rate (that is bench/bench_pipeline's
job): the real-time tests check what the blocks contain and where their
stamps sit, the simulated-time tests what the clock does when its consumer
is slow, stops or leaves.
"""
import math
import signal
import time

import numpy as np
import pytest
from rosgraph_msgs.msg import Clock

from ros2_tire_ride.model.parameters import load_parameter_file
from ros2_tire_ride.nodes.common import ROAD_TOPIC, STREAM_QOS
from ros2_tire_ride.nodes.lockstep import LOCKSTEP_QOS, LOCKSTEP_TOPIC
from ros2_tire_ride.nodes.road_profile import build_road
from ros2_tire_ride_msgs.msg import LockstepProgress, RoadProfile

from ros_helpers import CONFIG, NodeProcess, Probe, get_parameter, parameter_client, set_parameter

pytestmark = pytest.mark.ros


def stamp(m):
    return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec


@pytest.fixture
def road_node(ros):
    proc = NodeProcess('road_profile_publisher')
    probe = Probe('road_probe')
    msgs = []
    probe.node.create_subscription(RoadProfile, ROAD_TOPIC, msgs.append, STREAM_QOS)
    yield proc, probe, msgs
    probe.destroy()
    assert proc.stopped_cleanly(), proc.output()


def test_parameters_declared_with_descriptors_and_refusals(road_node):
    proc, probe, msgs = road_node
    client = parameter_client(probe, 'road_profile_publisher')
    desc = {d.name: d for d in probe.call(lambda: client.describe_parameters(
        ['speed', 'road.model', 'road.sample_rate', 'publish_clock'])).descriptors}
    assert 'm/s' in desc['speed'].description
    r = desc['speed'].floating_point_range[0]
    assert (r.from_value, r.to_value) == (0.0, 100.0)
    assert 'ISO 8608' in desc['road.model'].description
    assert desc['publish_clock'].read_only
    # out of range: refused through the normal result, old value kept
    res = set_parameter(probe, client, 'speed', -3.0)
    assert not res.successful and 'speed' in res.reason
    res = set_parameter(probe, client, 'road.model', 'Z')
    assert not res.successful and 'road.model' in res.reason and 'allowed' in res.reason
    res = set_parameter(probe, client, 'road.n_min', 50.0)      # above n_max = 10
    assert not res.successful and 'road.n' in res.reason
    assert get_parameter(probe, client, 'speed') == pytest.approx(19.2)
    assert get_parameter(probe, client, 'road.n_min') == pytest.approx(0.01)
    # a good change is taken and shows up in the blocks
    res = set_parameter(probe, client, 'speed', 25.0)
    assert res.successful, res.reason
    n0 = len(msgs)
    assert probe.spin_until(lambda: len(msgs) > n0 + 10 and msgs[-1].speed == 25.0, 20.0)
    assert proc.alive()


def test_blocks_hold_the_road_on_the_sample_grid(road_node):
    proc, probe, msgs = road_node
    assert probe.spin_until(lambda: len(msgs) > 300, 60.0), proc.output()
    m = msgs[5:]
    road = build_road(load_parameter_file(CONFIG))
    x = np.concatenate([k.distance for k in m])
    z, slope = road.evaluate(x)
    np.testing.assert_allclose(np.concatenate([k.elevation for k in m]), z, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.concatenate([k.elevation_rate for k in m]), 19.2 * slope, rtol=1e-12, atol=1e-15)
    # blocks of 5 samples on whole ms of ROS time, each ending at a multiple of publish_period (5 ms),
    # one after the other: sequence = samples sent before, the next block starts one period later
    assert all(len(k.elevation) == 5 and k.sample_period == 1e-3 for k in m)
    t0 = np.array([stamp(k) for k in m], dtype=np.int64)
    assert np.all(t0 % 1_000_000 == 0) and np.all((t0 + 4_000_000) % 5_000_000 == 0)
    seq = np.array([k.sequence for k in m])
    gaps = np.diff(seq)
    assert np.all(gaps % 5 == 0) and np.all(np.diff(t0) == gaps * 1_000_000)       # lost blocks would show here
    assert np.allclose(np.diff(x)[np.diff(x) < 0.05], 19.2e-3, rtol=1e-9)
    assert all(math.isfinite(v) for k in m for v in k.elevation) and m[0].header.frame_id == 'road'


def test_bad_yaml_value_exits_with_the_parameter_name(ros, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(CONFIG.read_text().replace('speed: 19.2', 'speed: -4.0'))
    proc = NodeProcess('road_profile_publisher', params_file=bad)
    proc.proc.wait(30)
    out = proc.output()
    assert proc.proc.returncode == 2, out
    assert 'speed' in out and 'Traceback' not in out


def test_events_and_profile_through_parameters(road_node, tmp_path):
    from ros2_tire_ride.model.road_events import road_from_values
    proc, probe, msgs = road_node
    client = parameter_client(probe, 'road_profile_publisher')
    r = set_parameter(probe, client, 'road.events', 'bump@100:0.05:oops')
    assert not r.successful and 'road.events' in r.reason
    r = set_parameter(probe, client, 'road.profile_csv', str(tmp_path / 'missing.csv'))
    assert not r.successful and 'missing.csv' in r.reason
    from rclpy.parameter import Parameter
    # events ahead of the drive (200 m: 10 s at 19.2 m/s for the change to take, however slow the parameter
    # service), with a marker speed in one atomic set: the blocks at that speed are those built after the
    # change (how many old blocks are still on their way when the reply comes depends on the machine); the
    # marker is fast, so the drive reaches the events soon after
    assert probe.spin_until(lambda: msgs, 60.0), proc.output()
    d = msgs[-1].distance[-1]
    bump, pothole = d + 200.0, d + 215.0
    spec = f'bump@{bump:.3f}:0.05:2.0,pothole@{pothole:.3f}:-0.04:1.0'
    marker = 60.0
    res = probe.call(lambda: client.set_parameters_atomically([Parameter('road.events', value=spec),
                                                               Parameter('speed', value=marker)])).result
    assert res.successful, res.reason
    assert probe.spin_until(lambda: msgs[-1].speed == marker and msgs[-1].distance[-1] > pothole + 2.0, 60.0)
    values = load_parameter_file(CONFIG)
    plain = road_from_values(values)
    values['road.events'] = spec
    road = road_from_values(values)
    m = [k for k in msgs if k.speed == marker]
    x = np.concatenate([k.distance for k in m])
    z = np.concatenate([k.elevation for k in m])
    assert x[0] < bump and x[-1] > pothole + 1.0, (x[0], x[-1], bump)     # both events in what is compared
    np.testing.assert_allclose(z, road.evaluate(x)[0], rtol=0, atol=1e-15)
    assert np.abs(z - plain.evaluate(x)[0]).max() > 0.03                 # which the plain road is not


def test_pacer_deadlines_and_grid_origin():
    """The pacing thread's schedule (no ROS needed): 50 us past each 5 ms multiple, in order;
    grid origins on whole sample periods; blocks end at the multiples."""
    from ros2_tire_ride.nodes.road_profile import SampleGrid, _grid_ceil_ns, _Pacer
    pacer = _Pacer(0.005, 0.00005, burst=None, logger=None)
    T = 1_797_000_000_000_000_000                  # a multiple of 5 ms of wall-clock ns
    seq, t = [], T
    for _ in range(4):
        t = pacer._next_deadline(t)
        seq.append(t - T)
    assert seq == [50_000, 5_050_000, 10_050_000, 15_050_000]
    assert _grid_ceil_ns(T + 1, 1000.0) == T + 1_000_000 and _grid_ceil_ns(T, 1000.0) == T
    assert _grid_ceil_ns(T + 1, 3000.0) == T + 333_333                # 1/3 ms, rounded to the ns
    g = SampleGrid(T + 2_000_000, 1000.0, 5_000_000)
    assert g.next_block() == (0, 4, T + 5_000_000)                    # 2, 3, 4, 5 ms
    g.k = 4
    assert g.next_block() == (4, 9, T + 10_000_000)
    g3 = SampleGrid(T, 3000.0, 5_000_000)                              # 3 kHz: 15 samples per 5 ms
    assert g3.next_block() == (0, 1, T) and g3.stamp_ns(15) == T + 5_000_000


# ---------------------------------------------------------------- the lockstep clock

class FakeConsumer:
    """A lockstep consumer in the test process: reports progress on /lockstep when told."""

    def __init__(self, probe, name='/fake_consumer'):
        self.probe, self.name = probe, name
        self.pub = probe.node.create_publisher(LockstepProgress, LOCKSTEP_TOPIC, LOCKSTEP_QOS)
        self.road, self.clock = [], []
        probe.node.create_subscription(RoadProfile, ROAD_TOPIC, self.road.append, STREAM_QOS)
        probe.node.create_subscription(Clock, '/clock', self.clock.append, 100)

    def report(self, state, t_ns=0, subscribed=(), published=()):
        """One report; ``subscribed``, ``published``: the (topic, endpoints matched) it claims."""
        m = LockstepProgress(node=self.name, state=state)
        m.stamp.sec, m.stamp.nanosec = divmod(int(t_ns), 1_000_000_000)
        m.subscribed, m.publishers_matched = [t for t, _ in subscribed], [n for _, n in subscribed]
        m.published, m.subscribers_matched = [t for t, _ in published], [n for _, n in published]
        self.pub.publish(m)

    def join(self, timeout=30.0, state=LockstepProgress.JOINING, t_ns=0, until=None, **claims):
        """Say JOINING (or RUNNING at ``t_ns``: joined too) again and again, as the real reporter's heartbeat
        does, until the road comes (or ``until()`` holds)."""
        assert self.probe.spin_until(lambda: self.pub.get_subscription_count() > 0, timeout)
        until = until or (lambda: self.road)
        assert self.probe.spin_until(lambda: self.report(state, t_ns, **claims) or until(), timeout)

    def last_ns(self):
        return max((stamp(m) + round((len(m.elevation) - 1) * m.sample_period * 1e9) for m in self.road), default=0)


def clock_node(*params):
    args = ['-p', 'publish_clock:=true', '-p', 'clock_rate:=0.0', '-p', 'lockstep.consumers:=1',
            '-p', 'lockstep.lead:=0.1']
    for p in params:
        args += ['-p', p]
    return NodeProcess('road_profile_publisher', *args)


def test_the_clock_waits_for_its_consumer_and_keeps_the_lead(ros):
    proc = clock_node('lockstep.timeout:=30.0')
    probe = Probe('lockstep_probe')
    fake = FakeConsumer(probe)
    try:
        assert probe.spin_until(lambda: probe.node.count_publishers(ROAD_TOPIC) > 0, 60.0), proc.output()
        assert probe.spin_until(lambda: fake.pub.get_subscription_count() > 0, 30.0)
        probe.spin_for(1.0)
        assert fake.road == [] and fake.clock == []          # no consumer yet: no clock, no road
        fake.join()
        # joined, nothing processed: the road goes up to the lead past the first sample (1.0 s) and stops
        assert probe.spin_until(lambda: fake.last_ns() >= 1_080_000_000, 20.0), (fake.last_ns(), proc.output())
        probe.spin_for(1.0)
        assert 1_080_000_000 <= fake.last_ns() <= 1_100_000_000 and stamp(fake.road[0]) == 1_000_000_000
        # as fast as the consumer goes, never further than 0.1 s ahead of it
        for done in range(1_050_000_000, 2_000_000_000, 50_000_000):
            fake.report(LockstepProgress.RUNNING, done)
            assert probe.spin_until(lambda: fake.last_ns() >= done + 80_000_000, 20.0)
            assert fake.last_ns() <= done + 100_000_000
        # /clock never ahead of the road: each block goes out before the clock reaching it, on another topic,
        # so the road up to the last clock must come (it may arrive after the clock); nor past the lead
        c = fake.clock[-1].clock
        c_ns = c.sec * 10**9 + c.nanosec
        assert c_ns <= done + 100_000_000
        assert probe.spin_until(lambda: fake.last_ns() >= c_ns, 20.0), (c_ns, fake.last_ns())
        seq = [m.sequence for m in fake.road]
        assert seq == sorted(seq) and all(b - a == len(m.elevation) for a, b, m in zip(seq, seq[1:], fake.road))
        # a consumer that leaves is not waited for: the drive runs on
        fake.report(LockstepProgress.LEAVING)
        assert probe.spin_until(lambda: fake.last_ns() >= 4_000_000_000, 30.0), proc.output()
    finally:
        probe.destroy()
        assert proc.stopped_cleanly(signal.SIGTERM), proc.output()       # SIGTERM too (what launch sends last)


def test_the_clock_waits_for_a_consumer_short_of_the_endpoints_it_knows(ros):
    """A consumer that has not discovered some node counts itself matched; the source, which knows every
    consumer, holds the start while a consumer's own matches fall short of its graph on a topic, input or
    output (CI once started a spectral node 11.6 s of stream late).  The source's own endpoints are in its graph
    from the start, so the claims here are short of them whatever the discovery's timing."""
    proc = clock_node('lockstep.timeout:=30.0')
    probe = Probe('lockstep_probe')
    fake = FakeConsumer(probe)
    held = 'lockstep: not starting yet: /fake_consumer has matched 0 of the 1 {} on {} that this source knows'
    try:
        assert probe.spin_until(lambda: probe.node.count_publishers(ROAD_TOPIC) > 0, 60.0), proc.output()
        # the road publisher's own road/profile writer: this consumer claims it has not matched it
        fake.join(60.0, subscribed=[(ROAD_TOPIC, 0)], published=[(LOCKSTEP_TOPIC, 1)],
                  until=lambda: held.format('publishers', ROAD_TOPIC) in proc.output())
        assert fake.road == [], proc.output()
        # ... then that it has, but not its output's reader there (the road publisher's /lockstep subscription)
        fake.join(60.0, subscribed=[(ROAD_TOPIC, 1)], published=[(LOCKSTEP_TOPIC, 0)],
                  until=lambda: held.format('subscribers', LOCKSTEP_TOPIC) in proc.output())
        assert fake.road == [], proc.output()
        # matched as the source sees it: the clock starts at the first sample
        fake.join(60.0, subscribed=[(ROAD_TOPIC, 1)], published=[(LOCKSTEP_TOPIC, 1)])
        assert stamp(fake.road[0]) == 1_000_000_000 and fake.road[0].sequence == 0
    finally:
        probe.destroy()
        assert proc.stopped_cleanly(), proc.output()


def test_a_stalled_consumer_is_left_behind_after_the_timeout(ros):
    proc = clock_node('lockstep.timeout:=1.0', 'end_time:=3.0')
    probe = Probe('lockstep_probe')
    fake = FakeConsumer(probe, '/stuck_node')
    try:
        assert probe.spin_until(lambda: probe.node.count_publishers(ROAD_TOPIC) > 0, 60.0), proc.output()
        t0 = time.monotonic()
        # joined as having processed up to 1.02 s (a report after the first block would race the 1 s
        # timeout, which runs from the clock's start, with the test's own reaction time)
        fake.join(state=LockstepProgress.RUNNING, t_ns=1_020_000_000)
        # it never reports again: after lockstep.timeout the clock goes on without it, to end_time
        assert probe.spin_until(lambda: fake.last_ns() == 3_000_000_000, 30.0), (fake.last_ns(), proc.output())
        assert time.monotonic() - t0 >= 1.0
        assert probe.spin_until(lambda: 'drive ended at 3.000 s' in proc.output(), 10.0), proc.output()
        out = proc.output()
        assert '/stuck_node has not progressed for 1 s (stuck at 1.020 s)' in out, out
    finally:
        probe.destroy()
        assert proc.stopped_cleanly(), proc.output()
