"""ros2_tire_ride/cdr.py against rclpy's own serialization: rclpy reads the message back from the bytes the nodes
publish, and what they read in place is what rclpy deserializes, for every frame-id length (the header's
padding to the next double) and sequence length (0 included), with random contents.  (Byte for byte they
differ where nothing is read: Fast CDR leaves the padding unset and its buffer may run past the data, by
32 bytes for a RideState of empty arrays.)"""
import array

import numpy as np
import pytest
from geometry_msgs.msg import AccelStamped, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu

from ros2_tire_ride.cdr import IMU_ACCEL_Z, HeaderDoubles, HeaderLayout, accelerometer_imu, imu_doubles
from ros2_tire_ride_msgs.msg import RideEstimate, RideState

RNG = np.random.default_rng(11)


def random_message(cls, frame_len, seq_len):
    m = cls()
    m.header.frame_id = ''.join(RNG.choice(list('abc_/xyz09'), frame_len))
    m.header.stamp.sec, m.header.stamp.nanosec = int(RNG.integers(-2**31, 2**31)), int(RNG.integers(0, 10**9))
    values = {}
    for name, typ in cls.get_fields_and_field_types().items():
        if typ == 'double':
            v = float(RNG.normal() * 10.0 ** RNG.integers(-6, 6))
        elif typ == 'uint64':
            v = int(RNG.integers(0, 2**63))
        elif typ == 'uint32':
            v = int(RNG.integers(0, 2**32))
        elif typ == 'uint8':
            v = int(RNG.integers(0, 256))
        elif typ == 'string':
            v = 'body+hub'[:int(RNG.integers(0, 9))]
        elif typ == 'sequence<double>':
            v = array.array('d', RNG.normal(size=seq_len))
        else:
            continue
        setattr(m, name, v)
        values[name] = v
    return m, values


@pytest.mark.parametrize('cls', [RideState, RideEstimate])
def test_header_layout_is_rclpys_serialization_both_ways(cls):
    layout = HeaderLayout(cls.get_fields_and_field_types())
    for frame_len in range(0, 18):
        for seq_len in (0, 1, 2, 7, 10, 21):
            m, values = random_message(cls, frame_len, seq_len)
            raw = serialize_message(m)
            t_ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            enc = layout.encode(t_ns, m.header.frame_id, values)
            assert len(enc) <= len(raw) and deserialize_message(enc, cls) == m, (frame_len, seq_len)
            v = layout.decode(raw)
            assert (v.header.stamp.sec, v.header.stamp.nanosec, v.header.frame_id) == \
                (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id)
            for name, want in values.items():
                got = getattr(v, name)
                if isinstance(want, array.array):
                    assert got.dtype == np.float64 and got.tolist() == want.tolist(), name
                else:
                    assert got == want, name


def test_header_layout_refuses_what_it_cannot_read():
    layout = HeaderLayout(RideState.get_fields_and_field_types())
    m, values = random_message(RideState, 5, 10)
    raw = serialize_message(m)
    with pytest.raises(ValueError, match='malformed CDR'):
        layout.decode(raw[:-9])                          # cut inside the last array
    assert layout.decode(b'\x00\x00' + raw[2:]) is None  # big-endian: the caller deserializes in full
    with pytest.raises(ValueError, match='not handled in place'):
        HeaderLayout(Imu.get_fields_and_field_types())
    with pytest.raises(ValueError, match='first field must be std_msgs/Header'):
        HeaderLayout({'x': 'double'})


