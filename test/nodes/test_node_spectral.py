"""spectral_analysis_node in its own process: mean squares of known signals, reports at stream instants, bad input.

The probe publishes RideState blocks (10 samples at 2 kHz, what the hybrid
node sends) of sines with whole periods in the window; the node's reports
come at the multiples of 1 / report_rate of the stream's own time, whenever
the blocks arrive, so the tests count reports per instant of stream, never
per second of wall time.
"""
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray

from ros2_tire_ride.model.analyzer import RideAnalyzer
from ros2_tire_ride.model.comfort import weighting_magnitude
from ros2_tire_ride.model.parameters import load_parameter_file
from ros2_tire_ride.model.statistics import SIGNALS
from ros2_tire_ride.nodes.common import COMFORT_TOPIC, REPORT_QOS, SPECTRUM_TOPIC, STATE_TOPIC, STATS_TOPIC, STREAM_QOS
from ros2_tire_ride_msgs.msg import RideComfort, RideState, RideStatistics, Spectrum

from ros_helpers import CONFIG, NodeProcess, Probe, parameter_client, set_parameter

pytestmark = pytest.mark.ros

FS = 2000.0              # model.integration_rate of config/ride.yaml: ride/state carries every knot
N_BLOCK = 10
WINDOW = 2.0             # s: 4000 samples
T0 = 2_000_000_000
PARAMS = {'spectral.window': WINDOW, 'spectral.report_rate': 5.0, 'spectral.spectrum_rate': 2.0,
          'spectral.segment_length': 4000}
FIELDS = ('t_z', 't_x', 'tire_deflection', 'x_u', 'z_s', 'a_s')
AMPL = np.array([300.0, 40.0, 2e-3, 1e-5, 0.01, 1.5])
FREQ = np.array([12.0, 31.0, 7.0, 3.0, 1.5, 20.0])


@pytest.fixture
def node(ros):
    proc = NodeProcess('spectral_analysis_node', *[a for k, v in PARAMS.items() for a in ('-p', f'{k}:={v}')])
    probe = Probe('spectral_probe')
    pub = probe.node.create_publisher(RideState, STATE_TOPIC, STREAM_QOS)
    got = {'stats': [], 'spectra': [], 'comfort': [], 'diag': []}
    probe.node.create_subscription(RideComfort, COMFORT_TOPIC, got['comfort'].append, REPORT_QOS)
    probe.node.create_subscription(RideStatistics, STATS_TOPIC, got['stats'].append, 1000)
    probe.node.create_subscription(Spectrum, SPECTRUM_TOPIC, got['spectra'].append, 1000)
    probe.node.create_subscription(DiagnosticArray, '/diagnostics', got['diag'].append, 10)
    assert probe.spin_until(lambda: pub.get_subscription_count() > 0 and got['diag'], 60.0), proc.output()
    yield proc, probe, pub, got
    probe.destroy()
    assert proc.stopped_cleanly(), proc.output()


def sines(n):
    t = np.arange(n) / FS
    return AMPL * np.sin(2 * np.pi * FREQ * t[:, None] + 0.3)


def block(k0, y, seq=None, speed=19.2):
    m = RideState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(T0 + round(k0 * 1e9 / FS), 1_000_000_000)
    m.sample_period, m.sequence, m.speed, m.road_speed = 1 / FS, k0 if seq is None else seq, speed, speed
    for j, f in enumerate(FIELDS):
        setattr(m, f, np.asarray(y[k0:k0 + N_BLOCK, j], float))
    return m


def send(probe, pub, got, y, skip=(), extra=None):
    """Publish y in blocks, 100 at a time: each batch waits for the report of its last instant, so the
    node's keep-last-1000 subscription never holds more than a batch (nothing depends on its speed)."""
    extra = extra or {}
    for c0 in range(0, y.shape[0], 100 * N_BLOCK):
        for k0 in range(c0, min(c0 + 100 * N_BLOCK, y.shape[0]), N_BLOCK):
            if k0 not in skip:
                pub.publish(block(k0, y))
            if k0 in extra:
                pub.publish(extra[k0])
        t_ns = T0 + round((min(c0 + 100 * N_BLOCK, y.shape[0]) - 1) * 1e9 / FS)
        want = t_ns - t_ns % 200_000_000
        assert probe.spin_until(lambda: got['stats'] and stamp(got['stats'][-1]) >= want - 200_000_000, 60.0), \
            (want, len(got['stats']))


def counters(got):
    for arr in reversed(got['diag']):
        for st in arr.status:
            return {kv.key: kv.value for kv in st.values}
    return {}


def stamp(m):
    return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec


