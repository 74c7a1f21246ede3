"""Bad input to the nodes, each fed exactly as a user would (issue 11): a clear answer, nothing lost.

Parameter files with integer literals where floats are meant, misspelled and
missing keys, a missing file; a runtime ``ros2 param set`` with an integer or
a string; a road stream in millimetres read as metres.  Every refusal names
the input, what was wanted and the allowed range; a node that takes an input
keeps running.
"""
import re

import numpy as np
import pytest

from ros2_tire_ride.nodes.common import ROAD_TOPIC, STATE_TOPIC, STREAM_QOS
from ros2_tire_ride_msgs.msg import RideState, RoadProfile

from ros_helpers import CONFIG, NodeProcess, Probe, get_parameter, parameter_client, set_parameter

pytestmark = pytest.mark.ros

NODES = ('road_profile_publisher', 'hybrid_model_node', 'spectral_analysis_node')


def variant(tmp_path, name, *replacements):
    text = CONFIG.read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    p = tmp_path / name
    p.write_text(text)
    return p


def exits(proc, timeout=60.0):
    proc.proc.wait(timeout)
    out = proc.output()
    return proc.proc.returncode, out


@pytest.mark.parametrize('node', NODES)
def test_integer_and_whole_float_literals_are_taken(ros, tmp_path, node):
    """m_s: 250 (an integer for a float), harmonics: 10.0 (a whole float for an integer): one rule for the
    CLI and the nodes."""
    from ros2_tire_ride.model.parameters import load_parameter_file
    params = variant(tmp_path, 'int.yaml', ('m_s: 200.0 ', 'm_s: 250 '), ('harmonics: 10', 'harmonics: 10.0'),
                     ('k: 18000.0', 'k: 20000'))
    assert load_parameter_file(params)['vehicle.m_s'] == 250.0          # the CLI's reading
    proc = NodeProcess(node, params_file=params)
    probe = Probe('int_probe')
    try:
        client = parameter_client(probe, node)
        if node != 'road_profile_publisher':
            assert get_parameter(probe, client, 'vehicle.m_s') == 250
            assert get_parameter(probe, client, 'model.harmonics') == 10.0
            # at runtime: an integer for a float is taken, a string is refused with name, type and range
            r = set_parameter(probe, client, 'vehicle.k', 21000)
            assert r.successful, r.reason
            r = set_parameter(probe, client, 'vehicle.k', 'stiff')
            assert not r.successful and 'vehicle.k' in r.reason and 'not a number' in r.reason \
                and '(1, 1e+08] N/m' in r.reason, r.reason
            r = set_parameter(probe, client, 'model.harmonics', 10.5)
            assert not r.successful and 'model.harmonics' in r.reason and 'not an integer' in r.reason
        else:
            r = set_parameter(probe, client, 'speed', 25)
            assert r.successful, r.reason
        assert proc.alive()
    finally:
        probe.destroy()
        assert proc.stopped_cleanly(), proc.output()


@pytest.mark.parametrize('node', NODES)
def test_unknown_key_missing_file_and_strict_defaults_exit_2_with_the_message(ros, tmp_path, node):
    bad = variant(tmp_path, 'bad.yaml', ('      k: 18000.0', '      K: 99999'))
    rc, out = exits(NodeProcess(node, params_file=bad))
    assert rc == 2 and 'vehicle.K: unknown parameter; did you mean vehicle.k?' in out and 'Traceback' not in out, out
    rc, out = exits(NodeProcess(node, params_file=tmp_path / 'missing.yaml'))
    assert rc == 2 and 'missing.yaml: cannot read parameter file: No such file or directory' in out, out
    assert 'Traceback' not in out
    empty = tmp_path / 'empty.yaml'
    empty.write_text('')
    rc, out = exits(NodeProcess(node, '-p', 'strict_parameters:=true', params_file=empty))
    assert rc == 2 and 'strict_parameters' in out and 'Traceback' not in out, out
    # not strict: the documented defaults, said once at start-up
    proc = NodeProcess(node, params_file=empty)
    try:
        probe = Probe('defaults_probe')
        assert probe.spin_until(lambda: 'not set, using the defaults:' in proc.output(), 60.0), proc.output()
        probe.spin_for(0.5)
        probe.destroy()
        out = proc.output()
        assert out.count('not set, using the defaults:') == 1, out
        assert ('speed = 19.2' if node == 'road_profile_publisher' else 'vehicle.k = 18000.0') in out, out
    finally:
        assert proc.stopped_cleanly(), proc.output()


