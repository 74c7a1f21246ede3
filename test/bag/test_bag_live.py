"""Bags of a live run (real node processes over DDS): every stream complete, round trip, replay, what-if.

1. Live run: road_profile_publisher driving /clock in lockstep with
   hybrid_model_node, spectral_analysis_node (5 s window) and ``ride_bag record
   --use-sim-time`` (all three report progress on /lockstep), as fast as the
   slowest allows, to 24 s of simulated time.  Lockstep means nothing is lost
   on any machine, so the bag holds every sample of every stream.
2. Round trip: ``bag analyze``'s analyzer over the recorded ride/state gives
   every ride/statistics report and spectrum the node published, to the bit:
   the same blocks in the same order through the same code.
3. Replay: ``ride_bag play --clock --lockstep 3 -r 0`` of the recorded road
   into two fresh hybrid nodes, one with config/ride.yaml and one with another
   suspension (/whatif), recorded again; each equals ``bag simulate`` of the
   same road with the same parameters at every knot.
4. The published single-sample streams (decimated) against the full-rate
   truth of the same run, band by band.
"""
import signal

import numpy as np
import pytest
import scipy.signal
import yaml

from ros2_tire_ride.bag.analyze import analyze_bag, ride_blocks
from ros2_tire_ride.bag.reader import BagReader, stamp_ns
from ros2_tire_ride.bag.simulate import simulate_bag
from ros2_tire_ride.launcher import suite_publishers
from ros2_tire_ride.model.analyzer import RideAnalyzer
from ros2_tire_ride.model.decimation import REJECTION_DB, RIPPLE_DB
from ros2_tire_ride.model.parameters import load_parameter_file
from ros2_tire_ride.model.statistics import SIGNALS, ride_prediction
from ros2_tire_ride.topics import signals_of

from bag_support import CONFIG, Proc, max_abs_diff, node_cmd, ride_bag_cmd, states_by_stamp

pytestmark = pytest.mark.ros

WINDOW = 5.0
SIM_END = 24.0            # the road clock starts at 1.0 s
WHATIF = {'vehicle.k': 30000.0, 'vehicle.c': 2400.0}


def _stop_all(procs, sig=signal.SIGINT):
    """Signal all at once, then wait for each (SIGKILL after a timeout)."""
    for p in procs.values():
        p.send(sig)
    rcs = {name: p.wait(30.0) for name, p in procs.items()}
    for p in procs.values():
        p.log.close()
    return rcs


def _outputs(procs):
    return {n: p.output()[-3000:] for n, p in procs.items()}


@pytest.fixture(scope='module')
def live(tmp_path_factory):
    d = tmp_path_factory.mktemp('live')
    bag = d / 'live'
    procs = {}
    try:
        # the recorder joins the lockstep once it has matched every node's outputs, as the suite's does (with
        # fewer, the lockstep's settling second is only a margin: on one loaded core the first road block went
        # out before the recorder had discovered the road publisher)
        waits = [f'{t}:{n}' for t, n in suite_publishers(load_parameter_file(CONFIG), observer=False).items()]
        procs['rec'] = Proc(ride_bag_cmd('record', '-o', bag, '--use-sim-time', '--wait-for-publishers', *waits),
                            d / 'rec.log')
        procs['spectral'] = Proc(node_cmd('spectral_analysis_node', '-p', 'use_sim_time:=true',
                                          '-p', f'spectral.window:={WINDOW}'), d / 'spectral.log')
        procs['hybrid'] = Proc(node_cmd('hybrid_model_node', '-p', 'use_sim_time:=true'), d / 'hybrid.log')
        # the clock starts once all three have joined the lockstep
        procs['road'] = Proc(node_cmd('road_profile_publisher', '-p', 'publish_clock:=true', '-p', 'clock_rate:=0.0',
                                      '-p', 'lockstep.consumers:=3', '-p', f'end_time:={SIM_END}'), d / 'road.log')
        assert procs['road'].wait_for(f'drive ended at {SIM_END:.3f} s', 600), _outputs(procs)
        # the recorder first, while the nodes still run: every consumer has taken the whole drive, so
        # everything is published, but not all of it received by the recorder yet; it drains what is on
        # the way, which a writer that had exited would take with it (launcher.Suite.stop does the same)
        rec = procs.pop('rec')
        assert rec.stop(timeout=60.0) == 0, rec.output()
        assert 'messages in' in rec.output()
        nodes = {k: procs.pop(k) for k in ('road', 'hybrid', 'spectral')}
        rcs = _stop_all(nodes)
        assert rcs == {'road': 0, 'hybrid': 0, 'spectral': 0}, (rcs, _outputs(nodes))
    finally:
        _stop_all(procs)
    return bag


