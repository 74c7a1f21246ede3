"""The nodes together, real processes over DDS, in lockstep under the road publisher's clock.

Lockstep makes every run lossless whatever the machine's speed, so these
tests assert exact counts and identical numbers between runs, not rates.

Tolerance derivation.  A mean square measured over T seconds of a stationary
Gaussian signal with one-sided PSD G(f) has relative standard deviation
eps = 1 / sqrt(B_e T), B_e = (int G df)^2 / int G^2 df (Bendat & Piersol,
sec. 8.2; :func:`ros2_tire_ride.model.statistics.relative_std_of_mean_square`).
B_e follows from the predicted response PSD of each signal.  For the 60-s
window at 19.2 m/s: a_s eps = 4.7 %, T_z 3.0 %, Z_s 14 % (Z_s is dominated by
the slow body mode and long road wavelengths).  The synthesized road has fixed
harmonic amplitudes and random phases, which makes the estimate less variable
than for a Gaussian road, so |measured/predicted - 1| < 4 eps holds with
margin (4 sigma: false-alarm rate < 1e-4 per signal).  The discretization
(exact for the Hermite-interpolated road) and the modal truncation (< 1 % in
band, test_modal.py) add far less than eps.
"""
import numpy as np
import pytest
import rclpy

from ros2_tire_ride.launcher import Suite
from ros2_tire_ride.model.hybrid import HybridModel
from ros2_tire_ride.model.parameters import load_parameter_file
from ros2_tire_ride.model.road import road_psd_from_model
from ros2_tire_ride.model.statistics import relative_std_of_mean_square, ride_prediction
from ros2_tire_ride.nodes.common import STATE_TOPIC, STATS_TOPIC, STREAM_QOS
from ros2_tire_ride_msgs.msg import RideState, RideStatistics

from ros_helpers import CONFIG, NodeProcess, Probe, parameter_client, set_parameter

pytestmark = pytest.mark.ros

WINDOW = 60.0
PHASE1 = 62.0        # simulated s at the first speed (window full after 60 s)
V2 = 28.8            # m/s after the change (omega_bar = 90 rad/s)
PHASE2 = 32.0        # simulated s after the change
END = 1.0 + PHASE1 + PHASE2 + 10.0


def eps(values, speed, signal, duration):
    model = HybridModel.from_values(values, speed).modal
    f = np.linspace(values['road.n_min'] * speed, values['road.n_max'] * speed, 100000)
    G = road_psd_from_model(values['road.model']).temporal_hz(f, speed)
    psd = np.abs(model.frf(2 * np.pi * f)[signal]) ** 2 * G
    return relative_std_of_mean_square(psd, f[1] - f[0], duration)


def stamp(m):
    return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec


def _t(m):
    return stamp(m) * 1e-9


def last_knot(states) -> int:
    """Stamp (ns) of the last knot in a list of RideState blocks (0 before any)."""
    if not states:
        return 0
    m = states[-1]
    return stamp(m) + round((len(m.t_z) - 1) * m.sample_period * 1e9)


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    values = load_parameter_file(CONFIG)
    log_dir = tmp_path_factory.mktemp('suite')
    rclpy.init()
    try:
        probe = Probe('suite_probe', use_sim_time=True)
        states, stats = [], []
        sub = probe.node.create_subscription(RideState, STATE_TOPIC, states.append, STREAM_QOS)
        stats_sub = probe.node.create_subscription(RideStatistics, STATS_TOPIC, stats.append, 1000)
        extra = {'spectral_analysis_node': {'spectral.window': WINDOW}}
        result = {}
        # the probe takes ride/state too: it joins the lockstep as a third consumer (once its subscriptions
        # have matched the nodes' publishers), so it loses nothing either
        probe.join_lockstep([sub, stats_sub], lambda: last_knot(states))
        with Suite(CONFIG, clock_rate=0.0, extra=extra, log_dir=log_dir, end_time=END, consumers=3) as suite:
            def now():
                return max((stamp(m) for m in states[-1:]), default=0) * 1e-9
            spin_until = probe.spin_until
            t1 = int((1.0 + PHASE1) * 1e9)
            assert spin_until(lambda: stats and stamp(stats[-1]) >= t1, 300.0), (now(), suite.alive())
            result['stats1'] = [s for s in stats if stamp(s) == t1][0]
            client = parameter_client(probe, 'road_profile_publisher')
            assert set_parameter(probe, client, 'speed', V2).successful
            t_change = now()
            assert spin_until(lambda: stats and _t(stats[-1]) >= t_change + PHASE2, 300.0), now()
            result['stats2'] = stats[-1]
            result['t_change'] = t_change
            result['alive'] = suite.alive()
            result['logs'] = log_dir
        probe.destroy()
    finally:
        rclpy.try_shutdown()
    result['states'] = states
    result['stats'] = stats
    result['values'] = values
    return result