def test_a_road_in_millimetres_read_as_metres_is_said_once_with_the_numbers(ros):
    proc = NodeProcess('hybrid_model_node')
    probe = Probe('mm_probe')
    pub = probe.node.create_publisher(RoadProfile, ROAD_TOPIC, STREAM_QOS)
    states = []
    probe.node.create_subscription(RideState, STATE_TOPIC, states.append, STREAM_QOS)
    try:
        assert probe.spin_until(lambda: pub.get_subscription_count() > 0, 60.0)
        probe.spin_for(0.5)
        x = np.arange(1000) * 0.0192
        z_mm = 5.0 * np.sin(2 * np.pi * x / 2.0)           # +-5 mm entered as +-5 m
        for k0 in range(0, 1000, 5):
            m = RoadProfile()
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(3_000_000_000 + k0 * 1_000_000, 1_000_000_000)
            m.sample_period, m.sequence, m.speed = 1e-3, k0, 19.2
            m.distance = x[k0:k0 + 5]
            m.elevation = z_mm[k0:k0 + 5]
            m.elevation_rate = 19.2 * 5.0 * 2 * np.pi / 2.0 * np.cos(2 * np.pi * x[k0:k0 + 5] / 2.0)
            pub.publish(m)
        assert probe.spin_until(lambda: len(states) >= 150, 30.0), proc.output()
        out = proc.output()
        # each kind said once, with the numbers
        assert out.count('road/profile: elevations reach') == 1 and out.count('road/profile: slopes reach') == 1, out
        assert 'a profile in mm read as m?' in out
        assert re.search(r'elevations reach (\d\.\d+) m \(range -?\d\.\d+ \.\. -?\d\.\d+ m\)', out), out
        assert proc.alive()
    finally:
        probe.destroy()
        assert proc.stopped_cleanly(), proc.output()


HUNG_TEARDOWN = r'''
import atexit, sys, time
import rclpy.node
from ros2_tire_ride.nodes import common
common.TEARDOWN_S = 2.0
WHERE = sys.argv[1]

def hang_at_exit():
    time.sleep(3600)                   # as the middleware's objects could, destroyed at the exit

class Hangs(rclpy.node.Node):
    def __init__(self):
        super().__init__('hangs_on_destroy')
        print('spinning', flush=True)

    def destroy_node(self):
        if WHERE == 'destroy_node':
            time.sleep(3600)           # as the middleware once hung in it
        super().destroy_node()

if WHERE == 'exit':
    atexit.register(hang_at_exit)
sys.exit(common.run_node(Hangs, sys.argv[:1]))
'''


def _script_node(script: str, *args: str):
    """``python -c script args`` (a node of run_node's), its output piped."""
    import os
    import subprocess
    import sys
    return subprocess.Popen([sys.executable, '-c', script, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=dict(os.environ, PYTHONUNBUFFERED='1'))


def _assert_bounded_stop(p, *hang: str):
    """SIGINT to ``p`` (a script node with common.TEARDOWN_S = 2): it exits 1 no sooner than 2 s later, with
    faulthandler's timeout and each of ``hang`` (where it hung) in the stacks on stderr."""
    import signal
    import time
    try:
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=120)
    finally:
        p.kill()
    assert p.returncode == 1, (p.returncode, err)
    assert time.monotonic() - t0 >= 2.0
    assert 'Timeout (0:00:02)!' in err and all(h in err for h in hang), err