@pytest.fixture(scope='module')
def replay(tmp_path_factory, live):
    d = tmp_path_factory.mktemp('replay')
    out = d / 'replayed'
    procs = {}
    try:
        # (waiting for every publisher of what it records, as the live recorder above)
        recorded = {'/road/profile': 1, '/ride/state': 1, '/ride/contact_force': 1, '/ride/body_acceleration': 1,
                    '/whatif/ride/state': 1, '/diagnostics': 2}
        procs['rec'] = Proc(ride_bag_cmd('record', '-o', out, '--use-sim-time', *recorded, '--wait-for-publishers',
                                         *(f'{t}:{n}' for t, n in recorded.items())), d / 'rec.log')
        procs['hybrid'] = Proc(node_cmd('hybrid_model_node', '-p', 'use_sim_time:=true'), d / 'hybrid.log')
        procs['whatif'] = Proc(node_cmd('hybrid_model_node', '-r', '__ns:=/whatif', '-r', 'road/profile:=/road/profile',
                                        '-p', 'use_sim_time:=true',
                                        *[a for k, v in WHATIF.items() for a in ('-p', f'{k}:={v}')]),
                               d / 'whatif.log')
        # the player is the clock, in lockstep with the two nodes and the recorder, as fast as they allow
        player = Proc(ride_bag_cmd('play', live, '--topics', '/road/profile', '--clock', '--lockstep', '3',
                                   '-r', '0'), d / 'play.log')
        procs['play'] = player
        assert player.wait(600) == 0, _outputs(procs)
        procs.pop('play').stop()
        rec = procs.pop('rec')                     # first, as above
        assert rec.stop(timeout=60.0) == 0, rec.output()
        nodes = {k: procs.pop(k) for k in ('hybrid', 'whatif')}
        rcs = _stop_all(nodes)
        assert rcs == {'hybrid': 0, 'whatif': 0}, (rcs, _outputs(nodes))
    finally:
        _stop_all(procs)
    return out, player.output()


# ---------------------------------------------------------------- the recorder waits for the nodes

def test_recorder_holds_the_clock_until_the_publishers_it_waits_for_match(tmp_path):
    """``--wait-for-publishers``: the recorder stays out of the lockstep, so the clock does not start, until
    the named topics have their publishers matched (launcher.Suite names every node's: a recorder that joined
    before it knew a slow-starting node would miss that node's first messages).  The hybrid node is started
    only once the recorder has said it waits for it and the clock's source has not seen it join; the bag
    then holds ride/state from the road's first sample."""
    end = 3.0
    bag = tmp_path / 'bag'
    procs = {}
    try:
        procs['rec'] = Proc(ride_bag_cmd('record', '-o', bag, '--use-sim-time', '--topics', '/road/profile',
                                         '/ride/state', '--wait-for-publishers', '/road/profile', '/ride/state'),
                            tmp_path / 'rec.log')
        procs['road'] = Proc(node_cmd('road_profile_publisher', '-p', 'publish_clock:=true', '-p', 'clock_rate:=0.0',
                                      '-p', 'lockstep.consumers:=2', '-p', f'end_time:={end}'), tmp_path / 'road.log')
        # (the reporter says why it waits after 5 s of waiting)
        waits = '/ride/state: 0 of 1 publishers matched (--wait-for-publishers)'
        assert procs['rec'].wait_for(waits, 120), _outputs(procs)
        assert 'ride_bag_recorder joined' not in procs['road'].output(), _outputs(procs)
        procs['hybrid'] = Proc(node_cmd('hybrid_model_node', '-p', 'use_sim_time:=true'), tmp_path / 'hybrid.log')
        assert procs['road'].wait_for(f'drive ended at {end:.3f} s', 600), _outputs(procs)
        rec = procs.pop('rec')
        assert rec.stop(timeout=60.0) == 0, rec.output()
    finally:
        _stop_all(procs)
    with BagReader(bag) as b:
        road = [m for _, m in b.read('/road/profile')]
        _, states = ride_blocks(b)
    assert stamp_ns(road[0].header.stamp) == 1_000_000_000 and road[0].sequence == 0
    ks = np.concatenate([stamp_ns(m.header.stamp) + np.round(np.arange(len(m.t_z)) * 5e5).astype(np.int64)
                         for m in states])
    assert ks[0] == 1_000_000_000 and ks[-1] == int(end * 1e9) and np.all(np.diff(ks) == 500_000)