def test_nodes_stayed_up(run):
    assert all(run['alive'].values()), run['logs']


def test_measured_mean_squares_match_prediction(run):
    s, values = run['stats1'], run['values']
    assert s.speed == pytest.approx(values['speed'])
    # the full window, every sample of it: lockstep loses nothing
    assert s.sample_count == WINDOW * values['model.integration_rate'] and s.samples_lost == s.samples_bridged == 0
    for sig in ('a_s', 'Z_s', 'T_z'):
        j = s.signal_names.index(sig)
        ratio = s.mean_squares[j] / s.predicted_mean_squares[j]
        tol = 4 * eps(values, values['speed'], sig, WINDOW)
        assert abs(ratio - 1) < tol, (sig, ratio, tol)


def test_speed_change_moves_mean_squares_as_predicted(run):
    """After the change, the last 30 s of ride/state (recomputed here) follow the new prediction."""
    values, states, t_change = run['values'], run['states'], run['t_change']
    s2 = run['stats2']
    assert s2.speed == pytest.approx(V2)
    band, pred2 = ride_prediction(values, V2)
    _, pred1 = ride_prediction(values, values['speed'])
    late = [m for m in states if _t(m) > t_change + 1.0]         # the model swap happens within a block
    dur = _t(late[-1]) - _t(late[0])
    for sig, field in (('a_s', 'a_s'), ('T_z', 't_z'), ('Z_s', 'z_s')):
        y = np.concatenate([getattr(m, field) for m in late])
        ratio = np.mean(y ** 2) / pred2[sig]
        tol = 4 * eps(values, V2, sig, dur)
        assert abs(ratio - 1) < tol, (sig, ratio, tol)
        if sig != 'Z_s':
            # the prediction itself moved well beyond the tolerance (a faster car on the same
            # road excites more); Z_s moves only ~11 %, inside its statistical tolerance
            assert pred2[sig] > (1 + 2 * tol) * pred1[sig], (sig, pred2[sig] / pred1[sig])
    assert all(m.speed == V2 and m.road_speed == V2 for m in late)
    assert late[-1].omega_bar == pytest.approx(V2 / 0.32)      # the model in use was rebuilt


def test_no_sample_lost_or_repeated(run):
    """Every knot once, in order, on one 0.5 ms grid; the blocks' sequence numbers count them all."""
    states = run['states']
    t0 = np.array([stamp(m) for m in states])
    n = np.array([len(m.t_z) for m in states])
    # the start knot (1.0 s, on an output multiple) alone, then blocks (T - 5 ms, T] of 10 knots
    assert t0[0] == 1_000_000_000 and n[0] == 1 and t0[1] == 1_000_500_000
    assert np.all(np.diff(t0[1:]) == 5_000_000) and np.all(n[1:] == 10)
    assert [m.sequence for m in states] == list(np.cumsum(np.concatenate([[0], n[:-1]])))
    assert all(m.bridged == 0 for m in states)