def test_mean_squares_of_sines_reports_at_stream_instants_and_comfort(node):
    proc, probe, pub, got = node
    y = sines(12_000)                                     # 6 s of stream, 3 windows
    send(probe, pub, got, y)
    # one report per 0.2 s of stream from 2.0 to 7.8 s (7.995 s is the last sample): 30, whatever the timing
    # ride/comfort too (published after each report, on its own topic; keep-last 10: waited for by its last
    # stamp): the wait covers every stream asserted below, the short spin after it only catches extras
    last = T0 + 29 * 200_000_000
    assert probe.spin_until(lambda: len(got['stats']) >= 30 and len(got['spectra']) >= 6 * 11 and got['comfort']
                            and stamp(got['comfort'][-1]) == last, 60.0), (len(got['stats']), proc.output())
    probe.spin_for(0.3)
    assert [stamp(s) for s in got['stats']] == [T0 + k * 200_000_000 for k in range(30)]
    s = got['stats'][-1]
    assert s.signal_names == list(SIGNALS) and s.sample_count == 4000 and s.sample_rate == FS
    assert s.samples_lost == 0 and s.samples_bridged == 0
    # whole periods in the 2 s window: the mean square is A^2/2
    np.testing.assert_allclose(s.mean_squares, AMPL ** 2 / 2, rtol=1e-9)
    np.testing.assert_allclose(s.rms, AMPL / math.sqrt(2), rtol=1e-9)
    # the prediction for the speed in the blocks, over the road band at that speed
    assert s.speed == pytest.approx(19.2) and all(p > 0 for p in s.predicted_mean_squares)
    assert s.band_min_hz == pytest.approx(0.192) and s.band_max_hz == pytest.approx(192.0)
    # exactly the offline analyzer's reports (bag analyze runs the same code)
    values = load_parameter_file(CONFIG)
    values.update(PARAMS)
    an = RideAnalyzer(values)
    ref = []
    for k0 in range(0, y.shape[0], N_BLOCK):
        ref += an.push(T0 + round(k0 * 1e9 / FS), 1 / FS, y[k0:k0 + N_BLOCK], 19.2, k0)[0]
    assert [list(r.mean_squares) for r in ref] == [list(m.mean_squares) for m in got['stats']]
    by_sig = {sp.signal: sp for sp in got['spectra'][-6:]}
    for j, name in enumerate(SIGNALS):
        sp = by_sig[name]
        f, p = np.array(sp.frequency), np.array(sp.psd)
        assert abs(f[np.argmax(p)] - FREQ[j]) <= FS / sp.segment_length
        # Parseval: one Hann-windowed 2-s segment of whole periods integrates to the mean square
        assert np.sum(p) * (f[1] - f[0]) == pytest.approx(AMPL[j] ** 2 / 2, rel=0.02)
        assert sp.sample_rate == FS and sp.averages == 1 and stamp(sp) == T0 + 5_500_000_000
    # ISO 2631-1: a_w of a sine is |Wk(f)| times its RMS
    c = got['comfort'][-1]
    expected = weighting_magnitude('Wk', [FREQ[5]])[0] * AMPL[5] / math.sqrt(2)
    assert c.weighting == 'Wk' and c.a_w == pytest.approx(expected, rel=0.01) and stamp(c) == stamp(s)
    assert math.sqrt(2) * 0.99 < c.crest_factor < 2.0 and not c.crest_factor_exceeded
    assert c.running_rms == pytest.approx(expected, rel=0.01) and c.mtvv >= c.running_rms
    assert math.isfinite(c.a_w_predicted) and c.a_w_predicted > 0 and c.comfort_reactions


def test_bad_and_lost_blocks_are_dropped_counted_and_reported(node):
    proc, probe, pub, got = node
    y = sines(8000)
    bad = y.copy()
    bad[105, 0] = bad[106, 0] = math.nan
    send(probe, pub, got, bad, skip=(3000, 3010), extra={500: block(400, y, seq=510)})
    # (two blocks lost on the way: 20 samples; a block 50 ms back: dropped as backwards)
    assert probe.spin_until(lambda: counters(got).get('dropped_nonfinite') == '2' and
                            counters(got).get('dropped_backwards') == '10' and
                            counters(got).get('lost') == '20', 30.0), counters(got)
    assert probe.spin_until(lambda: len(got['stats']) >= 20, 30.0)
    for s in got['stats']:
        t = (stamp(s) - T0) * 1e-9
        assert s.samples_lost == (20 if t - WINDOW < 1.5 <= t else 0), t       # the hole at 1.5 s
        assert all(math.isfinite(x) for x in s.mean_squares)
    assert proc.alive()


def test_malformed_blocks_are_refused_whole_and_the_node_goes_on(node):
    """A block with sample_period 0 and one whose t_x has 9 samples of 10 (both crashed the node before):
    each refused whole and counted (dropped_malformed 20, /diagnostics WARN), their sequence counting
    (nothing lost), the reports after them those of the stream without their 20 samples."""
    proc, probe, pub, got = node
    y = sines(6000)
    zero = block(2000, y)
    zero.sample_period = 0.0
    short = block(2010, y)
    short.t_x = short.t_x[:9]
    send(probe, pub, got, y, skip=(2000, 2010), extra={2000: zero, 2010: short})
    assert probe.spin_until(lambda: counters(got).get('dropped_malformed') == '20', 30.0), counters(got)
    assert counters(got).get('lost') == '0' and any(st.level == st.WARN for a in got['diag'] for st in a.status)
    refused = T0 + np.arange(2000, 2020) * 500_000                   # the stamps of the refused samples
    holes = 0
    for s in got['stats']:
        t, t_ns = (stamp(s) - T0) * 1e-9, stamp(s)
        gone = int(np.count_nonzero((refused > t_ns - WINDOW * 1e9) & (refused <= t_ns)))   # in (t - window, t]
        holes += gone > 0
        assert s.samples_lost == 0
        assert s.sample_count == min(4000, round(t * FS) + 1) - gone, t
    assert holes >= 9                                               # 1.0 .. 3.0 s at 5 Hz
    assert proc.alive()


def test_refused_parameters(node):
    proc, probe, *_ = node
    client = parameter_client(probe, 'spectral_analysis_node')
    r = set_parameter(probe, client, 'spectral.window', 0.0005)   # < 2 samples at 2 kHz
    assert not r.successful and 'spectral.window' in r.reason
    r = set_parameter(probe, client, 'spectral.averaging', 'median')
    assert not r.successful and 'sliding' in r.reason
    r = set_parameter(probe, client, 'spectral.averaging', 'exponential')
    assert r.successful
    assert proc.alive()
