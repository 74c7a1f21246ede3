"""RideIntegrator (model/integrator.py): blocks on the absolute output grid, input accounting, swaps.

The integrator is the engine of the hybrid-model node and of ``tire-ride bag
simulate``; the node tests check it through DDS, these check its contract
directly: full-rate blocks holding the knots of (T - P, T] for the output
knots T whatever the first stamp, the same results however the road is cut
into messages, every lost, dropped or bridged sample counted, restarts that
lose nothing, decimated samples equal to the FIR of the full-rate stream, and
a swap to the same model that changes nothing.
"""
import math

import numpy as np
import pytest

from ros2_tire_ride.model.hybrid import HybridModel
from ros2_tire_ride.model.integrator import RideIntegrator
from ros2_tire_ride.model.parameters import load_parameter_file
from ros2_tire_ride.model.road import road_psd_from_model, sample_at_speed, synthesize_road

from support import CONFIG

SPEED = 19.2
WALL_NS = 1_765_000_000_000_000_000     # a wall-clock stamp, 2025-12: q = T / h ~ 3.5e12
P_NS = 5_000_000                        # 1 / publish_rate of config/ride.yaml
H_NS = 500_000                          # 1 / integration_rate
MS = 1_000_000


@pytest.fixture(scope='module')
def values():
    v = load_parameter_file(CONFIG)
    assert v['model.publish_rate'] == 200.0 and v['model.integration_rate'] == 2000.0
    return v


@pytest.fixture(scope='module')
def model(values):
    return HybridModel.from_values(values, SPEED)


@pytest.fixture(scope='module')
def road():
    r = synthesize_road(road_psd_from_model('thesis'), 2000.0, 0.02, 7, 0.01, 10.0)
    return sample_at_speed(r, SPEED, np.arange(4000) * 1e-3)


def integrator(model, values):
    return RideIntegrator(model, values['model.integration_rate'], values['model.publish_rate'],
                          values['model.max_gap'])


def run(integ, road, t0_ns, n, sizes=(5,), first=0, period_ns=MS):
    """Feed samples first..first+n-1 in blocks of ``sizes`` (cycled); returns (blocks, samples)."""
    z, zd = road
    blocks, samples = [], []
    pos, i = 0, 0
    while pos < n:
        m = min(sizes[i % len(sizes)], n - pos)
        i += 1
        res = integ.push_block(t0_ns + pos * period_ns, period_ns * 1e-9, z[first + pos:first + pos + m],
                               zd[first + pos:first + pos + m], SPEED, sequence=pos)
        blocks += res.blocks
        samples += res.samples
        pos += m
    return blocks, samples


def knots(blocks):
    return np.concatenate([b.stamps_ns() for b in blocks]), np.concatenate([b.y for b in blocks])


@pytest.mark.parametrize('offset_ns', [0, 1 * MS, 3 * MS, 4 * MS])
def test_blocks_hold_the_knots_of_each_output_period(model, values, road, offset_ns):
    """First stamp 0..4 ms past a multiple of 5 ms: every block ends at a multiple, knots 0.5 ms apart."""
    blocks, _ = run(integrator(model, values), road, WALL_NS + offset_ns, 1000)
    ends = np.array([b.stamps_ns()[-1] for b in blocks])
    assert np.all(ends % P_NS == 0) and np.all(np.diff(ends) == P_NS)
    t, _ = knots(blocks)
    assert np.all(np.diff(t) == H_NS) and t[0] == WALL_NS + offset_ns      # every knot, once, from the first
    # the first block: from the first knot to the first multiple at or after it (a lone knot if on one)
    assert all(b.n == 10 for b in blocks[1:]) and blocks[0].n == (-offset_ns) % P_NS // H_NS + 1
    assert [b.sequence for b in blocks] == list(np.cumsum([0] + [b.n for b in blocks[:-1]]))
    # the last multiple up to the last stamp (999 ms later) ends the last complete block
    last = WALL_NS + offset_ns + 999 * MS
    assert ends[-1] == last - last % P_NS


