"""Road roughness in the running suite: spectral_analysis_node's road/roughness against model/roughness.py.

The node takes road/profile (as the road publisher sends it: blocks of 5
samples at 1 kHz, 19.2 m/s, 19.2 mm apart), resamples it at 25 mm and
publishes the IRI of every completed 100-m segment.  The offline reference
is :func:`ros2_tire_ride.model.roughness.profile_roughness` on the same
samples (``force_resample``: the node resamples every stream), so the
segments must agree to rounding (1e-9), not to a statistical tolerance.
No test depends on wall-clock speed: the probe waits for counts (bursts stay
below the 1000-message queues), and under the road publisher's clock the
probe is a lockstep consumer, so the clock waits for it too.
"""
import math
import re

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray

from ros2_tire_ride.model import roughness as R
from ros2_tire_ride.model.parameters import load_parameter_file
from ros2_tire_ride.model.road import iso8608_road, synthesize_road
from ros2_tire_ride.model.road_events import road_from_values
from ros2_tire_ride.nodes.common import ROAD_TOPIC, ROUGHNESS_TOPIC, STREAM_QOS
from ros2_tire_ride_msgs.msg import RoadProfile, RoadRoughness

from ros_helpers import CONFIG, NodeProcess, Probe

pytestmark = pytest.mark.ros

FS = 1000.0
N_BLOCK = 5
V = 19.2
DX = 0.025
T0 = 2_000_000_000
K = R.base_samples(DX)


def stamp(m):
    return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec


def road_status(got):
    """The latest road/profile input status of the spectral node (second in its DiagnosticArray)."""
    for arr in reversed(got['diag']):
        names = [st.name for st in arr.status]
        if 'spectral_analysis_node: road/profile input' in names:
            assert names[0] == 'spectral_analysis_node: ride/state input'       # ride/state stays first
            st = arr.status[names.index('spectral_analysis_node: road/profile input')]
            return {kv.key: kv.value for kv in st.values}
    return {}


def road_block(k0, x, z, seq=None):
    m = RoadProfile()
    m.header.frame_id = 'road'
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(T0 + k0 * 1_000_000, 1_000_000_000)
    m.sample_period, m.sequence, m.speed = 1 / FS, k0 if seq is None else seq, V
    m.distance = np.asarray(x[k0:k0 + N_BLOCK], float)
    m.elevation = np.asarray(z[k0:k0 + N_BLOCK], float)
    m.elevation_rate = np.zeros(len(m.distance))
    return m


def expected_segments(x, z):
    """Offline: model/roughness.py on the samples the node kept, resampled at 25 mm."""
    ref = R.profile_roughness(x, z, 100.0, resample_dx=DX, force_resample=True, segment_iso=True)
    return ref['segments']


def completing_index(x, seg_end, x0):
    """Index of the sample that completed a segment: the first at or past grid point end + k."""
    need = x0 + (round((seg_end - x0) / DX) + K) * DX
    return int(np.searchsorted(x, need - 1e-9 * DX, side='left'))


def assert_segments_equal(msgs, segs, x, t_ns):
    """road/roughness messages == the offline segments (all but the incomplete last), stamps included."""
    assert len(msgs) == len(segs) - 1 >= 3, (len(msgs), len(segs))
    x0, done = segs[0]['start_m'], 0.0
    for m, s in zip(msgs, segs):
        assert abs(m.segment_start - s['start_m']) <= 1e-9 and abs(m.segment_end - s['end_m']) <= 1e-9
        assert abs(m.iri - s['iri_m_per_km']) <= 1e-9, (m.iri, s['iri_m_per_km'])
        assert m.iso8608_class == s['iso8608_class'] and m.iso8608_class in 'ABCDEFGH'
        assert abs(m.gd_n0 - s['gd_n0_m3']) <= 1e-9 * s['gd_n0_m3']
        done += s['iri_m_per_km'] * (s['end_m'] - s['start_m'])
        assert abs(m.running_distance - (s['end_m'] - x0)) <= 1e-9
        assert abs(m.running_iri - done / (s['end_m'] - x0)) <= 1e-9
        assert m.distance_interval == DX and m.header.frame_id == 'road'
        assert stamp(m) == t_ns[completing_index(x, s['end_m'], x0)]


