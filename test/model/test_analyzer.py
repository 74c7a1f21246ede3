"""RideAnalyzer (model/analyzer.py): the spectral node's and ``bag analyze``'s analysis of the ride stream.

Known signals (sines with whole periods in the window: mean square A^2/2,
Welch peak at the sine's frequency, Parseval), the window of each report
exactly the samples stamped in (t - window, t], reports at the multiples of
the report period whatever the blocks, the same numbers bit for bit however
the stream is cut, and every lost, bridged, dropped or restarted sample
accounted for.
"""
import math

import numpy as np
import pytest

from ros2_tire_ride.model.analyzer import RideAnalyzer
from ros2_tire_ride.model.comfort import weighting_magnitude
from ros2_tire_ride.model.parameters import load_parameter_file
from ros2_tire_ride.model.statistics import SIGNALS

from support import CONFIG

FS = 2000.0
H = 1 / FS
T0 = 2_000_000_000
AMPL = np.array([300.0, 40.0, 2e-3, 1e-5, 0.01, 1.5])         # T_z, T_x, Z_u, X_u, Z_s, a_s
FREQ = np.array([12.0, 31.0, 7.0, 3.0, 1.5, 20.0])             # Hz: whole periods in 2 s


@pytest.fixture
def values():
    v = load_parameter_file(CONFIG)
    v.update({'spectral.window': 2.0, 'spectral.report_rate': 5.0, 'spectral.spectrum_rate': 2.0,
              'spectral.segment_length': 4000})
    return v


def sines(n):
    t = np.arange(n) / FS
    return AMPL * np.sin(2 * np.pi * FREQ * t[:, None] + 0.3)


def feed(an, y, sizes=(10,), speed=19.2, skip=(), start=0):
    """Push y in blocks (sizes cycled); blocks starting at an index in ``skip`` are lost in transport."""
    reports, spectra, pos, i = [], [], 0, 0
    while pos < y.shape[0]:
        n = min(sizes[i % len(sizes)], y.shape[0] - pos)
        i += 1
        if pos not in skip:
            r, s = an.push(T0 + round((start + pos) * H * 1e9), H, y[pos:pos + n], speed, sequence=start + pos)
            reports += r
            spectra += s
        pos += n
    return reports, spectra


def predict(speed):
    return (0.2, 190.0), {**{s: 2.0 * speed for s in SIGNALS}, 'a_w': 0.5}


def test_sines_mean_squares_spectra_and_comfort(values):
    an = RideAnalyzer(values, predict=predict)
    reports, spectra = feed(an, sines(13_000))
    # reports at the multiples of 0.2 s from the first sample (2.0 s) to the last (8.4995 s)
    assert [r.t_ns for r in reports] == [T0 + k * 200_000_000 for k in range(33)]
    full = [r for r in reports if r.t_ns >= T0 + 2_000_000_000]
    assert full and all(r.sample_count == 4000 for r in full)
    for r in full:
        np.testing.assert_allclose(r.mean_squares, AMPL ** 2 / 2, rtol=1e-12)
        assert r.samples_lost == r.samples_bridged == 0 and r.sample_rate == FS
        assert r.predicted_mean_squares.tolist() == [2 * 19.2] * 6 and r.band_hz == (0.2, 190.0)
    # a_w of a sine: |Wk(f)| times its RMS (the digital weighting within 0.6 % of the analog at 2 kHz)
    c = full[-1].comfort
    expected = weighting_magnitude('Wk', [FREQ[5]])[0] * AMPL[5] / math.sqrt(2)
    assert c['a_w'] == pytest.approx(expected, rel=0.01) and c['a_w_predicted'] == 0.5
    assert c['running_rms'] == pytest.approx(expected, rel=0.01) and c['mtvv'] >= c['running_rms']
    assert math.sqrt(2) * 0.99 < c['crest_factor'] < 2.0 and not c['crest_factor_exceeded']
    assert c['comfort_reactions']
    # spectra at the multiples of 0.5 s once a window holds a segment (not at 2.0 s: one sample), up to
    # 8.0 s (8.5 s is not complete: no sample at or after it yet); Welch peaks at the sines, Parseval
    assert [s.t_ns for s in spectra] == [T0 + k * 500_000_000 for k in range(1, 13)]
    sp = spectra[-1]
    for j, name in enumerate(SIGNALS):
        f, p = sp.psd[name]
        assert abs(f[np.argmax(p)] - FREQ[j]) <= FS / sp.segment_length
        assert np.sum(p) * (f[1] - f[0]) == pytest.approx(AMPL[j] ** 2 / 2, rel=0.02)
    assert sp.segment_length == 4000 and sp.averages == 1        # one 2-s segment: whole periods of each sine


