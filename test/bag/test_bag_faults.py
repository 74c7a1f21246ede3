"""Recordings stopped by SIGINT / SIGTERM: every message received before the signal is in a readable bag.

One publisher process sends /road/profile and /ride/state at 1 kHz with a
sequence number (distance = k, t_z = k): a burst of 1500 each, a pause,
then a steady stream.  Four recorders listen (mcap and sqlite3, one with
--distro humble, one splitting every 30 kB), with queues deeper than all
that is sent (a recorder behind on a slow machine is behind, not lossy):

* stopped during the pause (SIGINT / SIGTERM), once their files hold the
  whole burst (so the test does not depend on how fast they write): the
  bag holds exactly what was sent, 1500 + 1500; the stream resumes only
  after they have exited;
* stopped mid-stream: the bag holds an unbroken prefix 0..m-1 of each
  topic, at least the burst (acknowledged by every recorder before the
  pause), and exactly what the recorder reports it received: nothing it
  took from the middleware is lost (how far it had got when the signal
  came depends on the machine's speed, so that is not asserted).

The counts come from the publisher (what it sent) and from the bag (what
rosbags, the mcap library and sqlite3 find in it).
"""
import signal
import sqlite3
import subprocess
import time

import pytest
import yaml

from ros2_tire_ride.bag.errors import BagError
from ros2_tire_ride.bag.reader import BagReader, verify_bag
from ros2_tire_ride.bag.reindex import scan_mcap

from bag_support import PY, ROOT, Proc, ride_bag_cmd

pytestmark = pytest.mark.ros

N_BURST = 1500
ALL_S = 10               # s: the recorder of all topics stops by itself (--duration), well after the burst
DEPTH = 20000            # every queue on the way holds more than the test sends (about 5000 per topic)
PUBLISHER = r'''
import sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from ros2_tire_ride_msgs.msg import RideState, RoadProfile
import os
need, burst, go, resume, DEPTH = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4], int(sys.argv[5])
rclpy.init()
node = rclpy.create_node('fault_publisher')
qos = QoSProfile(depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
pr, ps = node.create_publisher(RoadProfile, 'road/profile', qos), node.create_publisher(RideState, 'ride/state', qos)
t_end = time.monotonic() + 60
while (min(pr.get_subscription_count(), ps.get_subscription_count()) < need or not os.path.exists(go)) \
        and time.monotonic() < t_end:
    time.sleep(0.02)
print('GO', flush=True)
time.sleep(0.2)
r, s = RoadProfile(), RideState()
k = 0
def send():
    global k
    ns = 1_000_000_000 + k * 1_000_000
    r.header.stamp.sec, r.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    s.header.stamp = r.header.stamp
    r.sequence = k
    r.distance = r.elevation = r.elevation_rate = [float(k)]
    s.sequence = k
    for f in ('road_elevation', 'z_s', 'z_s_rate', 'hub_height', 'tire_deflection', 'x_u', 't_z', 't_x', 'a_s'):
        setattr(s, f, [float(k)])
    pr.publish(r)
    ps.publish(s)
    k += 1
t0 = time.monotonic()
while k < burst:
    time.sleep(max(0.0, t0 + k / 1000.0 - time.monotonic()))
    send()
acked = [p.wait_for_all_acked(rclpy.duration.Duration(seconds=5)) for p in (pr, ps)]
print(f'PAUSE {k} {time.monotonic():.6f} acked {acked}', flush=True)
t_end = time.monotonic() + 300
while not os.path.exists(resume) and time.monotonic() < t_end:
    time.sleep(0.02)
print(f'RESUME {time.monotonic():.6f}', flush=True)
t0, j = time.monotonic(), 0
try:
    while True:
        time.sleep(max(0.0, t0 + j / 1000.0 - time.monotonic()))
        send()
        j += 1
        if k % 20 == 0:
            print(f'SENT {k} {time.monotonic():.6f}', flush=True)   # k messages sent by then
except KeyboardInterrupt:
    pass
'''

