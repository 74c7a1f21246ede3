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
