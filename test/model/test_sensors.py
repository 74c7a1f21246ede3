"""model/sensors.py's SensorStream: the readings do not depend on how the knots are cut into pushes.

The hybrid node pushes its ride/state blocks (10 knots), ``bag simulate`` a
batch of 400 blocks at once: both must give the same readings, bit for bit
(the node's and the bag's sensor topics are compared with each other and with
the stream in test/nodes/test_node_hybrid.py and test/bag/test_bag_io.py).
Here against one push of the whole run, over a run long enough that the
filters' buffer is compacted many times, with a gap that restarts the run.
"""
import numpy as np
import pytest

from ros2_tire_ride.model.parameters import load_parameter_file
from ros2_tire_ride.model.sensors import SensorStream, noise_from_values

from support import CONFIG

H_NS = 500_000                      # 2 kHz knots
NAMES = ('T_z', 'a_s', 'hub_acc', 'travel')


def _run(rng, n):
    """n knots of four outputs (a_s, hub_acc, travel among them), smooth and random."""
    t = np.arange(n) * H_NS * 1e-9
    y = np.column_stack([np.sin(2 * np.pi * f * t + p) for f, p in rng.uniform((0.5, 0), (40, 6), (4, 2))])
    return y + 0.01 * rng.standard_normal(y.shape)


def _readings(stream, t0_ns, y, cuts):
    out, k = [], 0
    for c in list(cuts) + [y.shape[0]]:
        out += stream.push(t0_ns + k * H_NS, y[k:c], NAMES)
        k = c
    return out


@pytest.mark.parametrize('block', [1, 7, 10, 4000])
def test_readings_do_not_depend_on_the_push_size(block):
    values = load_parameter_file(CONFIG)
    noise = noise_from_values(values)
    rng = np.random.default_rng(3)
    runs = [(1_000_000_000, _run(rng, 30_000)), (1_000_000_000 + 40_000 * H_NS, _run(rng, 9_001))]  # a gap
    got, want = [], []
    streams = [SensorStream(('body', 'hub', 'travel'), H_NS * 1e-9, values['sensors.rate'], noise, seed=4)
               for _ in range(2)]
    for t0, y in runs:
        want += _readings(streams[0], t0, y, [])
        got += _readings(streams[1], t0, y, range(block, y.shape[0], block))
    # every instant on the 5 ms grid from the first knot to the last one with its 16-knot delay, in each run
    period = round(1e9 / values['sensors.rate'])
    expect = [t for t0, y in runs for t in range(t0, t0 + (y.shape[0] - 17) * H_NS + 1, period)]
    assert [t for t, _ in want] == expect
    assert [t for t, _ in got] == expect
    np.testing.assert_array_equal(np.array([v for _, v in got]), np.array([v for _, v in want]))