def test_window_is_exactly_the_samples_stamped_in_t_minus_window_to_t(values):
    y = np.random.default_rng(3).standard_normal((9000, 6))
    an = RideAnalyzer(values)
    reports, _ = feed(an, y, sizes=(7, 13, 1, 64))
    stamps = T0 + np.round(np.arange(9000) * H * 1e9).astype(np.int64)
    for r in reports:
        inside = (stamps > r.t_ns - 2_000_000_000) & (stamps <= r.t_ns)
        assert r.sample_count == inside.sum()
        np.testing.assert_array_equal(r.mean_squares, np.mean(y[inside] ** 2, axis=0))
        assert math.isnan(r.predicted_mean_squares[0])          # no predictor: NaN, not a made-up number
    at = an.report_at(T0 + 4_623_456_789)                       # any instant after the last sample
    inside = (stamps > T0 + 2_623_456_789) & (stamps <= T0 + 4_623_456_789)
    np.testing.assert_array_equal(at.mean_squares, np.mean(y[inside] ** 2, axis=0))


def test_same_reports_bit_for_bit_however_the_stream_is_cut(values):
    y = sines(9000) + np.random.default_rng(4).standard_normal((9000, 6)) * AMPL * 0.1
    ref, ref_sp = feed(RideAnalyzer(values, predict=predict), y)
    for sizes in ((1,), (3, 11, 97), (9000,)):
        got, got_sp = feed(RideAnalyzer(values, predict=predict), y, sizes)
        assert [r.t_ns for r in got] == [r.t_ns for r in ref]
        for a, b in zip(got, ref):
            assert np.array_equal(a.mean_squares, b.mean_squares) and a.comfort['a_w'] == b.comfort['a_w']
        assert [s.t_ns for s in got_sp] == [s.t_ns for s in ref_sp]
        assert np.array_equal(got_sp[-1].psd['T_z'][1], ref_sp[-1].psd['T_z'][1])


def test_lost_and_bridged_samples_are_said_while_in_the_window(values):
    y = sines(12_000)
    an = RideAnalyzer(values)
    reports, pos = [], 0
    while pos < y.shape[0]:
        if pos not in (3000, 3010):                                  # two blocks lost: 20 samples
            r, _ = an.push(T0 + round(pos * H * 1e9), H, y[pos:pos + 10], 19.2, sequence=pos,
                           bridged=4 if pos == 5000 else 0)
            reports += r
        pos += 10
    assert an.counters.lost == 20
    for r in reports:
        t = (r.t_ns - T0) / 1e9
        assert r.samples_lost == (20 if t - 2.0 < 1.5 <= t else 0), t        # the hole at 1.5 s
        assert r.samples_bridged == (4 if t - 2.0 < 2.5045 <= t else 0), t
        if t - 2.0 < 1.5 <= t:
            assert r.sample_count == min(4000, round(t * FS) + 1) - 20


def test_nonfinite_backwards_and_jumps_back(values):
    y = sines(6000)
    an = RideAnalyzer(values)
    bad = y[100:110].copy()
    bad[3, 2] = math.nan
    bad[5, 5] = 1e200                      # finite, but its fourth power (VDV) is not: a_w was inf for good
    an.push(T0, H, y[:100], 19.2, 0)
    an.push(T0 + 50_000_000, H, bad, 19.2, 100)
    assert an.counters.dropped_nonfinite == 2 and an.counters.received == 108
    an.push(T0 + 54_000_000, H, y[108:114], 19.2, 110)     # 6 samples from 54 ms: 54.0, 54.5 already seen
    assert an.counters.dropped_backwards == 2
    r, _ = an.push(T0 + 57_000_000, H, y[114:4000], 19.2, 116)
    assert all(math.isfinite(r[-1].comfort[k]) for k in ('a_w', 'running_rms', 'mtvv', 'vdv'))
    n_before = an.counters.received
    # a jump back by more than model.max_gap (a looping bag): a fresh start
    reports, _ = an.push(T0 - 2_000_000_000, H, y[:4000], 19.2, 0)
    assert an.counters.resets == 1 and an.counters.received == n_before + 4000
    assert reports[0].t_ns == T0 - 2_000_000_000 and reports[0].sample_count == 1


@pytest.mark.parametrize('period, shape', [(0.0, (10, 6)), (-H, (10, 6)), (math.nan, (10, 6)), (math.inf, (10, 6)),
                                           (1.0, (10, 6)), (1e-6, (10, 6)), (H, (10, 5)), (H, (10,))])