def test_stamps_off_the_integration_grid_end_blocks_at_the_last_knot_before_each_multiple(model, values, road):
    """Road stamps 0.3 ms off the 0.5 ms knots: the output knot is the last one before each multiple."""
    blocks, samples = run(integrator(model, values), road, WALL_NS + 300_000, 1000)
    ends = np.array([b.stamps_ns()[-1] for b in blocks])
    assert np.all(np.diff(ends) == P_NS) and np.all((-ends) % P_NS == 200_000)
    # each decimated instant is D knots before an output knot: its filter window ends with a block
    D = integrator(model, values).fir.delay
    assert np.all((-(np.array([s.t_ns for s in samples]) + D * H_NS)) % P_NS == 200_000)


def test_results_do_not_depend_on_how_the_road_is_cut(model, values, road):
    """Blocks of 5 (the node), of 1 (a sample-by-sample source), uneven cuts and one long block:
    the same knots in the same output blocks, equal to rounding."""
    ref_b, ref_s = run(integrator(model, values), road, WALL_NS, 3000)
    t_ref, y_ref = knots(ref_b)
    scale = np.abs(y_ref).max(axis=0)
    for sizes in ((1,), (3, 7, 1, 13, 200), (3000,)):
        b, s = run(integrator(model, values), road, WALL_NS, 3000, sizes)
        t, y = knots(b)
        assert [x.n for x in b] == [x.n for x in ref_b] and np.array_equal(t, t_ref)
        # same recurrence, other arithmetic order (fused small products vs the chunked lifted simulator)
        assert np.all(np.abs(y - y_ref).max(axis=0) <= 1e-11 * scale), sizes
        assert [x.t_ns for x in s] == [x.t_ns for x in ref_s]