RECORDERS = {
    'int_pause': (signal.SIGINT, 'pause', ['-s', 'mcap']),
    'term_pause': (signal.SIGTERM, 'pause', ['-s', 'sqlite3', '--distro', 'humble']),
    'int_stream': (signal.SIGINT, 'stream', ['-s', 'mcap', '-b', '30000']),
    'term_stream': (signal.SIGTERM, 'stream', ['-s', 'sqlite3']),
}


def _sent_before(lines, t):
    """Messages per topic the publisher had sent by monotonic time ``t`` (a lower bound)."""
    best = 0
    for line in lines:
        parts = line.split()
        if parts and parts[0] in ('SENT', 'PAUSE') and float(parts[2]) <= t:
            best = max(best, int(parts[1]))
    return best


def _on_disk(bag_dir):
    """Messages a recorder's (single, unsplit) storage file holds so far, read-only while it writes."""
    mcap, db = bag_dir / f'{bag_dir.name}_0.mcap', bag_dir / f'{bag_dir.name}_0.db3'
    try:
        if mcap.exists():
            return scan_mcap(mcap)['message_count']
        if db.exists():
            con = sqlite3.connect(f'file:{db}?mode=ro', uri=True, timeout=1.0)
            try:
                return con.execute('SELECT COUNT(*) FROM messages').fetchone()[0]
            finally:
                con.close()
    except (sqlite3.Error, BagError, OSError):
        pass
    return 0


def _wait(cond, timeout):
    """Poll ``cond`` until true; ``timeout`` (s) only bounds a hang."""
    t_end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > t_end:
            return False
        time.sleep(0.05)
    return True


@pytest.fixture(scope='module')
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp('faults')
    recs, pub = {}, None
    signalled = {}
    depth = ('--qos-depth', str(DEPTH))
    try:
        for name, (_sig, _when, extra) in RECORDERS.items():
            recs[name] = Proc(ride_bag_cmd('record', '-o', d / name, *extra, *depth, 'road/profile', 'ride/state'),
                              d / f'{name}.log')
        for p in recs.values():
            assert p.wait_for('recording to', 30), p.output()
        # one more: every topic that has a publisher, stopping by itself
        recs['all'] = Proc(ride_bag_cmd('record', '-o', d / 'all', '-a', *depth, '--duration', str(ALL_S)),
                           d / 'all.log')
        go, resume = d / 'go', d / 'resume'
        pub = Proc([PY, '-c', PUBLISHER, str(len(RECORDERS)), str(N_BURST), go, resume, str(DEPTH)],
                   d / 'publisher.log')
        # the burst starts once every recorder reports both streams matched (its own log)
        for name in recs:
            for topic in ('/road/profile', '/ride/state'):
                assert recs[name].wait_for(f'{topic}: 1 publisher(s) matched', 60), recs[name].output()
        go.write_text('go')
        assert pub.wait_for('PAUSE', 120), pub.output()
        for name, (sig, when, _) in RECORDERS.items():
            if when == 'pause':
                assert _wait(lambda: _on_disk(d / name) == 2 * N_BURST, 120), (name, _on_disk(d / name))
                signalled[name] = time.monotonic()
                recs[name].send(sig)
        for name, (_sig, when, _) in RECORDERS.items():
            if when == 'pause':
                recs[name].wait(60)
        resume.write_text('resume')
        assert pub.wait_for('RESUME', 30), pub.output()
        time.sleep(1.0)          # some of the stream (how much arrives by the signal is not asserted)
        for name, (sig, when, _) in RECORDERS.items():
            if when == 'stream':
                signalled[name] = time.monotonic()
                recs[name].send(sig)
        rcs = {name: p.wait(60) for name, p in recs.items()}
        pub_out = pub.output()
    finally:
        for p in recs.values():
            p.stop(signal.SIGKILL, 1)
        if pub is not None:
            pub.stop(signal.SIGINT, 5)
    return d, rcs, signalled, pub_out.splitlines(), {n: p.output() for n, p in recs.items()}


def _sequences(bag):
    with BagReader(bag) as b:
        road = [int(m.distance[0]) for _, m in b.read('/road/profile')]
        state = [int(m.t_z[0]) for _, m in b.read('/ride/state')]
    return road, state


