"""ros2_tire_ride/topics.py: the stream layouts shared by the nodes and the offline tools."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from ros2_tire_ride.topics import TRAVEL_JOINT, block_size, signals_of, travel_reading


def joint_state(names, positions):
    return SimpleNamespace(name=list(names), position=np.asarray(positions, float))


def test_travel_is_the_suspension_joint_or_nothing():
    """The observer node and bag estimate read suspension/travel through travel_reading: the named joint
    wherever it is, the only position of an unnamed message; else NaN, a dropped reading (the node took
    position[0] whatever the names said: 0.5 m of steering became travel)."""
    assert travel_reading(joint_state([TRAVEL_JOINT], [0.012])) == 0.012
    assert travel_reading(joint_state(['steering', TRAVEL_JOINT], [0.5, 0.012])) == 0.012
    assert travel_reading(joint_state([], [0.012])) == 0.012
    for names, pos in ((['steering'], [0.5]), ([], []), ([], [0.1, 0.2]), ([TRAVEL_JOINT, 'a', 'b'], [0.1]),
                       ([TRAVEL_JOINT], [])):
        assert math.isnan(travel_reading(joint_state(names, pos))), (names, pos)


def test_signals_of_several_lengths_are_named():
    fields = dict(t_z=np.ones(10), t_x=np.ones(9), tire_deflection=np.ones(10), x_u=np.ones(10),
                  z_s=np.ones(10), a_s=np.ones(10))
    msg = SimpleNamespace(**fields)
    with pytest.raises(ValueError, match='t_z has 10, t_x has 9, .* samples; one length wanted'):
        signals_of(msg)
    assert block_size(msg) == 10
    msg.t_x = np.ones(10)
    assert signals_of(msg).shape == (10, 6)


def test_ride_state_rows_give_each_block_its_own_fields():
    """ride_state_rows (bag simulate's RideState messages, a run of blocks of one length at once) gives each
    block the fields that ride_state_scalars and ride_state_arrays give it alone (the node's messages), over
    a run's first knot (a block of one), whole output periods, a bridged hole and a restart's short block."""
    from ros2_tire_ride.model.hybrid import HybridModel
    from ros2_tire_ride.model.integrator import RideIntegrator
    from ros2_tire_ride.model.parameters import load_parameter_file
    from ros2_tire_ride.topics import STATE_SEQUENCES, ride_state_arrays, ride_state_rows, ride_state_scalars

    from support import CONFIG
    values = load_parameter_file(CONFIG)
    integ = RideIntegrator(HybridModel.from_values(values, 19.2), values['model.integration_rate'],
                           values['model.publish_rate'], values['model.max_gap'])
    k = np.delete(np.arange(400), np.arange(100, 120))                   # a 21-ms hole, bridged
    x = 19.2e-3 * k
    t0 = 1_000_000_000
    results = [integ.push(t0 + k * 1_000_000, 0.01 * np.sin(x), 0.192 * np.cos(x), 19.2, period=1e-3, sequence=0)]
    t_far = t0 + 3 * int(values['model.max_gap'] * 1e9) + 1_700_000     # a restart, off the output grid
    results.append(integ.push(t_far + np.arange(50) * 1_000_000, np.zeros(50), np.zeros(50), 19.2, period=1e-3,
                              sequence=400))
    lengths, checked = set(), 0
    for res in results:
        for batch in res.batches:
            blocks = batch.blocks()
            for i, j in batch.equal_runs():
                stamps, fields = ride_state_rows(batch, i, j)
                assert stamps.tolist() == [b.t0_ns for b in blocks[i:j]]
                for row, b in enumerate(blocks[i:j]):
                    lengths.add(b.n)
                    for name, value in ride_state_scalars(b).items():
                        assert fields[name][row] == value, name
                    for name, seq in zip(STATE_SEQUENCES, ride_state_arrays(b)):
                        np.testing.assert_array_equal(fields[name][row], seq)
                    checked += 1
    assert checked == integ.counters.blocks and integ.counters.resets == 1 and integ.counters.gaps == 1
    assert any(b.bridged for r in results for b in r.blocks) and {1, 10} <= lengths and len(lengths) >= 3