@pytest.mark.parametrize('cls, n, set_value', [
    (Imu, 37, lambda m, i, v: _imu_set(m, i, v)),
    (WrenchStamped, 6, lambda m, i, v: setattr((m.wrench.force, m.wrench.torque)[i // 3], 'xyz'[i % 3], v)),
    (AccelStamped, 6, lambda m, i, v: setattr((m.accel.linear, m.accel.angular)[i // 3], 'xyz'[i % 3], v)),
])
def test_header_doubles_template_is_the_message(cls, n, set_value):
    for frame_len in range(0, 18):
        frame = 'f' * frame_len
        initial = RNG.normal(size=n)
        tpl = HeaderDoubles(frame, n, initial)
        m = cls()
        m.header.frame_id = frame
        for i, v in enumerate(initial):
            set_value(m, i, float(v))
        for _ in range(3):
            t_ns = int(RNG.integers(0, 2**31 * 1_000_000_000))
            idx = sorted(set(RNG.integers(0, n, 3).tolist()))
            vals = {i: float(RNG.normal()) for i in idx}
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
            for i, v in vals.items():
                set_value(m, i, v)
            raw = tpl.message(t_ns, vals)
            assert len(raw) == len(serialize_message(m)) and deserialize_message(raw, cls) == m, (frame_len, idx)
            assert raw[:16] == serialize_message(m)[:16]          # (the stamp and the frame id's length)
    with pytest.raises(ValueError, match='initial: 6 values wanted'):
        HeaderDoubles('x', 6, np.zeros(5))


def _imu_set(m, i, v):
    """Imu's doubles in order: orientation (4), its covariance (9), angular_velocity (3), covariance (9),
    linear_acceleration (3), covariance (9)."""
    if i < 4:
        setattr(m.orientation, 'xyzw'[i], v)
    elif i < 13:
        m.orientation_covariance[i - 4] = v
    elif i < 16:
        setattr(m.angular_velocity, 'xyz'[i - 13], v)
    elif i < 25:
        m.angular_velocity_covariance[i - 16] = v
    elif i < 28:
        setattr(m.linear_acceleration, 'xyz'[i - 25], v)
    else:
        m.linear_acceleration_covariance[i - 28] = v


def test_imu_doubles_are_the_wire_order():
    m = Imu()
    vals = RNG.normal(size=37)
    for i, v in enumerate(vals):
        _imu_set(m, i, float(v))
    assert imu_doubles(m) == vals.tolist()
    assert imu_doubles(m)[IMU_ACCEL_Z] == m.linear_acceleration.z
    tpl = HeaderDoubles('imu_link', 37, imu_doubles(m))
    m.header.frame_id = 'imu_link'
    assert deserialize_message(tpl.message(0, {}), Imu) == m


@pytest.mark.parametrize('cls', [RideState, RideEstimate])
def test_many_messages_at_once_are_the_messages_one_by_one(cls):
    """encode_many / messages (bag simulate's batches): row k is the message of stamp k, byte for byte, for
    per-message and shared values; rclpy reads every row back."""
    layout = HeaderLayout(cls.get_fields_and_field_types())
    for frame_len, k, seq_len in ((0, 1, 0), (3, 5, 10), (9, 7, 1), (17, 4, 21)):
        msgs = [random_message(cls, frame_len, seq_len) for _ in range(k)]
        frame = msgs[0][0].header.frame_id
        stamps = [int(RNG.integers(0, 2**31)) * 1_000_000_000 + int(RNG.integers(0, 10**9)) for _ in range(k)]
        values = {}
        for name, v in msgs[0][1].items():
            if isinstance(v, str):
                values[name] = v                                  # a string: one for all
            elif isinstance(v, array.array):
                values[name] = np.array([np.asarray(m[1][name]) for m in msgs]).reshape(k, seq_len)
            else:
                values[name] = np.array([m[1][name] for m in msgs])
        rows = layout.encode_many(stamps, frame, values)
        for i, (t_ns, row) in enumerate(zip(stamps, rows)):
            one = {name: (v if isinstance(v, str) else v[i]) for name, v in values.items()}
            assert row.tobytes() == layout.encode(t_ns, frame, one), (frame_len, seq_len, i)
            m = deserialize_message(row.tobytes(), cls)
            assert m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == t_ns
        shared = {name: (v if isinstance(v, str) else v[0]) for name, v in values.items()}
        rows = layout.encode_many(stamps, frame, shared)           # every value shared
        assert all(r.tobytes() == layout.encode(t, frame, shared) for t, r in zip(stamps, rows))
    assert layout.encode_many([], 'x', {n: 0 for n in layout.names}).shape[0] == 0
    tpl = HeaderDoubles('tire_contact', 6, RNG.normal(size=6))
    stamps = RNG.integers(0, 2**31 * 1_000_000_000, 9)
    fx, fz = RNG.normal(size=9), RNG.normal(size=9)
    rows = tpl.messages(stamps, {0: fx, 2: fz})
    assert [r.tobytes() for r in rows] == [tpl.message(int(t), {0: float(x), 2: float(z)})
                                           for t, x, z in zip(stamps, fx, fz)]
    with pytest.raises(ValueError, match='outside builtin_interfaces/Time'):
        tpl.messages([2**31 * 1_000_000_000], {})


@pytest.mark.parametrize('cls', [RideState, RideEstimate])
def test_messages_of_one_shape_read_at_once_are_the_messages_read_one_by_one(cls):
    """decode_many (bag simulate's road): rclpy's bytes of K messages of one shape give, field by field, what
    decode gives each (Fast CDR's unset padding does not count); messages of another shape (frame id,
    string or sequence length, however equal the byte lengths) give None, for the one-by-one path."""
    layout = HeaderLayout(cls.get_fields_and_field_types())
    for frame_len, k, seq_len in ((0, 1, 0), (3, 5, 10), (9, 7, 1), (17, 4, 21)):
        msgs = [random_message(cls, frame_len, seq_len)[0] for _ in range(k)]
        for m in msgs[1:]:
            m.header.frame_id = msgs[0].header.frame_id
            for name, typ in cls.get_fields_and_field_types().items():
                if typ == 'string':
                    setattr(m, name, getattr(msgs[0], name))
        raws = [serialize_message(m) for m in msgs]
        got = layout.decode_many(raws)
        for i, raw in enumerate(raws):
            one = layout.decode(raw)
            assert got['stamp_ns'][i] == one.header.stamp.sec * 1_000_000_000 + one.header.stamp.nanosec
            assert got['frame_id'] == one.header.frame_id
            for name in layout.names:
                want = getattr(one, name)
                g = got[name] if isinstance(want, str) else got[name][i]
                assert (np.array_equal(g, want) if isinstance(want, np.ndarray) else g == want), (name, i)
    a, _ = random_message(cls, 4, 6)
    b, _ = random_message(cls, 4, 6)
    b.header.frame_id = a.header.frame_id[::-1] + 'x' if a.header.frame_id[::-1] == a.header.frame_id \
        else a.header.frame_id[::-1]
    for name, typ in cls.get_fields_and_field_types().items():
        if typ == 'string':
            setattr(b, name, getattr(a, name))
    assert layout.decode_many([serialize_message(a), serialize_message(b)]) is None        # another frame id
    b.header.frame_id = a.header.frame_id
    assert layout.decode_many([serialize_message(a), serialize_message(b)]) is not None
    if layout.sequences:
        c, _ = random_message(cls, 4, 7)                             # longer sequences: another size
        c.header.frame_id = a.header.frame_id
        assert layout.decode_many([serialize_message(a), serialize_message(c)]) is None
    assert layout.decode_many([]) is None


def test_accelerometer_imu_is_the_imu_the_suite_fills():
    """The body/hub accelerometer's Imu (the hybrid node and bag simulate): REP 145's 'no orientation, no
    angular velocity' (covariance[0] = -1), orientation the identity, the reading on z, its variance on
    the diagonal of linear_acceleration_covariance."""
    m = Imu()
    m.header.frame_id = 'imu_link'
    m.header.stamp.sec, m.header.stamp.nanosec = 12, 345
    m.orientation.w = 1.0
    m.orientation_covariance[0] = -1.0
    m.angular_velocity_covariance[0] = -1.0
    for i in (0, 4, 8):
        m.linear_acceleration_covariance[i] = 2.5e-5
    m.linear_acceleration.z = 9.81
    raw = accelerometer_imu('imu_link', 2.5e-5).message(12_000_000_345, {IMU_ACCEL_Z: 9.81})
    assert deserialize_message(raw, Imu) == m


def test_field_types_from_the_typestore_are_rclpys():
    """bag/typestore.field_types (what bag simulate builds its layouts from, without rclpy) says what rclpy's
    message classes say, for the suite's own types and the standard ones it writes."""
    from geometry_msgs.msg import Vector3
    from sensor_msgs.msg import JointState

    from ros2_tire_ride.bag.typestore import field_types, suite_typestore
    from ros2_tire_ride_msgs.msg import RoadProfile, RoadRoughness, Spectrum
    ts = suite_typestore()
    for cls in (RideState, RideEstimate, RoadProfile, RoadRoughness, Spectrum, Imu, JointState, WrenchStamped,
                Vector3):
        msgtype = cls.__module__.split('.')[0] + '/msg/' + cls.__name__
        assert field_types(ts, msgtype) == cls.get_fields_and_field_types(), msgtype


def test_sequences_at_once_are_the_message():
    """encode_arrays (the hybrid node's RideState blocks: every sequence in one copy) gives encode's bytes,
    for every frame-id length and block length; the layout's sequence order is topics.STATE_SEQUENCES, the
    rows ride_state_arrays fills; a layout with a string takes encode's path."""
    from ros2_tire_ride.topics import STATE_SEQUENCES
    layout = HeaderLayout(RideState.get_fields_and_field_types())
    assert layout.sequences == STATE_SEQUENCES
    for frame_len in range(0, 18):
        for seq_len in (0, 1, 10, 21):
            m, values = random_message(RideState, frame_len, seq_len)
            t_ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            arrays = np.array([values[name] for name in layout.sequences]).reshape(len(STATE_SEQUENCES), seq_len)
            scalars = {k: v for k, v in values.items() if k not in layout.sequences}
            for _ in range(2):                                     # (the second from the cached template)
                raw = layout.encode_arrays(t_ns, m.header.frame_id, scalars, arrays)
                assert raw == layout.encode(t_ns, m.header.frame_id, values), (frame_len, seq_len)
    est = HeaderLayout(RideEstimate.get_fields_and_field_types())
    m, values = random_message(RideEstimate, 4, 0)
    assert est.sequences == () and est.encode_arrays(7, 'abcd', values, np.zeros((0, 0))) == \
        est.encode(7, 'abcd', values)


@pytest.mark.parametrize('name', ['/a', '/hybrid_model_node', '/fl/hybrid_model_node', '/x' * 37])
def test_lockstep_running_template_is_the_message(name):
    """The consumers' RUNNING reports (nodes/lockstep.py), published as bytes: rclpy reads back the message, for
    names of every length modulo 4 (the padding before the state and the stamp) and stamps to the ends."""
    from ros2_tire_ride.nodes.lockstep import _running_template
    from ros2_tire_ride_msgs.msg import LockstepProgress
    prefix, pack = _running_template(name)
    for sec, nsec in ((0, 0), (1, 999_999_999), (2**31 - 1, 999_999_999), (-2**31, 1)):
        m = deserialize_message(prefix + pack(sec, nsec), LockstepProgress)
        assert (m.node, m.state, m.stamp.sec, m.stamp.nanosec) == (name, LockstepProgress.RUNNING, sec, nsec)
        assert len(prefix) + 8 == len(serialize_message(m))