# ---------------------------------------------------------------- the live bag

def test_live_bag_has_every_sample_of_every_stream(live):
    with BagReader(live) as b:
        counts = {t.name: t.count for t in b.topics()}
        road = [m for _, m in b.read('/road/profile')]
        _, states = ride_blocks(b)
        forces = [m for _, m in b.read('/ride/contact_force')]
    for topic in ('/road/profile', '/ride/state', '/ride/contact_force', '/ride/body_acceleration',
                  '/ride/statistics', '/ride/spectrum', '/ride/comfort', '/clock', '/diagnostics'):
        assert counts.get(topic, 0) > 0, (topic, counts)
    # road: 1 kHz from 1.0 s to 24.0 s, every sample, blocks one after the other (sequence = samples before)
    rs = np.concatenate([stamp_ns(m.header.stamp) + np.round(np.arange(len(m.elevation)) * 1e6).astype(np.int64)
                         for m in road])
    assert rs[0] == 1_000_000_000 and rs[-1] == int(SIM_END * 1e9) and np.all(np.diff(rs) == 1_000_000)
    assert [m.sequence for m in road] == list(np.cumsum([0] + [len(m.elevation) for m in road[:-1]]))
    # ride/state: every knot at 2 kHz from the first road sample to the last, in blocks of output periods
    ks = np.concatenate([stamp_ns(m.header.stamp) + np.round(np.arange(len(m.t_z)) * 5e5).astype(np.int64)
                         for m in states])
    assert ks[0] == 1_000_000_000 and ks[-1] == int(SIM_END * 1e9) and np.all(np.diff(ks) == 500_000)
    assert all(m.bridged == 0 for m in states)
    # the decimated samples: 200 Hz, for the instants 26 ms (the filter's delay) before each multiple of
    # 5 ms, from the first one after the start (1.004 s) to the one whose window ends with the last knot
    fs = np.array([stamp_ns(m.header.stamp) for m in forces])
    assert fs[0] == 1_004_000_000 and np.all(np.diff(fs) == 5_000_000)
    assert fs[-1] == int(SIM_END * 1e9) - 26_000_000
    assert counts['/ride/contact_force'] == counts['/ride/body_acceleration'] == len(fs)