def test_reports_are_the_same_in_a_second_run(run, tmp_path):
    """Determinism: a second, shorter run of the suite gives the first run's reports to the last bit
    (the same blocks in the same order through the same code, whatever the machine's speed)."""
    end = 1.0 + 12.0
    rclpy.init()
    probe = Probe('again_probe', use_sim_time=True)
    stats = []
    probe.join_lockstep([probe.node.create_subscription(RideStatistics, STATS_TOPIC, stats.append, 1000)])
    try:
        with Suite(CONFIG, clock_rate=0.0, extra={'spectral_analysis_node': {'spectral.window': WINDOW}},
                   log_dir=tmp_path, end_time=end, consumers=3) as suite:
            assert probe.spin_until(lambda: stats and _t(stats[-1]) >= end, 300.0), suite.alive()
    finally:
        probe.destroy()
        rclpy.try_shutdown()
    first = {stamp(s): s for s in run['stats']}
    compared = 0
    for s in stats:
        if stamp(s) in first:
            assert list(s.mean_squares) == list(first[stamp(s)].mean_squares), _t(s)
            assert s.sample_count == first[stamp(s)].sample_count
            compared += 1
    assert compared >= 12


def test_four_corners_on_one_clock(tmp_path):
    """Four hybrid nodes in their own namespaces follow one road publisher's clock in lockstep: each
    gets every road sample, and on the same road with the same parameters all four give the same
    outputs on the same stamps."""
    corners = ('fl', 'fr', 'rl', 'rr')
    end = 1.0 + 8.0
    rclpy.init()
    probe = Probe('corners_probe', use_sim_time=True)
    got = {c: [] for c in corners}
    subs = [probe.node.create_subscription(RideState, f'/{c}/{STATE_TOPIC}', got[c].append, STREAM_QOS)
            for c in corners]
    # the probe takes the 4 streams: it is a consumer too, at the pace of the slowest stream it has taken
    probe.join_lockstep(subs, lambda: min(last_knot(got[c]) for c in corners))

    def done():
        return min(last_knot(got[c]) for c in corners) >= int(end * 1e9)
    procs = [NodeProcess('hybrid_model_node', '-r', f'__ns:=/{c}', '-r', 'road/profile:=/road/profile',
                         '-p', 'use_sim_time:=true', log_dir=tmp_path) for c in corners]
    try:
        assert probe.spin_until(lambda: all(probe.node.count_publishers(f'/{c}/{STATE_TOPIC}') for c in corners),
                                60.0), [p.output() for p in procs]
        road = NodeProcess('road_profile_publisher', '-p', 'publish_clock:=true', '-p', 'clock_rate:=0.0',
                           '-p', 'lockstep.consumers:=5', '-p', f'end_time:={end}', '-p', 'publish_period:=0.02',
                           log_dir=tmp_path)
        procs.append(road)
        assert probe.spin_until(done, 300.0), ({c: len(v) for c, v in got.items()}, road.output())
        out = road.output()
        for c in corners:
            assert f'/{c}/hybrid_model_node joined' in out, out
        logs = {p.name + str(i): p.output()[-1500:] for i, p in enumerate(procs)}
    finally:
        for p in procs:
            p.stop()
        probe.destroy()
        rclpy.try_shutdown()
    ref = got['fl']
    seen = {c: (stamp(v[0]), len(v), sum(len(m.t_z) for m in v)) for c, v in got.items()}
    n_knots = sum(len(m.t_z) for m in ref)
    assert n_knots == 2 * 8000 + 1, (seen, logs)          # 1.0 .. 9.0 s at 2 kHz, every knot
    for c in corners[1:]:
        assert [stamp(m) for m in got[c]] == [stamp(m) for m in ref]
        assert all(list(a.t_z) == list(b.t_z) for a, b in zip(got[c], ref)), c


def _children(pid: int) -> list[int]:
    from pathlib import Path
    out = []
    for task in Path(f'/proc/{pid}/task').iterdir():
        kids = (task / 'children').read_text().split()
        out += [int(k) for k in kids]
    return out


def _cmdline(pid: int) -> str:
    from pathlib import Path
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode()
    except OSError:
        return ''