def test_malformed_blocks_are_refused_whole_and_counted(values, period, shape):
    """A sample period no integration rate has (outside 1/100 kHz .. 1/10 Hz, the schema's
    model.integration_rate) or signals not n x 6: refused whole, counted in dropped_malformed, its sequence
    counting (the next block is not lost), the reports after it those of the stream without it."""
    from ros2_tire_ride.model.analyzer import state_fault
    y = sines(6000)
    ref = RideAnalyzer(values)
    want = ref.push(T0, H, y[:3000], 19.2, 0)[0] + ref.push(T0 + 1_505_000_000, H, y[3010:], 19.2, 3010)[0]
    an = RideAnalyzer(values)
    got = an.push(T0, H, y[:3000], 19.2, 0)[0]
    bad = np.zeros(shape)
    assert state_fault(period, bad.shape) is not None
    assert an.push(T0 + 1_500_000_000, period, bad, 19.2, 3000) == ([], [])
    got += an.push(T0 + 1_505_000_000, H, y[3010:], 19.2, 3010)[0]
    assert an.counters.dropped_malformed == 10 and an.counters.lost == 0
    assert [r.t_ns for r in got] == [r.t_ns for r in want]
    assert all(np.array_equal(a.mean_squares, b.mean_squares) for a, b in zip(got, want))
    assert state_fault(H, (10, 6)) is None and state_fault(1e-5, (1, 6)) is None and state_fault(0.1, (0, 6)) is None
    an.refuse_block(T0 + 4_000_000_000, 10, 8000)           # signals of several lengths (the caller's check)
    assert an.counters.dropped_malformed == 20 and an.counters.lost == 8000 - 6000       # samples 6000 .. 7999


def test_a_sequence_jump_the_stamps_leave_no_room_for_is_not_a_loss(values):
    """A source that rebased its sequence (here to 2^64 - 100, which overflowed the uint64 samples_lost of
    ride/statistics and crashed the node): more samples said missing than fit between the stamps, so the
    block is refused whole and counted, nothing is counted lost, and the stream goes on from the new count;
    a jump the stamps do leave room for (a real hole) is still a loss."""
    y = sines(6000)
    an = RideAnalyzer(values)
    reports = an.push(T0, H, y[:3000], 19.2, 0)[0]
    base = 2**64 - 100
    assert an.push(T0 + 1_500_000_000, H, y[3000:3010], 19.2, base) == ([], [])
    for k in range(3010, 5000, 10):
        reports += an.push(T0 + round(k * H * 1e9), H, y[k:k + 10], 19.2, base + k - 3000)[0]
    assert an.counters.dropped_malformed == 10 and an.counters.lost == 0
    assert all(r.samples_lost == 0 for r in reports) and an.counters.received == 4990
    an.push(T0 + round(5020 * H * 1e9), H, y[5020:5030], 19.2, base + 2020)     # samples 5000 .. 5019 missing
    assert an.counters.lost == 20 and an.counters.dropped_malformed == 10
    # the rebased count on a malformed block, and on the very first block (no stamp before to measure by):
    # no loss either; a real hole after it still is one
    an = RideAnalyzer(values)
    an.push(T0, H, y[:10], 19.2, 0)
    an.push(T0 + 5_000_000, 0.0, y[10:20], 19.2, base)                          # sample_period 0: refused
    reports = []
    for k in range(20, 3000, 10):
        reports += an.push(T0 + round(k * H * 1e9), H, y[k:k + 10], 19.2, base + k - 10)[0]
    reports += an.push(T0 + round(3200 * H * 1e9), H, y[3200:5000], 19.2, base + 3190)[0]   # 200 missing
    assert an.counters.lost == 200 and an.counters.dropped_malformed == 10
    assert max(r.samples_lost for r in reports) == 200
    first = RideAnalyzer(values)
    first.refuse_block(T0, 10, 0)
    first.push(T0 + 5_000_000, H, y[10:20], 19.2, base)
    assert first.counters.lost == 0 and first.counters.received == 10


def test_exponential_mean_squares_are_the_recursion(values):
    values['spectral.averaging'] = 'exponential'
    values['spectral.window'] = 0.5
    y = sines(3000)
    reports, _ = feed(RideAnalyzer(values), y, sizes=(10, 3))
    alpha = 1 - math.exp(-H / 0.5)
    m = y[0] ** 2
    k_end = {r.t_ns: round((r.t_ns - T0) * 1e-9 * FS) for r in reports}
    want = {}
    for k in range(1, 3000):
        m = m + alpha * (y[k] ** 2 - m)
        for t, kk in k_end.items():
            if kk == k:
                want[t] = m.copy()
    for r in reports[1:]:
        np.testing.assert_allclose(r.mean_squares, want[r.t_ns], rtol=1e-12)


def test_prediction_follows_speed_changes_beyond_the_tolerance(values):
    asked = []

    def pred(speed):
        asked.append(speed)
        return predict(speed)
    an = RideAnalyzer(values, predict=pred)
    y = sines(3000)
    feed(an, y[:1000], speed=19.2)
    feed(an, y[1000:2000], speed=19.25, start=1000)            # within model.speed_tolerance (0.1 m/s)
    r, _ = feed(an, y[2000:], speed=25.0, start=2000)
    assert set(asked) == {19.2, 25.0} and r[-1].prediction_speed == 25.0 and r[-1].speed == 25.0
