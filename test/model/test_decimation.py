"""The decimation filter of the single-sample outputs (model/decimation.py) and the published streams' spectra.

Spec (issue 10): passband flat to 0.1 dB up to 0.4 f_p, at least 40 dB
rejection of everything that folds into that passband (f >= 0.6 f_p), linear
phase so that a stamp names one instant.  Checked here on a frequency grid
ten times denser than the design's, against a plain convolution, and on the
streams the integrator produces (the node's and ``bag simulate``'s code): in
every band of the passband the decimated stream's power equals the full-rate
truth's within what the spec allows, ripple plus the folded power times the
rejection, and the every-tenth-knot stream that the suite published before
misses it by orders of magnitude.
"""
import numpy as np
import pytest
import scipy.signal

from ros2_tire_ride.model.decimation import PASSBAND, REJECTION_DB, RIPPLE_DB, STOPBAND, StreamingDecimator, design
from ros2_tire_ride.model.hybrid import HybridModel
from ros2_tire_ride.model.integrator import RideIntegrator
from ros2_tire_ride.model.parameters import load_parameter_file
from ros2_tire_ride.nodes.road_profile import build_road

from support import CONFIG


@pytest.mark.parametrize('fs,ratio', [(2000.0, 10), (1000.0, 5), (4000.0, 8)])
def test_design_meets_the_spec_on_a_dense_grid(fs, ratio):
    fir = design(fs, ratio)
    fp = fs / ratio
    f = np.linspace(0, fs / 2, 200_001)
    H = scipy.signal.freqz(fir.taps, worN=f, fs=fs)[1]
    a = np.abs(H)
    assert np.max(np.abs(20 * np.log10(a[f <= PASSBAND * fp]))) <= RIPPLE_DB
    assert -20 * np.log10(a[f >= STOPBAND * fp].max()) >= REJECTION_DB
    # linear phase: symmetric taps, odd length, the group delay D knots at every frequency
    assert fir.taps.size % 2 == 1 and np.allclose(fir.taps, fir.taps[::-1], atol=0)
    w, gd = scipy.signal.group_delay((fir.taps, [1.0]), w=np.linspace(0.01, PASSBAND * fp, 50), fs=fs)
    np.testing.assert_allclose(gd, fir.delay, atol=1e-6)
    # the default: 105 taps, 26 ms; two taps fewer the spec is not met with the design's weights
    if (fs, ratio) == (2000.0, 10):
        assert fir.taps.size == 105 and fir.delay_s == pytest.approx(0.026)
        short = scipy.signal.remez(fir.taps.size - 2, [0, PASSBAND * fp, STOPBAND * fp, fs / 2], [1, 0],
                                   weight=[1, (10 ** (RIPPLE_DB / 20) - 1) / 10 ** (-(REJECTION_DB + 0.5) / 20)],
                                   fs=fs)
        a2 = np.abs(scipy.signal.freqz(short, worN=f, fs=fs)[1])
        assert (np.max(np.abs(20 * np.log10(a2[f <= PASSBAND * fp]))) > RIPPLE_DB - 0.005
                or -20 * np.log10(a2[f >= STOPBAND * fp].max()) < REJECTION_DB + 0.5)


def test_no_filter_without_decimation():
    fir = design(2000.0, 1)
    assert fir.taps.tolist() == [1.0] and fir.delay == 0


@pytest.mark.parametrize('phase', [0, 3, 9])
def test_streaming_equals_one_convolution_whatever_the_blocks(phase):
    fir = design(2000.0, 10)
    D = fir.delay
    x = np.random.default_rng(1).standard_normal((5000, 3))
    xp = np.concatenate([np.repeat(x[:1], D, axis=0), x])          # constant past at the first value
    ref = np.stack([np.convolve(xp[:, j], fir.taps, mode='valid') for j in range(3)], axis=1)
    dec = StreamingDecimator(fir, 3)
    dec.reset(phase)
    rng = np.random.default_rng(2)
    idx, val, pos = [], [], 0
    while pos < x.shape[0]:
        n = int(rng.integers(1, 40))
        i, v = dec.push(x[pos:pos + n])
        idx += i.tolist()
        val += list(v)
        pos += n
    idx = np.array(idx)
    assert np.all((idx + phase) % 10 == 0) and idx[-1] + D <= x.shape[0] - 1 < idx[-1] + D + 10
    np.testing.assert_allclose(np.array(val), ref[idx], rtol=0, atol=1e-14)
    whole = StreamingDecimator(fir, 3)           # bit for bit what one push of the stream gives (the node's
    whole.reset(phase)                           # blocks of 10 knots against bag simulate's batches)
    i1, v1 = whole.push(x)
    np.testing.assert_array_equal(i1, idx)
    np.testing.assert_array_equal(v1, np.array(val))