def test_demo_stops_every_node_and_shows_the_failed_ones_log(tmp_path):
    """A node that dies mid-run (SIGKILL here) ends the demo with status 1, a message naming the node,
    the last lines of its log, and no node left running (issue 11: the demo used to leave
    spectral_analysis_node running with parent 1 and print a traceback)."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path
    demo = subprocess.Popen([str(Path(sys.executable).parent / 'tire-ride'), 'demo', '--duration', '600'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        deadline = time.monotonic() + 120.0           # a failure guard, not a timing assumption
        kids = {}
        while time.monotonic() < deadline and len(kids) < 4:
            kids = {p: _cmdline(p) for p in _children(demo.pid)}
            kids = {p: c for p, c in kids.items() if 'ros-args' in c}
            time.sleep(0.2)
        assert len(kids) == 4 and any('ride_observer_node' in c for c in kids.values()), kids
        (victim,) = [p for p, c in kids.items() if 'spectral_analysis_node' in c]
        os.kill(victim, signal.SIGKILL)
        out, err = demo.communicate(timeout=120.0)
    finally:
        if demo.poll() is None:
            demo.kill()
    assert demo.returncode == 1, (out, err)
    assert 'spectral_analysis_node exited with status -9' in err and 'Last lines of its log' in err
    assert 'Traceback' not in err
    for p in kids:
        assert not Path(f'/proc/{p}').exists() or 'zombie' in Path(f'/proc/{p}/status').read_text().lower(), p


def test_demo_twice_prints_the_same_numbers(tmp_path):
    """Issue 10: the same parameters give the same numbers, however loaded the machine: two demo runs print
    the same tables, estimates and counters to the last digit (only the wall time and the domain id differ),
    with nothing lost (exit status 0).  The second run records the suite (--record, one more lockstep
    consumer): the same numbers, and a bag holding every estimate the demo took, which the offline filter
    over the bag's own IMU readings gives bit for bit (issue 15's live run)."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    from ros2_tire_ride.bag.estimate import estimate_bag
    bag = tmp_path / 'live'
    runs = []
    for extra in ([], ['--record', str(bag)]):
        r = subprocess.run([str(Path(sys.executable).parent / 'tire-ride'), 'demo', '--duration', '12', *extra],
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, (r.stdout, r.stderr)
        runs.append(r.stdout.splitlines())
    a, b = runs
    assert b[-1].startswith(f'bag {bag}: ') and '/ride/estimate ' in b[-1], b

    def steady(lines):
        return [re.sub(r'ROS_DOMAIN_ID=\d+', '', re.sub(r'in [\d.]+ s wall \([\d.]+x', '', ln)) for ln in lines]
    assert steady(a) == steady(b[:-1]), (a, b)
    # the recorder waited for the publishers of every topic the suite publishes, and no other: the bag's
    # topics, each with the QoS profiles of the publishers it had matched (at its first message)
    from ros2_tire_ride.bag.reader import BagReader
    from ros2_tire_ride.launcher import suite_publishers
    with BagReader(bag) as reader:
        recorded = {t.name: len(t.qos) for t in reader.topics()}
    publishers = suite_publishers(load_parameter_file(CONFIG), True)
    assert recorded == {'/' + t.lstrip('/'): n for t, n in publishers.items()}, recorded
    res = estimate_bag(bag, load_parameter_file(CONFIG))
    rec = res.recorded
    n_demo = int(re.search(r'\(sensor input\): received_body \d+, estimates (\d+)', '\n'.join(a)).group(1))
    assert rec['count'] == rec['matched'] == n_demo and not res.lost, (rec['count'], n_demo, res.counters)
    assert rec['max_rel_diff'] and max(rec['max_rel_diff'].values()) <= 1e-12, rec['max_rel_diff']
    assert res.truth is not None and res.truth['T_z_band'] < 15.0, res.truth
    from ros2_tire_ride.figures.estimate import estimate_figure
    tz = estimate_figure(res, seconds=2.0).panels[0]
    live, off = tz.line('T_z_lp recorded live'), tz.line('T_z_lp estimate')
    assert live.x.size > 300 and np.array_equal(live.y, off.y[np.searchsorted(off.x, live.x)])
    text = '\n'.join(a)
    assert '4 nodes in lockstep' in text and 'ride_observer_node (body, lag 25 ms, 200 Hz)' in text, text
    assert re.search(r'T_z_lp error [\d.]+ %', text), text
    assert 'samples 12001, swaps 0, lost 0' in text, text