def test_offline_analysis_reproduces_every_report_of_the_spectral_node(live, capsys):
    values = dict(load_parameter_file(CONFIG), **{'spectral.window': WINDOW})
    with BagReader(live) as b:
        _, states = ride_blocks(b)
        reports = [m for _, m in b.read('/ride/statistics')]
        spectra = [m for _, m in b.read('/ride/spectrum')]
        comfort = [m for _, m in b.read('/ride/comfort')]
    an = RideAnalyzer(values, predict=lambda v: ride_prediction(values, v))
    ref, ref_sp = [], []
    for m in states:
        r, s = an.push(stamp_ns(m.header.stamp), m.sample_period, signals_of(m), m.speed, m.sequence, m.bridged)
        ref += r
        ref_sp += s
    # one report per simulated second, at 1.0 .. 24.0 s, the same numbers to the last bit
    assert [stamp_ns(m.header.stamp) for m in reports] == [r.t_ns for r in ref] == \
        [k * 1_000_000_000 for k in range(1, int(SIM_END) + 1)]
    for m, r in zip(reports, ref):
        assert list(m.mean_squares) == r.mean_squares.tolist() and m.sample_count == r.sample_count
        assert list(m.predicted_mean_squares) == r.predicted_mean_squares.tolist()
        assert m.samples_lost == 0 and m.samples_bridged == 0
    assert reports[-1].sample_count == WINDOW * 2000
    assert [c.a_w for c in comfort] == [r.comfort['a_w'] for r in ref]
    got = {(stamp_ns(m.header.stamp), m.signal): list(m.psd) for m in spectra}
    assert len(got) == 6 * len(ref_sp) and ref_sp
    for sp in ref_sp:
        for name in SIGNALS:
            assert got[(sp.t_ns, name)] == sp.psd[name][1].tolist()
    # the public tool: the window ending at the last report's stamp, and the node's own report beside it
    a = analyze_bag(live, values, end=SIM_END)
    assert a.node_report is not None and a.node_report['mean_squares'] == a.mean_squares
    assert len(a.reports) == len(reports)
    with capsys.disabled():
        print(f'\nbag analyze = spectral node: {len(reports)} reports and {len(ref_sp)} x 6 spectra, bit for bit')


BANDS = [(0.5, 5.0), (5.0, 10.0), (10.0, 20.0), (20.0, 40.0), (40.0, 60.0), (60.0, 80.0)]


def _band(f, p, lo, hi):
    m = (f >= lo) & (f < hi)
    return np.trapezoid(p[m], f[m])


def test_published_streams_have_the_full_rate_truths_spectrum(live):
    """ride/contact_force and ride/body_acceleration as published, against ride/state of the same run:
    in every band of the passband the same power within the filter's ripple plus the folded power times
    its rejection (the spec); ride/state is the truth itself (every knot, tested above)."""
    with BagReader(live) as b:
        _, states = ride_blocks(b)
        forces = [m for _, m in b.read('/ride/contact_force')]
        accels = [m for _, m in b.read('/ride/body_acceleration')]
    full = {'T_z': np.concatenate([m.t_z for m in states]), 'T_x': np.concatenate([m.t_x for m in states]),
            'a_s': np.concatenate([m.a_s for m in states])}
    t_full0 = stamp_ns(states[0].header.stamp)
    t_dec0 = stamp_ns(forces[0].header.stamp)
    start = (t_dec0 - t_full0) // 500_000
    dec = {'T_z': np.array([m.wrench.force.z for m in forces]), 'T_x': np.array([m.wrench.force.x for m in forces]),
           'a_s': np.array([m.accel.linear.z for m in accels])}
    ripple = 10 ** (2 * RIPPLE_DB / 20) - 1
    leak = 10 ** (-REJECTION_DB / 10)
    for name in dec:
        n = dec[name].size
        x = full[name][start:start + 10 * n]
        f1, p1 = scipy.signal.welch(x, fs=2000.0, nperseg=4096)
        f2, p2 = scipy.signal.welch(dec[name], fs=200.0, nperseg=410)
        for lo, hi in BANDS:
            truth = _band(f1, p1, lo, hi)
            folded = sum(_band(f1, p1, k * 200 + lo, k * 200 + hi) + _band(f1, p1, k * 200 - hi, k * 200 - lo)
                         for k in range(1, 6))
            ratio = _band(f2, p2, lo, hi) / truth
            assert abs(ratio - 1) <= ripple + leak * folded / truth + 0.02, (name, lo, hi, ratio)


# ---------------------------------------------------------------- replay vs simulate

def _node_counts(bag):
    """The hybrid nodes' last road-input counters (diagnostics), for failure messages."""
    out = {}
    with BagReader(bag) as b:
        for _, m in b.read('/diagnostics'):
            for st in m.status:
                out[st.name] = {x.key: x.value for x in st.values}
    return out