@pytest.fixture
def spectral(ros):
    proc = NodeProcess('spectral_analysis_node', '-p', 'roughness.segment_length:=100.0')
    probe = Probe('roughness_probe')
    pub = probe.node.create_publisher(RoadProfile, ROAD_TOPIC, STREAM_QOS)
    got = {'rough': [], 'diag': []}
    probe.node.create_subscription(RoadRoughness, ROUGHNESS_TOPIC, got['rough'].append, 100)
    probe.node.create_subscription(DiagnosticArray, '/diagnostics', got['diag'].append, 10)
    assert probe.spin_until(lambda: pub.get_subscription_count() > 0 and road_status(got), 60.0), proc.output()
    yield proc, probe, pub, got
    probe.destroy()
    assert proc.stopped_cleanly(), proc.output()


def test_road_roughness_segments_are_the_offline_iri(spectral):
    proc, probe, pub, got = spectral
    road = synthesize_road(iso8608_road('C'), 2000.0, 0.02, 7, 0.011, 10.0)
    n = 20_000                                            # 20 s at 19.2 m/s: 384 m, three complete segments
    x = 7.0 + V * np.arange(n) / FS
    z = road.elevation(x)
    sent_z = z.copy()
    sent_z[3003] = math.nan                               # dropped and counted
    lost = 9000                                           # this block never arrives: bridged, counted
    blocks = [road_block(k0, x, sent_z) for k0 in range(0, n, N_BLOCK) if k0 != lost]
    sent = 0
    for b0 in range(0, len(blocks), 800):                 # below the 1000-deep queue, whatever the node's speed
        for m in blocks[b0:b0 + 800]:
            pub.publish(m)
            sent += len(m.elevation)
        assert probe.spin_until(lambda: road_status(got).get('received') == str(sent), 60.0), \
            (sent, road_status(got), proc.output())
    assert probe.spin_until(lambda: len(got['rough']) >= 3, 30.0), (len(got['rough']), proc.output())
    probe.spin_for(0.5)
    keep = np.isfinite(sent_z)
    keep[lost:lost + N_BLOCK] = False
    t_ns = T0 + np.arange(n) * 1_000_000
    segs = expected_segments(x[keep], z[keep])
    assert_segments_equal(got['rough'], segs, x[keep], t_ns[keep])
    # the latest values on /diagnostics, beside the counters of the road input
    assert probe.spin_until(lambda: road_status(got).get('segments') == '3', 10.0), road_status(got)
    st, last = road_status(got), got['rough'][-1]
    assert st['lost'] == '5' and st['dropped_nonfinite'] == '1' and st['resets'] == '0', st
    assert float(st['iri_segment_m_per_km']) == last.iri and float(st['iri_running_m_per_km']) == last.running_iri
    assert st['iso8608_class'] == last.iso8608_class and float(st['segment_end_m']) == last.segment_end
    assert st['last_stamp_ns'] == str(T0 + (n - 1) * 1_000_000)
    assert 'road/profile input: lost 5, dropped_nonfinite 1' in proc.output()
    # a distance that goes back (a restarted source): the roughness starts afresh, counted
    pub.publish(road_block(0, x, z, seq=n))
    assert probe.spin_until(lambda: road_status(got).get('resets') == '1', 10.0), road_status(got)
    # a hole: 1e9 m forward (interpolating over it took a 298 GiB array and killed the node) starts afresh
    # too, counted; elevations of 1e308 m, finite but beyond the arithmetic (it crashed the node): refused
    pub.publish(road_block(0, x + 1e9, z, seq=n + N_BLOCK))
    assert probe.spin_until(lambda: road_status(got).get('resets') == '2', 10.0), road_status(got)
    pub.publish(road_block(0, x + 1e9 + 1.0, np.full(n, 1e308), seq=n + 2 * N_BLOCK))
    assert probe.spin_until(lambda: road_status(got).get('dropped_malformed') == str(N_BLOCK), 10.0), \
        road_status(got)
    assert proc.alive(), proc.output()


