"""ObserverStream (model/estimator.py): the streaming logic of ride_observer_node and the offline estimate tool.

The reference is :class:`~ros2_tire_ride.model.observer.RideObserver` run on
the measurement matrix (NaN = missing): however the readings are chunked,
interleaved or split, the stream must give its fixed-lag estimates to the
last bit (the same steps on the same floats).  Readings come from
``simulate_ride`` (config/ride.yaml, 19.2 m/s, seeded), stamped from T0 on
the 5 ms grid of the 200 Hz sensors.
"""
import math

import numpy as np
import pytest

from ros2_tire_ride.model.estimator import MISSING_BITS, Estimate, ObserverStream
from ros2_tire_ride.model.observer import RideObserver, build_observer
from ros2_tire_ride.model.parameters import load_parameter_file
from ros2_tire_ride.model.sensors import noise_from_values, simulate_ride

from support import CONFIG

SPEED = 19.2
V2 = 25.6
T0 = 2_000_000_000
P = 5_000_000
LAG = 0.025
L = 5


@pytest.fixture(scope='module')
def values():
    return load_parameter_file(CONFIG)


@pytest.fixture(scope='module')
def truth(values):
    return simulate_ride(values, SPEED, 5.0, sensors=('body', 'hub'), noise=noise_from_values(values), seed=5)


_designs = {}


def design(values, sensors, speed=SPEED):
    key = (sensors, speed)
    if key not in _designs:
        _designs[key] = build_observer(values, speed, sensors=sensors, noise=noise_from_values(values))
    return _designs[key]


def matrix(truth, sensors):
    m = truth.measurements
    return m.values[:, [m.names.index(s) for s in sensors]].copy()


def stream(values, sensors=('body',), lag=LAG, speed=SPEED, **kw):
    s = ObserverStream(values, sensors=sensors, lag=lag, speed=speed, **kw)
    assert s.needs_design() == speed
    assert s.install(design(values, sensors, speed)) == []
    assert s.needs_design() is None
    return s


def reference(values, Y, sensors=('body',), lag=LAG):
    obs = RideObserver(design(values, sensors), lag=lag)
    return obs, obs.run(Y)


def as_arrays(est, names):
    return (np.array([[e.values[n] for n in names] for e in est]),
            np.array([[e.std[n] for n in names] for e in est]))


def assert_equal_to(est, series, rows, lagged=True, k0=0):
    """The estimates ``est`` are rows ``rows`` of the reference run (its first row instant ``k0``), bit for
    bit, stamps included."""
    assert [e.t_ns for e in est] == [T0 + (k0 + k) * P for k in rows]
    v, s = as_arrays(est, series.names)
    np.testing.assert_array_equal(v, (series.lagged if lagged else series.values)[rows])
    if lagged:
        np.testing.assert_array_equal(s, series.lagged_std[rows])
    else:       # (run() takes the std from the output covariance, step() through einsum: rounding apart)
        np.testing.assert_allclose(s, series.std[rows], rtol=1e-12, atol=0)


def feed(s, Y, sensors, order):
    """Push the readings of Y (rows: instants from T0) in one of several orders; the estimates returned."""
    out = []
    N = Y.shape[0]
    if order == 'interleaved':                     # instant by instant, the last sensor first
        for k in range(N):
            for j in reversed(range(len(sensors))):
                out += s.push_reading(sensors[j], T0 + k * P, Y[k, j])
    elif order == 'chunks':                        # 37 instants of one sensor, then of the other
        for c in range(0, N, 37):
            for j, name in enumerate(sensors):
                rows = np.arange(c, min(c + 37, N))
                out += s.push_readings(name, T0 + rows * P, Y[rows, j])
    elif order == 'behind':                        # the last sensor 3 instants behind the first
        for k in range(N + 3):
            if k < N:
                out += s.push_reading(sensors[0], T0 + k * P, Y[k, 0])
            for j in range(1, len(sensors)):
                if 0 <= k - 3 < N:
                    out += s.push_reading(sensors[j], T0 + (k - 3) * P, Y[k - 3, j])
    else:
        raise ValueError(order)
    return out