BANDS = [(0.2, 2.0), (2.0, 5.0), (5.0, 10.0), (10.0, 18.0), (18.0, 30.0), (30.0, 40.0), (40.0, 60.0), (60.0, 80.0)]


def _band(f, p, lo, hi):
    m = (f >= lo) & (f < hi)
    return np.trapezoid(p[m], f[m])


@pytest.fixture(scope='module')
def streams():
    """120 s over the suite's road at 19.2 m/s: full-rate knots, decimated samples, every tenth knot."""
    values = load_parameter_file(CONFIG)
    road = build_road(values)
    x = 19.2 * np.arange(120_000) / 1000.0
    z, slope = road.evaluate(x)
    integ = RideIntegrator(HybridModel.from_values(values, 19.2), 2000.0, 200.0)
    res = integ.push(1_000_000_000 + np.arange(x.size) * 1_000_000, z, 19.2 * slope, 19.2, period=1e-3, sequence=0)
    full = np.concatenate([b.y for b in res.blocks])
    dec = np.array([s.y for s in res.samples])
    return integ, full, dec, full[::10]


@pytest.mark.parametrize('name', ['T_z', 'T_x', 'a_s', 'Z_s', 'Z_u', 'X_u'])
def test_decimated_stream_has_the_truths_power_in_every_band(streams, name):
    integ, full, dec, naive = streams
    j = integ.names.index(name)
    fs, fp = 2000.0, 200.0
    f1, p1 = scipy.signal.welch(full[:, j], fs=fs, nperseg=16384)      # the same 8.2 s segments for both
    f2, p2 = scipy.signal.welch(dec[:, j], fs=fp, nperseg=1638)
    f3, p3 = scipy.signal.welch(naive[:, j], fs=fp, nperseg=1638)
    ripple = 10 ** (2 * RIPPLE_DB / 20) - 1
    leak = 10 ** (-REJECTION_DB / 10)
    worst_naive = 0.0
    for lo, hi in BANDS:
        truth = _band(f1, p1, lo, hi)
        # power of the truth at every frequency that folds into [lo, hi) at fp
        folded = sum(_band(f1, p1, k * fp + s * lo, k * fp + s * hi) if s > 0 else
                     _band(f1, p1, k * fp - hi, k * fp - lo) for k in range(1, 6) for s in (1, -1))
        bound = ripple + leak * folded / truth + 0.01          # + 1 %: the two Welch estimates' own difference
        ratio = _band(f2, p2, lo, hi) / truth
        assert abs(ratio - 1) <= bound, (name, lo, hi, ratio, bound)
        worst_naive = max(worst_naive, abs(_band(f3, p3, lo, hi) / truth - 1))
    if name in ('T_x', 'T_z'):
        # the old stream: every tenth knot, folded power in full (T_x: x 600 at 5-18 Hz, T_z: x 3 at 30-40 Hz)
        assert worst_naive > 1.0, worst_naive


def test_full_rate_stream_is_every_knot(streams):
    """120 s of road at 1 kHz: knots 0 .. 239998 at 2 kHz; the blocks hold all of them up to the last
    output knot (the last period is unfinished), the decimated samples one per output period, for the
    instants D knots before each output knot up to that last one (8, 18, .. at D = 52)."""
    integ, full, dec, _ = streams
    last = 2 * (120_000 - 1)
    D = integ.fir.delay
    assert full.shape[0] == last // 10 * 10 + 1
    assert dec.shape[0] == np.arange((-D) % 10, last // 10 * 10 - D + 1, 10).size