@pytest.mark.parametrize('name', [n for n, v in RECORDERS.items() if v[1] == 'pause'])
def test_signal_while_idle_keeps_everything(recordings, name):
    d, rcs, signalled, pub_lines, logs = recordings
    assert rcs[name] == 0, logs[name]
    sig = RECORDERS[name][0]
    assert f'signal {signal.Signals(sig).name}' in logs[name]
    sent = int(next(x for x in pub_lines if x.startswith('PAUSE')).split()[1])
    assert sent == N_BURST
    road, state = _sequences(d / name)
    assert road == list(range(sent)) and state == list(range(sent))      # all of it, in order
    assert verify_bag(d / name) == {'/road/profile': sent, '/ride/state': sent}


def test_signal_mid_stream_keeps_an_unbroken_prefix(recordings, capsys):
    d, rcs, signalled, pub_lines, logs = recordings
    for name in ('int_stream', 'term_stream'):
        assert rcs[name] == 0, logs[name]
        road, state = _sequences(d / name)
        said = logs[name].split('messages in ')[1].split('(')[1].split(')')[0]      # 'topic: n, topic: n'
        reported = {t.strip(): int(n) for t, n in (x.split(':') for x in said.split(','))}
        with capsys.disabled():
            print(f'\n{name}: sent by the signal >= {_sent_before(pub_lines, signalled[name])} per topic; '
                  f'in the bag {len(road)} + {len(state)}, no hole; the recorder reported {reported}')
        assert reported == {'/road/profile': len(road), '/ride/state': len(state)}
        for seq in (road, state):
            assert seq == list(range(len(seq))), name                         # no hole, no reordering
            assert len(seq) >= N_BURST, (name, len(seq))


def test_record_all_topics_with_a_duration_limit(recordings):
    d, rcs, signalled, pub_lines, logs = recordings
    assert rcs['all'] == 0 and f'duration {ALL_S} s reached' in logs['all'], logs['all']
    with BagReader(d / 'all') as b:
        names = set(b.topic_names())
    assert {'/road/profile', '/ride/state'} <= names
    road, state = _sequences(d / 'all')
    # subscribed once discovery showed the topic: an unbroken run from there on
    assert len(road) > 100 and road == list(range(road[0], road[0] + len(road)))


def test_independent_readers_confirm_the_signalled_bags(recordings):
    from mcap.reader import make_reader
    d, *_ = recordings
    # mcap: finished files with a summary; the split one has several files, all listed
    meta = yaml.safe_load((d / 'int_stream' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    files = meta['relative_file_paths']
    assert len(files) >= 3 and meta['version'] == 9
    total = 0
    for f in files:
        with open(d / 'int_stream' / f, 'rb') as fh:
            s = make_reader(fh).get_summary()
            total += s.statistics.message_count
            assert {sc.name for sc in s.schemas.values()} == {'ros2_tire_ride_msgs/msg/RoadProfile',
                                                             'ros2_tire_ride_msgs/msg/RideState'}
    assert total == meta['message_count'] == sum(len(x) for x in _sequences(d / 'int_stream'))
    # sqlite3, Humble mode: metadata version 8, definitions in the database, counts
    meta = yaml.safe_load((d / 'term_pause' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 8 and meta['ros_distro'] == 'humble'
    assert isinstance(meta['topics_with_message_count'][0]['topic_metadata']['offered_qos_profiles'], str)
    db = sqlite3.connect(d / 'term_pause' / meta['relative_file_paths'][0])
    counts = dict(db.execute('SELECT topics.name, COUNT(*) FROM messages JOIN topics ON topics.id = topic_id '
                             'GROUP BY topics.name'))
    defs = {t for (t,) in db.execute('SELECT topic_type FROM message_definitions')}
    db.close()
    assert counts == {'/road/profile': N_BURST, '/ride/state': N_BURST}
    assert defs == {'ros2_tire_ride_msgs/msg/RoadProfile', 'ros2_tire_ride_msgs/msg/RideState'}
    r = subprocess.run(ride_bag_cmd('info', str(d / 'term_pause')), capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0 and 'Count:     1500' in r.stdout and 'sqlite3' in r.stdout
