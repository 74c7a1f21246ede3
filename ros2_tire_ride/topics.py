"""Topic names and stream layouts of the suite (relative names, so namespaces and remapping work).

Kept free of rclpy so that the offline bag tools share them with the nodes:
the hybrid-model node and ``tire-ride bag simulate`` fill ``ride/state`` from
:func:`ride_state_scalars` and :func:`ride_state_arrays` (:func:`ride_state_rows`
a batch at a time), the spectral node and ``tire-ride bag analyze``
read it back with :data:`SIGNAL_FIELDS`.
"""
import functools

ROAD_TOPIC = 'road/profile'
FORCE_TOPIC = 'ride/contact_force'
ACCEL_TOPIC = 'ride/body_acceleration'
STATE_TOPIC = 'ride/state'
STATS_TOPIC = 'ride/statistics'
SPECTRUM_TOPIC = 'ride/spectrum'
COMFORT_TOPIC = 'ride/comfort'
ROUGHNESS_TOPIC = 'road/roughness'
IMU_TOPIC = 'imu/data'
HUB_IMU_TOPIC = 'hub/imu'
TRAVEL_TOPIC = 'suspension/travel'
ODOM_TOPIC = 'odom'
ESTIMATE_TOPIC = 'ride/estimate'
ESTIMATED_FORCE_TOPIC = 'ride/estimated_contact_force'
ESTIMATED_ROAD_TOPIC = 'road/estimated_profile'
#: sensor name (model/sensors.py) -> topic
SENSOR_TOPICS = {'body': IMU_TOPIC, 'hub': HUB_IMU_TOPIC, 'travel': TRAVEL_TOPIC}
#: the joint of suspension/travel (sensor_msgs/JointState) whose position is the travel
TRAVEL_JOINT = 'suspension'


def travel_reading(msg) -> float:
    """The suspension travel (m) of a sensor_msgs/JointState (rclpy or rosbags): the position of joint
    :data:`TRAVEL_JOINT`, or the only position of a message that names no joint; NaN (a dropped reading,
    counted) when there is none: no such joint, or names and positions of different lengths."""
    names, pos = list(msg.name), msg.position
    if names and len(names) == len(pos) and TRAVEL_JOINT in names:
        return float(pos[names.index(TRAVEL_JOINT)])
    if not names and len(pos) == 1:
        return float(pos[0])
    return float('nan')

#: RideState array field -> hybrid-model output (``model.modal.DEFAULT_OUTPUTS``); road_elevation is Z_r
STATE_FIELDS = {'z_s': 'Z_s', 'z_s_rate': 'Z_s_rate', 'hub_height': 'hub', 'tire_deflection': 'Z_u',
                'x_u': 'X_u', 't_z': 'T_z', 't_x': 'T_x', 'a_s': 'a_s'}
#: RideEstimate field -> observer output (model/observer.py); each has a <field>_std beside it
ESTIMATE_FIELDS = {'t_z': 'T_z', 't_z_lp': 'T_z_lp', 't_x': 'T_x', 'z_s': 'Z_s', 'z_s_rate': 'Z_s_rate',
                   'hub_height': 'hub', 'tire_deflection': 'Z_u', 'x_u': 'X_u', 'a_s': 'a_s',
                   'road_elevation': 'Z_r', 'road_elevation_rate': 'Z_r_rate', 'travel': 'travel'}
#: analysed signal (``model.statistics.SIGNALS``) -> RideState field
SIGNAL_FIELDS = {'T_z': 't_z', 'T_x': 't_x', 'Z_u': 'tire_deflection', 'X_u': 'x_u', 'Z_s': 'z_s', 'a_s': 'a_s'}


#: RideState's sequences in the message's order: the road at the knots, then :data:`STATE_FIELDS`
STATE_SEQUENCES = ('road_elevation',) + tuple(STATE_FIELDS)


#: RideState scalar field -> (RideBlock attribute, type)
_STATE_SCALARS = {'sample_period': ('h', float), 'sequence': ('sequence', int), 'speed': ('speed', float),
                  'omega_bar': ('omega_bar', float), 'road_speed': ('road_speed', float),
                  'bridged': ('bridged', int)}


def ride_state_scalars(block) -> dict:
    """The RideState fields but the header and the sequences of a
    :class:`~ros2_tire_ride.model.integrator.RideBlock`."""
    return {f: kind(getattr(block, attr)) for f, (attr, kind) in _STATE_SCALARS.items()}


@functools.lru_cache(maxsize=16)
def _columns(names: tuple) -> list:
    """Columns of a block's outputs (``names``) that :data:`STATE_SEQUENCES` after the road take."""
    index = {name: j for j, name in enumerate(names)}
    return [index[STATE_FIELDS[f]] for f in STATE_SEQUENCES[1:]]