@pytest.mark.parametrize('order', ['interleaved', 'chunks', 'behind'])
def test_stream_equals_the_observer_on_the_matrix(values, truth, order):
    sensors = ('body', 'hub')
    Y = matrix(truth, sensors)
    s = stream(values, sensors)
    est = feed(s, Y, sensors, order)
    _, ref = reference(values, Y, sensors)
    N = Y.shape[0]
    assert len(est) == N - L and s.counters['estimates'] == N - L and s.counters['instants'] == N
    assert_equal_to(est, ref, np.arange(N - L))
    assert all(isinstance(e, Estimate) and e.lag == LAG and e.speed == SPEED and e.missing == 0 for e in est)
    assert all(math.isfinite(e.nis) for e in est)
    assert s.counters['received_body'] == s.counters['received_hub'] == N
    assert not any(s.counters[k] for k in ObserverStream.LOSS), s.counters
    # the end of the data: the last L instants with the lag they have
    tail = s.flush(tail=True)
    assert [e.t_ns for e in tail] == [T0 + k * P for k in range(N - L, N)]
    assert [round(e.lag / 0.005) for e in tail] == [4, 3, 2, 1, 0]
    np.testing.assert_array_equal(as_arrays(tail, ref.names)[0], ref.lagged[N - L:])


def test_lag_zero_gives_the_filter(values, truth):
    Y = matrix(truth, ('body',))[:400]
    s = stream(values, lag=0.0)
    est = feed(s, Y, ('body',), 'interleaved')
    _, ref = reference(values, Y, lag=0.0)
    assert_equal_to(est, ref, np.arange(400), lagged=False)
    assert all(e.lag == 0.0 for e in est)


def test_a_reading_split_from_its_instant_across_calls(values, truth):
    """hub readings pushed in one call after all body readings of 0.75 s: the body instants wait."""
    sensors = ('body', 'hub')
    Y = matrix(truth, sensors)[:150]
    s = stream(values, sensors)
    k = np.arange(150)
    assert s.push_readings('body', T0 + k * P, Y[:, 0]) == []
    assert s.pending == 150
    est = s.push_readings('hub', T0 + k * P, Y[:, 1])
    _, ref = reference(values, Y, sensors)
    assert_equal_to(est, ref, np.arange(150 - L))