def test_live_roughness_under_the_road_publishers_clock(ros):
    """The real road publisher drives /clock (lockstep, as fast as the consumers allow) for 30 s of road
    (576 m); the spectral node is its consumer and the probe, which records the road blocks, another."""
    # node-prefixed: rclpy lets the file's road_profile_publisher section win over a plain -p
    road_proc = NodeProcess('road_profile_publisher', *[a for p in (
        'publish_clock:=true', 'clock_rate:=0.0', 'lockstep.consumers:=2', 'end_time:=31.0')
        for a in ('-p', f'road_profile_publisher:{p}')])
    spec_proc = NodeProcess('spectral_analysis_node', '-p', 'use_sim_time:=true')
    probe = Probe('roughness_lockstep_probe')
    road, rough = [], []
    road_sub = probe.node.create_subscription(RoadProfile, ROAD_TOPIC, road.append, STREAM_QOS)
    rough_sub = probe.node.create_subscription(RoadRoughness, ROUGHNESS_TOPIC, rough.append, 100)

    def taken():                      # the probe has taken the road up to its last sample
        if not road:
            return 0
        m = road[-1]
        return stamp(m) + round((len(m.elevation) - 1) * m.sample_period * 1e9)
    probe.join_lockstep([road_sub, rough_sub], taken)
    try:
        assert probe.spin_until(lambda: 'drive ended at 31.000 s' in road_proc.output(), 180.0), \
            (taken(), road_proc.output(), spec_proc.output())
        assert probe.spin_until(lambda: len(rough) >= 5, 10.0), (len(rough), spec_proc.output())
        probe.spin_for(0.5)
        # lossless: every sample from 1.0 s to 31.0 s, in order
        seq = [m.sequence for m in road]
        assert seq[0] == 0 and all(b - a == len(m.elevation) for a, b, m in zip(seq, seq[1:], road))
        x = np.concatenate([m.distance for m in road])
        z = np.concatenate([m.elevation for m in road])
        t_ns = np.concatenate([stamp(m) + np.round(np.arange(len(m.elevation)) * m.sample_period * 1e9).astype(
            np.int64) for m in road])
        assert x.size == 30_001 and t_ns[0] == 1_000_000_000 and t_ns[-1] == 31_000_000_000
        assert x[-1] == pytest.approx(576.0)
        segs = expected_segments(x, z)
        assert len(segs) == 6
        assert_segments_equal(rough, segs, x, t_ns)
        # the publisher's start-up line: IRI of the whole road (20 km at 25 mm) and its ISO 8608 class
        values = load_parameter_file(CONFIG)
        xr = np.arange(800_001) * DX
        zr = road_from_values(values).evaluate(xr)[0]
        line = next(ln for ln in road_proc.output().splitlines() if 'road roughness over 0-20000 m' in ln)
        iri = float(re.search(r'IRI (\S+) m/km', line).group(1))
        assert iri == pytest.approx(R.iri(zr, DX).iri_m_per_km, rel=1e-3), line
        cls = re.search(r'ISO 8608 class (\w)', line).group(1)
        assert cls == R.iso8608_fit(zr, DX)['class'], line
        spread = re.search(r'min (\S+) / median (\S+) / max (\S+) m/km', line).groups()
        lo, med, hi = map(float, spread)
        assert lo <= med <= hi and lo <= iri <= hi, line
    finally:
        probe.destroy()
        assert spec_proc.stopped_cleanly(), spec_proc.output()
        assert road_proc.stopped_cleanly(), road_proc.output()