def ride_state_arrays(block):
    """The RideState sequences of a RideBlock, as the rows of one (len(STATE_SEQUENCES), knots) array."""
    import numpy as np
    out = np.empty((len(STATE_SEQUENCES), block.y.shape[0]))
    out[0] = block.u
    out[1:] = block.y.T[_columns(tuple(block.names))]
    return out


def ride_state_rows(batch, i: int, j: int) -> tuple:
    """(stamps ns, fields) of the blocks i .. j-1, of one length, of a
    :class:`~ros2_tire_ride.model.integrator.RideBlocks` for :meth:`~ros2_tire_ride.cdr.HeaderLayout.encode_many`:
    a field as j - i values or a (j - i, knots) array (the values :func:`ride_state_scalars` and
    :func:`ride_state_arrays` give each block)."""
    import numpy as np
    k = j - i
    a, b = (int(batch.ends[i - 1]) if i else 0), int(batch.ends[j - 1])
    Y = batch.y[a:b].reshape(k, (b - a) // k, -1)                        # K x knots x outputs
    per_block = {'sequence': batch.sequences[i:j], 'bridged': batch.bridged[i:j]}    # the others: the batch's
    dtypes = {'sequence': np.uint64, 'bridged': np.uint32}
    out = {f: (per_block[attr] if attr in per_block else np.full(k, getattr(batch, attr))).astype(dtypes.get(f, float))
           for f, (attr, _kind) in _STATE_SCALARS.items()}
    out[STATE_SEQUENCES[0]] = batch.u[a:b].reshape(k, -1).astype(float)
    for field, c in zip(STATE_SEQUENCES[1:], _columns(tuple(batch.names))):
        out[field] = np.ascontiguousarray(Y[:, :, c])
    return np.asarray(batch.t0_ns[i:j], np.int64), out


def block_last_ns(t0_ns: int, n: int, sample_period: float) -> int:
    """Stamp (ns) of the last of the ``n`` samples of a block (RoadProfile, RideState) stamped ``t0_ns``
    at ``sample_period`` s (an empty block: its stamp)."""
    return int(t0_ns) + int(round((max(int(n), 1) - 1) * float(sample_period) * 1e9))


def signals_of(msg):
    """(n x 6 samples in SIGNALS order) of a RideState message (rclpy or rosbags); ValueError naming the
    fields if they are not of one length (a malformed block: the analyzer refuses it whole)."""
    import numpy as np

    from .model.statistics import SIGNALS
    cols = [np.asarray(getattr(msg, SIGNAL_FIELDS[s]), float) for s in SIGNALS]
    if any(c.shape != cols[0].shape for c in cols):
        raise ValueError('ride/state: ' + ', '.join(f'{SIGNAL_FIELDS[s]} has {c.size}' for s, c in zip(SIGNALS, cols))
                         + ' samples; one length wanted')
    return np.column_stack(cols)


def block_size(msg) -> int:
    """Samples of a RideState block: its longest signal (what a malformed block is counted as)."""
    from .model.statistics import SIGNALS
    return max(len(getattr(msg, SIGNAL_FIELDS[s])) for s in SIGNALS)


#: Lockstep: the readings of an instant come up to this long after the road that made it (the hybrid node's
#: sensor filter delay, 8 ms, and its blocks), so the observer's progress is the last instant processed plus
#: this, capped at the newest road block taken (a drive that ends with the road at t ends for the observer
#: too, although its last reading is some milliseconds before t); a consumer of the estimates allows the
#: observer's lag on top.
SENSOR_LATENCY_NS = 50_000_000


def truth_from_states(blocks):
    """(t0_ns, h, T_z knots, Z_r knots) of RideState blocks in order (rclpy or rosbags messages), or why
    not (str): the blocks must continue each other (sequence, one step)."""
    import numpy as np
    if not blocks:
        return 'no ride/state'
    first = blocks[0]
    t0 = first.header.stamp.sec * 1_000_000_000 + first.header.stamp.nanosec
    h, seq = float(first.sample_period), int(first.sequence)
    tz, zr = [], []
    for m in blocks:
        if int(m.sequence) != seq or float(m.sample_period) != h:
            return f'ride/state is not contiguous (sequence {m.sequence} where {seq} was next)'
        tz.append(np.asarray(m.t_z, float))
        zr.append(np.asarray(m.road_elevation, float))
        seq += len(m.t_z)
    return t0, h, np.concatenate(tz), np.concatenate(zr)