def test_decimated_samples_are_the_fir_of_the_full_rate_stream(model, values, road):
    integ = integrator(model, values)
    blocks, samples = run(integ, road, WALL_NS, 2000)
    blocks += integ.reset().blocks           # the knots of the unfinished period feed the filter too
    t, y = knots(blocks)
    taps, D = integ.fir.taps, integ.fir.delay
    yp = np.concatenate([np.repeat(y[:1], D, axis=0), y])             # constant past: equilibrium start
    for s in samples:
        k = int((s.t_ns - WALL_NS) // H_NS)
        ref = taps @ yp[k:k + 2 * D + 1][::-1]
        np.testing.assert_allclose(s.y, ref, rtol=1e-12, atol=1e-12 * np.abs(y).max())
    st = np.array([s.t_ns for s in samples])
    # each instant is D knots before an output knot (a multiple of P): the sample is complete when that
    # knot's road block is in, and the last one is D knots before the last output knot integrated
    assert np.all((st + D * H_NS) % P_NS == 0) and np.all(np.diff(st) == P_NS)
    assert st[-1] + D * H_NS == t[-1] - t[-1] % P_NS
    assert integ.delay_s == pytest.approx(D / values['model.integration_rate'])


def test_two_integrators_started_apart_share_stamps_and_converge(model, values, road):
    """Four corners started at different samples publish on the same stamps; from equilibrium
    starts on the same road the difference of their outputs decays (the start transient)."""
    a, _ = run(integrator(model, values), road, WALL_NS, 2000)
    b, _ = run(integrator(model, values), road, WALL_NS + 7 * MS, 1993, first=7)
    ta, ya = knots(a)
    tb, yb = knots(b)
    common, ia, ib = np.intersect1d(ta, tb, return_indices=True)
    assert common.size == tb.size
    j = model.output_names.index('Z_s')
    d = ya[ia, j] - yb[ib, j]
    assert np.abs(d[-500:]).max() < np.abs(d[:500]).max() / 5


def test_lost_dropped_and_backwards_samples_are_counted(model, values, road):
    z, zd = road
    integ = integrator(model, values)
    ref = integrator(model, values)
    out, want = [], []
    for k0 in range(0, 100, 5):
        t0 = WALL_NS + k0 * MS
        want += ref.push_block(t0, 1e-3, z[k0:k0 + 5], zd[k0:k0 + 5], SPEED, k0).blocks
        if k0 == 20:       # two samples of this block non-finite: dropped, the others integrated
            zz = z[k0:k0 + 5].copy()
            zz[1] = math.nan
            zzd = zd[k0:k0 + 5].copy()
            zzd[3] = math.inf
            out += integ.push_block(t0, 1e-3, zz, zzd, SPEED, k0).blocks
            continue
        out += integ.push_block(t0, 1e-3, z[k0:k0 + 5], zd[k0:k0 + 5], SPEED, k0).blocks
        if k0 == 40:       # the same block again (a duplicate), then one going back 0.5 ms
            assert integ.push_block(t0, 1e-3, z[k0:k0 + 5], zd[k0:k0 + 5], SPEED, k0).blocks == []
            assert integ.push_block(t0 + 3_500_000, 1e-3, z[k0:k0 + 1], zd[k0:k0 + 1], SPEED, k0 + 5).blocks == []
    c = integ.counters
    assert (c.dropped_nonfinite, c.dropped_backwards, c.resets) == (2, 6, 0)
    assert c.gaps == 2 and c.bridged == 8          # the two holes: 2 ms each, 4 knots bridged in each
    assert sum(b.bridged for b in out) == 8
    # no sample was missing from the sequence (the duplicate restated its own sequence)
    assert c.lost == 0 and c.samples == 98
    t_out, y_out = knots(out)
    t_ref, y_ref = knots(want)
    assert np.array_equal(t_out, t_ref)
    # away from the holes, the outputs converge back to the clean stream's
    assert np.abs(y_out[-20:] - y_ref[-20:]).max() < np.abs(y_ref).max()


def test_sequence_gaps_count_lost_samples_and_the_hole_is_bridged(model, values, road):
    z, zd = road
    integ = integrator(model, values)
    for k0 in range(0, 60, 5):
        if k0 in (20, 25):             # two blocks lost in transport: 10 samples, 10 ms
            continue
        integ.push_block(WALL_NS + k0 * MS, 1e-3, z[k0:k0 + 5], zd[k0:k0 + 5], SPEED, k0)
    c = integ.counters
    assert c.lost == 10 and c.gaps == 1 and c.bridged == 22 and c.resets == 0


def test_long_holes_and_jumps_back_restart_and_flush_the_unfinished_block(model, values, road):
    z, zd = road
    integ = integrator(model, values)
    max_gap_ns = int(values['model.max_gap'] * 1e9)
    res = integ.push_block(WALL_NS, 1e-3, z[:7], zd[:7], SPEED, 0)      # ends 1 ms into a period
    assert [b.n for b in res.blocks] == [1, 10]                          # the start knot, then 0.5 .. 5 ms
    # a hole longer than max_gap: the unfinished period (5.5, 6.0 ms) is emitted, then a new run
    t_far = WALL_NS + 2 * max_gap_ns + 2 * MS                            # 2 ms past a multiple
    res = integ.push_block(t_far, 1e-3, z[7:12], zd[7:12], SPEED, 7)
    assert integ.counters.resets == 1
    assert [b.n for b in res.blocks] == [2, 7]                           # the flushed tail, then t_far .. +3 ms
    assert res.blocks[1].t0_ns == t_far and res.blocks[1].stamps_ns()[-1] == t_far + 3 * MS
    # a jump back by more than max_gap (a looping bag) restarts there too
    res = integ.push_block(WALL_NS, 1e-3, z[:5], zd[:5], SPEED, 0)
    assert integ.counters.resets == 2 and res.blocks[0].t0_ns == t_far + 3 * MS + H_NS
    assert res.blocks[-1].t0_ns == WALL_NS


def test_knot_runs_join_the_blocks_that_continue_each_other(model, values, road):
    """knot_runs (the sensor stream's input, one push per run): the knots of the pushes' RideBlocks in
    order, joined across pushes, cut where a restart leaves a hole; within a run every knot one integration
    step after the one before; RideBlocks.blocks() are the same knots."""
    from ros2_tire_ride.model.integrator import knot_runs
    z, zd = road
    integ = integrator(model, values)
    results = [integ.push_block(WALL_NS, 1e-3, z[:30], zd[:30], SPEED, 0),
               integ.push_block(WALL_NS + 30 * MS, 1e-3, z[30:60], zd[30:60], SPEED, 30)]
    t_far = WALL_NS + 2 * int(values['model.max_gap'] * 1e9)
    results.append(integ.push(t_far + np.arange(40) * MS, z[60:100], zd[60:100], SPEED, period=1e-3,
                              sequence=60))
    blocks = [b for r in results for b in r.blocks]
    batches = [b for r in results for b in r.batches]
    assert integ.counters.resets == 1 and len(blocks) > 15
    assert integ.counters.blocks == len(blocks) == sum(len(b) for b in batches)
    assert [b.sequence for b in blocks] == np.cumsum([0] + [b.n for b in blocks[:-1]]).tolist()
    runs = list(knot_runs(batches))
    assert len(runs) == 2 and runs[1][0] == t_far
    stamps, y = knots(blocks)
    assert np.array_equal(np.concatenate([r[1] for r in runs]), y)
    cut = runs[0][1].shape[0]
    for (t0, _knots, names), ts in zip(runs, (stamps[:cut], stamps[cut:])):
        assert names == blocks[0].names and ts[0] == t0 and np.all(np.diff(ts) == H_NS)
    assert list(knot_runs([])) == []


def test_swap_to_the_same_model_changes_nothing(model, values, road):
    """The physical state carried across a swap maps back to the same modal state."""
    z, zd = road
    a, b = integrator(model, values), integrator(model, values)
    out_a, out_b = [], []
    for k0 in range(0, 600, 5):
        t = WALL_NS + k0 * MS
        out_a += a.push_block(t, 1e-3, z[k0:k0 + 5], zd[k0:k0 + 5], SPEED, k0).blocks
        out_b += b.push_block(t, 1e-3, z[k0:k0 + 5], zd[k0:k0 + 5], SPEED, k0).blocks
        if k0 == 300:
            b.swap(model)
    assert b.counters.swaps == 1
    _, ya = knots(out_a)
    _, yb = knots(out_b)
    scale = np.abs(ya).max(axis=0)
    assert np.all(np.abs(ya - yb).max(axis=0) <= 1e-9 * scale)


@pytest.mark.parametrize('period, n_rate, fault', [
    (1e-3, 3, 'elevation has 5 samples but elevation_rate 3'), (1e-3, 0, 'elevation_rate 0'),
    (math.nan, 5, 'sample_period nan s'), (math.inf, 5, 'sample_period inf s'), (1e300, 5, 'sample_period 1e+300 s'),
    (0.0, 5, 'sample_period 0.0 s'), (-1e-3, 5, 'sample_period -0.001 s'),
])
def test_a_malformed_block_is_refused_whole_and_counted(model, values, road, period, n_rate, fault):
    """Elevation and rate of different lengths, a sample period not in (0, 3600] s: the block changes
    nothing (no restart, no samples taken), its samples are counted in dropped_malformed, its sequence
    still counts (nothing lost), and the valid road after it goes on."""
    from ros2_tire_ride.model.integrator import block_fault
    assert fault in block_fault(period, 5, n_rate)
    assert block_fault(1e-3, 5, 5) is None and block_fault(3600.0, 1, 1) is None
    integ = integrator(model, values)
    run(integ, road, WALL_NS, 200)
    before = integ.counters.as_dict()
    t_next = WALL_NS + 200 * MS
    res = integ.push_block(t_next, period, np.zeros(5), np.zeros(n_rate), SPEED, 200)
    c = integ.counters
    assert res.blocks == [] and res.samples == [] and c.dropped_malformed == 5 and c.messages == before['messages'] + 1
    assert (c.samples, c.resets, c.lost) == (before['samples'], 0, 0) and 'dropped_malformed' in c.LOSS
    run(integ, road, t_next + 5 * MS, 20, first=205)
    assert (c.resets, c.lost, c.gaps) == (0, 0, 1)          # the refused block's 5 ms are a bridged hole