def test_missing_and_nonfinite_readings(values, truth):
    sensors = ('body', 'hub')
    Y = matrix(truth, sensors)[:800]
    sent = Y.copy()
    skip = set(range(100, 105))                    # hub readings never sent
    sent[200, 0] = math.nan                        # sent, not finite
    sent[300, :] = math.inf
    s = stream(values, sensors)
    est = []
    for k in range(800):
        est += s.push_reading('body', T0 + k * P, sent[k, 0])
        if k not in skip:
            est += s.push_reading('hub', T0 + k * P, sent[k, 1])
    Yref = Y.copy()
    Yref[100:105, 1] = math.nan
    Yref[200, 0] = math.nan
    Yref[300, :] = math.nan
    _, ref = reference(values, Yref, sensors)
    assert_equal_to(est, ref, np.arange(800 - L))
    c = s.counters
    assert c['missing'] == 5 and c['dropped_nonfinite'] == 3 and c['gaps'] == 0 and c['resets'] == 0
    # missing bits of the newest step: the estimate of instant k - L comes with instant k's
    bits = {(e.t_ns - T0) // P + L: e.missing for e in est}
    assert all(bits[k] == MISSING_BITS['hub'] for k in skip)
    assert bits[200] == MISSING_BITS['body'] and bits[300] == MISSING_BITS['body'] | MISSING_BITS['hub']
    assert sum(1 for b in bits.values() if b) == 7
    nis = {(e.t_ns - T0) // P + L: e.nis for e in est}
    assert math.isnan(nis[300]) and math.isfinite(nis[200])


def test_gaps_are_predict_only_and_the_std_grows(values, truth):
    Y = matrix(truth, ('body',))[:1000]
    s = stream(values)
    est = []
    for k in range(1000):
        if not 500 <= k < 520:                     # 100 ms without a reading
            est += s.push_reading('body', T0 + k * P, Y[k, 0])
    Yref = Y.copy()
    Yref[500:520] = math.nan
    _, ref = reference(values, Yref)
    assert_equal_to(est, ref, np.arange(1000 - L))     # every instant estimated, the gap's too
    assert s.counters['gaps'] == 20 and s.counters['missing'] == 0 and s.counters['resets'] == 0
    sd = {(e.t_ns - T0) // P: e.std['T_z_lp'] for e in est}
    assert sd[519] > 2 * sd[490] and sd[600] < 1.5 * sd[490], (sd[490], sd[519], sd[600])
    assert all(e.missing == MISSING_BITS['body'] for e in est if 500 <= (e.t_ns - T0) // P + L < 520)


def test_late_offgrid_duplicate_readings_counted(values, truth):
    sensors = ('body', 'hub')
    Y = matrix(truth, sensors)[:300]
    s = stream(values, sensors)
    est = feed(s, Y[:200], sensors, 'interleaved')
    assert s.push_reading('body', T0 + 190 * P, 9.8) == []                 # already processed
    assert s.push_reading('hub', T0 + 200 * P + 3000, 9.8) == []           # 3 us off the grid
    assert s.push_reading('hub', T0 + 200 * P + 800, Y[200, 1]) == []      # within 1 us: on the grid
    assert s.push_reading('hub', T0 + 200 * P, 1e6) == []                  # second reading for instant 200
    # an instant no builtin_interfaces/Time carries (sec 2^31 - 1 rounds up to 2^31 s: the node crashed
    # publishing its estimate) is off the grid too, and takes nothing from the run
    assert s.push_reading('body', (2**31 - 1) * 10**9 + 999_999_999, 9.8) == []
    # 1e20 m/s^2 on the hub: no accelerometer reads that (it kept the estimates off for seconds, 1e308 made
    # them NaN for good): refused as the instant's missing hub reading, counted
    hub_at_205 = Y[205, 1]
    Y[205, 1] = 1e20
    est += s.push_reading('body', T0 + 200 * P, Y[200, 0])
    est += feed_from(s, Y, sensors, 201)
    c = s.counters
    assert c['dropped_late'] == 1 and c['dropped_offgrid'] == 2 and c['dropped_duplicate'] == 1
    assert c['resets'] == 0 and c['dropped_range'] == 1
    Y[205, 1] = math.nan                                                   # the reference: that reading missing
    _, ref = reference(values, Y, sensors)
    Y[205, 1] = hub_at_205
    assert_equal_to(est, ref, np.arange(300 - L))


def feed_from(s, Y, sensors, k0):
    out = []
    for k in range(k0, Y.shape[0]):
        for j, name in enumerate(sensors):
            out += s.push_reading(name, T0 + k * P, Y[k, j])
    return out


def test_a_stamp_going_back_restarts_the_filter(values, truth):
    """A bag loop: after 3 s the stamps start again from T0 (more than model.max_gap back)."""
    Y = matrix(truth, ('body',))
    first, again = Y[:600], Y[600:900]
    s = stream(values)
    est1 = feed(s, first, ('body',), 'interleaved')
    est2 = feed(s, again, ('body',), 'interleaved')
    assert s.counters['resets'] == 1 and s.counters['dropped_late'] == 0
    obs1, ref1 = reference(values, first)
    idx, yv, _ = obs1._lag_pending()              # what the first run's fixed lag held at its end
    assert_equal_to(est1, ref1, np.arange(600 - L))
    tail, rest = est2[:L], est2[L:]
    assert [e.t_ns for e in tail] == [T0 + k * P for k in idx]
    np.testing.assert_array_equal(as_arrays(tail, ref1.names)[0], yv)
    assert [round(e.lag / 0.005) for e in tail] == [4, 3, 2, 1, 0]
    _, ref2 = reference(values, again)            # then a fresh filter from the prior
    assert_equal_to(rest, ref2, np.arange(300 - L))


def test_a_long_hole_restarts_and_every_instant_is_estimated_once(values, truth):
    Y = matrix(truth, ('body',))
    s = stream(values)
    est = []
    keep = [k for k in range(1000) if not 400 <= k < 700]       # 1.5 s hole: more than model.max_gap
    for k in keep:
        est += s.push_reading('body', T0 + k * P, Y[k, 0])
    est += s.flush(tail=True)
    assert s.counters['resets'] == 1 and s.counters['gaps'] == 0
    assert [e.t_ns for e in est] == [T0 + k * P for k in keep]
    _, ref2 = reference(values, Y[700:1000])
    assert_equal_to(est[400:-L], ref2, np.arange(300 - L), k0=700)


@pytest.mark.parametrize('offset', [1000, -600, 201])
def test_a_lone_outlier_stamp_is_dropped_and_changes_nothing(values, truth, offset):
    """One body reading stamped 5 s ahead, 3 s back, or just past model.max_gap (1 s = 200 instants) ahead,
    amid two sensors' readings: held until the body's next reading shows the stream went on without it,
    then dropped and counted; no restart, nothing missing, every estimate the reference run's."""
    sensors = ('body', 'hub')
    Y = matrix(truth, sensors)[:800]
    s = stream(values, sensors=sensors)
    est = []
    for k in range(800):
        if k == 400:
            est += s.push_reading('hub', T0 + k * P, Y[k, 1])       # the hub first: the outlier sits between
            est += s.push_reading('body', T0 + (k + offset) * P, 0.5)
            est += s.push_reading('body', T0 + k * P, Y[k, 0])
            continue
        for j, name in enumerate(sensors):
            est += s.push_reading(name, T0 + k * P, Y[k, j])
    # a last one ahead that nothing confirms before the data end
    est += s.push_reading('hub', T0 + 2000 * P, 0.5)
    est += s.flush(tail=True)
    c = s.counters
    assert c['dropped_outlier'] == 2 and c['resets'] == 0 and c['missing'] == 0 and c['dropped_late'] == 0
    _, ref = reference(values, Y, sensors)
    assert_equal_to(est[:800 - L], ref, np.arange(800 - L))
    assert [e.t_ns for e in est[800 - L:]] == [T0 + k * P for k in range(800 - L, 800)]    # the lag's tail


def speed_change_reference(values, Y, k_change):
    d1, d2 = design(values, ('body',)), design(values, ('body',), V2)
    obs = RideObserver(d1, lag=LAG)
    r1 = obs.run(Y[:k_change])
    idx, yv, _ = obs._lag_pending()
    obs.swap(d2)
    r2 = obs.run(Y[k_change:])
    return r1, (idx, yv), r2


def test_speed_change_held_for_the_design_swaps_at_the_first_instant_at_the_new_speed(values, truth):
    Y = matrix(truth, ('body',))[:800]
    s = stream(values, hold_for_design=True)
    assert s.push_speed(T0 + 400 * P, V2) == []           # ahead of the readings, as road blocks come
    est = feed(s, Y, ('body',), 'interleaved')
    assert len(est) == 400 - L and s.holding and s.pending == 400
    assert s.needs_design() == V2 and s.last_ns == T0 + 399 * P
    d2 = s.build(V2)
    assert d2.speed == V2
    est += s.install(d2)
    assert s.counters['swaps'] == 1 and not s.holding and s.needs_design() is None
    r1, (idx, yv), r2 = speed_change_reference(values, Y, 400)
    assert [e.t_ns for e in est] == [T0 + k * P for k in range(800 - L)]
    assert_equal_to(est[:400 - L], r1, np.arange(400 - L))
    np.testing.assert_array_equal(as_arrays(est[400 - L:400], r1.names)[0], yv)     # the tail, lag < 25 ms
    assert list(idx) == list(range(400 - L, 400))
    np.testing.assert_allclose(as_arrays(est[400:], r2.names)[0], r2.lagged[:400 - L], rtol=0, atol=1e-12)
    assert all(e.speed == SPEED for e in est[:400]) and all(e.speed == V2 for e in est[400:])
    # the synchronous form (the offline tool) gives the same numbers
    s2 = ObserverStream(values, sensors=('body',), lag=LAG, speed=SPEED, hold_for_design=True, auto_build=True)
    s2.push_speed(T0 + 400 * P, V2)
    est2 = feed(s2, Y, ('body',), 'chunks')
    assert s2.counters['swaps'] == 1
    np.testing.assert_allclose(as_arrays(est2, r2.names)[0], as_arrays(est, r2.names)[0], rtol=0, atol=1e-9)


def test_readings_that_overtake_their_speed_wait_for_it(values, truth):
    """wait_for_speed (a node under simulated time: readings and speed on other topics): readings that
    arrive before the speed message of their instant, here the change to V2 at instant 400, give the
    estimates of the readings in stamp order; without it the swap comes where the message arrived."""
    Y = matrix(truth, ('body',))[:800]
    speeds = [(T0 + k * P, SPEED if k < 400 else V2) for k in range(0, 800, 4)]     # odometry every 20 ms

    def run(wait, overtake):
        s = ObserverStream(values, sensors=('body',), lag=LAG, hold_for_design=True, auto_build=True,
                           wait_for_speed=wait)
        out, pending = [], list(speeds)
        for k in range(800):
            t = T0 + k * P
            late = overtake and 400 <= k < 440          # these speeds come 40 readings after their instant
            while pending and pending[0][0] <= (t - 40 * P if late else t):
                out += s.push_speed(*pending.pop(0))
            out += s.push_reading('body', t, Y[k, 0])
        for sp in pending:
            out += s.push_speed(*sp)
        return s, out + s.flush(tail=True)

    s_ref, ref = run(True, False)
    s_wait, got = run(True, True)
    assert s_ref.counters['swaps'] == s_wait.counters['swaps'] == 1
    assert [e.t_ns for e in got] == [e.t_ns for e in ref] and [e.speed for e in got] == [e.speed for e in ref]
    np.testing.assert_array_equal(as_arrays(got, ref[0].values)[0], as_arrays(ref, ref[0].values)[0])
    assert [e.speed for e in ref].index(V2) == 400
    _, old = run(False, True)                           # the rule off: the swap 40 instants late
    assert [e.speed for e in old].index(V2) > 400


def test_speed_change_on_the_wall_clock_goes_on_and_swaps_after_install(values, truth):
    Y = matrix(truth, ('body',))[:800]
    s = stream(values)                                    # hold_for_design False
    s.push_speed(T0 + 400 * P, V2)
    est = feed(s, Y[:600], ('body',), 'interleaved')
    assert len(est) == 600 - L and not s.holding and s.needs_design() == V2
    assert all(e.speed == SPEED for e in est)             # the running design went on
    assert s.install(design(values, ('body',), V2)) == []
    est += feed_from(s, Y, ('body',), 600)
    assert s.counters['swaps'] == 1
    # the swap at the next instant after install (600): its tail, then the new design
    assert [e.t_ns for e in est] == [T0 + k * P for k in range(800 - L)]
    assert all(e.speed == SPEED for e in est[:600]) and all(e.speed == V2 for e in est[600:])
    r1, (idx, yv), r2 = speed_change_reference(values, Y, 600)
    np.testing.assert_allclose(as_arrays(est[600:], r2.names)[0], r2.lagged[:200 - L], rtol=0, atol=1e-12)


def test_a_refused_speed_is_refused_once_and_the_design_kept(values, truth):
    Y = matrix(truth, ('body',))[:400]
    s = stream(values, hold_for_design=True)
    est = feed(s, Y[:200], ('body',), 'interleaved')
    assert s.push_speed(T0 + 200 * P, 900.0) == []         # above the ring's critical speed
    assert s.counters['refused_speeds'] == 1 and 'critical' in s.refused[1], s.refused
    s.push_speed(T0 + 210 * P, 900.0)
    s.push_speed(T0 + 220 * P, 900.05)
    assert s.counters['refused_speeds'] == 1 and s.needs_design() is None
    est += feed_from(s, Y, ('body',), 200)
    assert len(est) == 400 - L and all(e.speed == SPEED for e in est) and not s.holding
    s.push_speed(T0 + 400 * P, -3.0)
    assert s.counters['refused_speeds'] == 2 and s.refused[0] == -3.0
    s.push_speed(T0 + 400 * P, 0.05)                        # creeping: the design's road prior has no band
    assert s.counters['refused_speeds'] == 3 and 'below the 0.1 m/s the observer is designed for' in s.refused[1]
    _, ref = reference(values, Y)
    assert_equal_to(est, ref, np.arange(400 - L))
    # a build the caller's worker failed: refused, the instants held go on with the running design
    s.push_speed(T0 + 400 * P, V2)
    est = feed_from(s, matrix(truth, ('body',))[:410], ('body',), 400)
    assert s.holding and s.needs_design() == V2
    est = s.refuse(V2, 'a failed build')
    assert len(est) == 10 and s.counters['refused_speeds'] == 4 and not s.holding and s.needs_design() is None


def test_a_silent_sensor_holds_instants_until_max_gap_or_flush(values, truth):
    sensors = ('body', 'hub')
    Y = matrix(truth, sensors)[:400]
    s = stream(values, sensors)
    est = []
    for k in range(400):
        est += s.push_reading('body', T0 + k * P, Y[k, 0])
        if k <= 100:
            est += s.push_reading('hub', T0 + k * P, Y[k, 1])
    # held while the hub may still come; not more than model.max_gap (1 s, 200 instants) before the newest
    assert s.last_ns == T0 + 198 * P and s.pending == 201
    est += s.flush(T0 + 300 * P)
    assert s.last_ns == T0 + 300 * P
    est += s.flush(tail=True)
    assert [e.t_ns for e in est] == [T0 + k * P for k in range(400)]
    assert s.counters['missing'] == 299 and s.pending == 0
    Yref = Y.copy()
    Yref[101:, 1] = math.nan
    _, ref = reference(values, Yref, sensors)
    assert_equal_to(est[:400 - L], ref, np.arange(400 - L))


def test_new_model_parameters_ask_for_a_new_design(values, truth):
    Y = matrix(truth, ('body',))[:300]
    s = stream(values, hold_for_design=True)
    est = feed(s, Y[:100], ('body',), 'interleaved')
    v = dict(values)
    v['observer.lag'] = 0.5                               # not a design parameter (and read-only in the node)
    s.set_values(v)
    assert s.needs_design() is None
    v['vehicle.k'] = 20000.0
    s.set_values(v)
    est += feed_from(s, Y, ('body',), 100)
    assert s.holding and s.needs_design() == SPEED and len(est) == 100 - L
    d = s.build(SPEED)
    assert d.model.params.vehicle.k == 20000.0
    est += s.install(d)
    assert s.counters['swaps'] == 1 and len(est) == 300 - L and s.lag_steps == L


def test_no_design_no_speed_holds_then_one_design(values, truth):
    """Readings before any speed wait; the first speed gives the design, built at that speed."""
    Y = matrix(truth, ('body',))[:100]
    s = ObserverStream(values, sensors=('body',), lag=LAG, auto_build=False)
    assert s.needs_design() is None
    assert feed(s, Y, ('body',), 'interleaved') == [] and s.holding
    s.push_speed(T0, SPEED)
    assert s.needs_design() == SPEED
    est = s.install(design(values, ('body',)))
    _, ref = reference(values, Y)
    assert_equal_to(est, ref, np.arange(100 - L))
    with pytest.raises(ValueError):
        s.install(design(values, ('body', 'hub')))


def test_a_speed_refused_again_is_not_counted_again_nan_included(values):
    """A road stream that goes on sending a refused speed (NaN, negative, above the critical one) is refused
    once per change (issue 11: decide once per speed change), the first valid speed designed for."""
    s = ObserverStream(values)
    for bad in (math.nan, math.nan, math.nan, -1.0, -1.0, 1e4, 1e4, math.inf, math.inf):
        s.push_speed(T0, bad)
    assert s.counters['refused_speeds'] == 4, s.counters
    assert s.refused[0] == math.inf and 'finite' in s.refused[1]
    s.push_speed(T0, SPEED)
    assert s.refused is None and s.needs_design() == SPEED


@pytest.mark.parametrize('change, name, words', [
    ({'sensors.rate': 300.0}, 'sensors.rate', '3333333.33 ns'),
    ({'observer.lag': 0.5, 'sensors.rate': 1000.0}, 'observer.lag', '500 steps; allowed at most 400'),
])
def test_a_grid_off_whole_ns_or_a_lag_too_long_is_refused(values, change, name, words):
    from ros2_tire_ride.model.parameters import ParameterError
    with pytest.raises(ParameterError, match=words) as exc:
        ObserverStream({**values, **change})
    assert exc.value.name == name