def test_replay_into_the_node_equals_bag_simulate(live, replay, tmp_path, capsys):
    out, play_log = replay
    sim = tmp_path / 'sim'
    res = simulate_bag(live, load_parameter_file(CONFIG), sim)
    a, s = states_by_stamp(out), states_by_stamp(sim)
    # the node saw every replayed sample: the same knots, all of them
    assert set(a) == set(s) and len(a) == 2 * (SIM_END - 1.0) * 1000 + 1, (_node_counts(out), len(a), len(s))
    common = sorted(a)
    d = max_abs_diff(a, s, common)
    rms = np.sqrt(np.mean(np.array([s[k][:6] for k in common]) ** 2, axis=0))
    rel = d[:6] / rms
    with capsys.disabled():
        print(f'\nreplay vs simulate: {len(common)} knots, max |diff| / RMS per signal: '
              + ', '.join(f'{n} {r:.1e}' for n, r in zip(('T_z', 'T_x', 'Z_u', 'X_u', 'Z_s', 'a_s'), rel))
              + f'; simulate {res.real_time_factor:.1f}x real time')
    # same road samples, same model, same recurrence; the node integrates block by block, simulate up
    # to 2000 samples at once: rounding only.  T_z is the small difference of feedthrough terms ~30 times
    # its RMS, so 1e-10 of the RMS leaves two orders of magnitude over the rounding seen (~1e-12)
    assert np.all(rel <= 1e-10), rel
    assert all(a[k][-1] == 'base_link' for k in common)
    # the replayed road is the recorded road, block for block
    with BagReader(live) as b1, BagReader(out) as b2:
        r1 = [(stamp_ns(m.header.stamp), m.sequence, list(m.elevation)) for _, m in b1.read('/road/profile')]
        r2 = [(stamp_ns(m.header.stamp), m.sequence, list(m.elevation)) for _, m in b2.read('/road/profile')]
    assert r1 == r2
    assert 'lockstep' in play_log or 'published' in play_log


def test_replay_into_a_node_with_other_parameters(live, replay, tmp_path):
    out, _ = replay
    params = tmp_path / 'whatif.yaml'
    doc = yaml.safe_load(CONFIG.read_text())
    doc['/**']['ros__parameters']['vehicle'].update({k.split('.')[1]: v for k, v in WHATIF.items()})
    params.write_text(yaml.safe_dump(doc))
    values = load_parameter_file(params)
    assert values['vehicle.k'] == 30000.0
    sim = tmp_path / 'whatif_sim'
    simulate_bag(live, values, sim)
    a, s = states_by_stamp(out, '/whatif/ride/state'), states_by_stamp(sim)
    assert set(a) == set(s), _node_counts(out)
    common = sorted(a)
    d = max_abs_diff(a, s, common)
    rms = np.sqrt(np.mean(np.array([s[k][:6] for k in common]) ** 2, axis=0))
    assert np.all(d[:6] / rms <= 1e-10)
    # and it is another car: the default suspension's run differs from it
    base = states_by_stamp(out)
    assert np.max(np.abs(np.array([base[k][4] - a[k][4] for k in common]))) > 1e-4      # Z_s


def test_play_loops_and_remaps(tmp_path, ros):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from ros2_tire_ride_msgs.msg import RoadProfile

    from bag_support import write_road_bag
    from ros_helpers import Probe
    bag = write_road_bag(tmp_path / 'short', seconds=0.5)
    probe = Probe('loop_probe')
    got = []
    probe.node.create_subscription(RoadProfile, '/looped/road', lambda m: got.append(stamp_ns(m.header.stamp)),
                                   QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    try:
        p = Proc(ride_bag_cmd('play', bag, '-l', '-r', '2', '--remap', '/road/profile:=/looped/road',
                              '--wait-for-subscribers'), tmp_path / 'play.log')
        assert probe.spin_until(lambda: len(got) >= 250, 60), (len(got), p.output())
        assert p.stop(signal.SIGTERM) == 0, p.output()
    finally:
        probe.destroy()
    assert 'stopped by SIGTERM' in p.output()
    g = np.array(got)
    jumps = np.nonzero(np.diff(g) < 0)[0]
    assert len(jumps) >= 2                            # the bag time restarts at each pass
    first = g[: jumps[0] + 1]
    assert len(first) == 100 and np.all(np.diff(first) == 5_000_000)        # 100 blocks of 5 ms