@pytest.mark.parametrize('where, hang', [('destroy_node', ('in destroy_node', 'in run_node')),
                                         ('exit', ('in hang_at_exit',))])
def test_a_hung_teardown_dumps_the_stacks_and_exits(where, hang):
    """run_node bounds the stop (common.TEARDOWN_S from the signal): a node whose destruction hangs (the
    middleware once did, after the road publisher had logged its end), or whose process hangs in its exit
    after run_node has returned, prints every thread's stack, the hang in it, and exits 1 instead of waiting
    for a SIGKILL."""
    p = _script_node(HUNG_TEARDOWN, where)
    assert p.stdout.readline().strip() == 'spinning'
    _assert_bounded_stop(p, *hang)


STUCK_CALLBACK = r'''
import sys, threading
import rclpy.node
from ros2_tire_ride.nodes import common
common.TEARDOWN_S = 2.0

class Stuck(rclpy.node.Node):
    def __init__(self):
        super().__init__('stuck_in_a_callback')
        self.create_timer(0.05, self.on_timer)

    def on_timer(self):
        print('stuck', flush=True)
        threading.Event().wait()          # blocked in C, the GIL released: no Python signal handler runs

sys.exit(common.run_node(Stuck, sys.argv))
'''


def _stuck_node():
    p = _script_node(STUCK_CALLBACK)
    assert p.stdout.readline().strip() == 'stuck'
    return p


def test_sigusr1_dumps_the_stacks_of_a_node_stuck_in_a_callback():
    """SIGUSR1 prints every thread's stack, the blocked callback in it, and the node goes on: what the tests'
    process helpers send before a SIGKILL, so that the log says where a node hung."""
    import signal
    import subprocess
    p = _stuck_node()
    try:
        p.send_signal(signal.SIGUSR1)
        with pytest.raises(subprocess.TimeoutExpired):
            p.wait(3.0)                   # (the signal did not end it)
        p.kill()
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert 'in on_timer' in err and 'in run_node' in err, err


def test_a_node_stuck_in_a_callback_still_stops_within_the_bound():
    """A node whose spin loop is blocked (a callback that never returns, in C) never runs its Python signal
    handler; the stop is bounded from the signal all the same (common.TEARDOWN_S, 2 s here): the stacks,
    the blocked callback in them, and exit status 1, instead of waiting for a SIGKILL."""
    _assert_bounded_stop(_stuck_node(), 'in on_timer')


DESTROYED_AT_ONCE = r'''
import sys, time
import rclpy.node
from std_msgs.msg import String
from ros2_tire_ride.nodes import common

class Listens(rclpy.node.Node):
    def __init__(self):
        super().__init__('listens')
        self.create_subscription(String, '/destroyed_at_once', lambda m: None, 10)
        self.watch = rclpy.node.Node('watch')             # the graph as another node sees it
        self.create_timer(0.5, lambda: print('spinning', self.watch.count_subscribers('/destroyed_at_once'),
                                             flush=True))

    def destroy_node(self):
        super().destroy_node()
        time.sleep(1.0)                                    # (discovery: the removal reaches the graph)
        print('after destroy_node', self.watch.count_subscribers('/destroyed_at_once'), flush=True)
        self.watch.destroy_node()

sys.exit(common.run_node(Listens, sys.argv))
'''


def test_destroy_node_destroys_the_subscriptions_at_once():
    """run_node shuts the executor down before it destroys the node: the executor lets go of the node's
    subscriptions (``remove_node`` alone only queues that for a next spin that never comes, and the
    executor's destructor at the process's exit did it, after the context's shutdown), so destroy_node
    destroys them there and then, while the context is up."""
    import signal
    import time
    p = _script_node(DESTROYED_AT_ONCE)
    try:
        t_end = time.monotonic() + 60.0
        while p.stdout.readline().split() != ['spinning', '1']:      # until the graph shows the subscription
            assert time.monotonic() < t_end and p.poll() is None, p.stderr.read() if p.poll() is not None else ''
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 0, (p.returncode, err)
    assert 'after destroy_node 0' in out, (out, err)
