"""The suite's hot streams as serialized CDR, written and read in place (``publish(bytes)``, ``raw=True``).

At the suite's rates a node spends more on rclpy's conversion between the
Python message object and its C form than on the model: publishing a
RideState block cost about 48 us through the message object and 30 us as
bytes, taking one about 51 us through ``deserialize_message`` and a few here
(``bench/README.md``).  So the streams whose layout is a header followed by
plain fields are encoded and decoded here, with :mod:`struct` and numpy
views, in the middleware's own format: XCDR1 little-endian (the encapsulation
``00 01 00 00``, each primitive aligned to its size from the payload's
start, a string as uint32 length with its NUL, a sequence as uint32 count
then its elements), which every ROS 2 subscriber reads whatever its host's
byte order.  ``test/test_cdr.py`` holds them to rclpy's own
serialization, both ways, for every frame-id length and sequence length.
No rclpy here: ``tire-ride bag simulate`` writes the node's messages with the
same encoders, many at once (:meth:`HeaderLayout.encode_many`,
:meth:`HeaderDoubles.messages`), and reads RoadProfile blocks in place.

:class:`HeaderLayout`: a message ``std_msgs/Header header`` then primitives,
strings and ``sequence<double>`` (RideState, RideEstimate, RoadProfile), from the
field types the message class gives (``get_fields_and_field_types()``, or
``bag.typestore.field_types`` without rclpy).
:class:`HeaderDoubles`: a header then doubles only (sensor_msgs/Imu,
geometry_msgs/WrenchStamped, AccelStamped): a serialized template whose stamp
and values are patched (:func:`accelerometer_imu`: the suite's accelerometer
Imu); :func:`header_double` reads one of them in place.
Other encodings (big-endian, XCDR2) are not read here: :meth:`HeaderLayout.decode`
and :func:`header_double` return None for them and the caller deserializes
in full.
"""
from __future__ import annotations

import struct

import numpy as np

__all__ = ['HeaderDoubles', 'HeaderLayout', 'StampedView', 'CDR_LE', 'IMU_ACCEL_Z', 'accelerometer_imu',
           'header_double', 'imu_doubles']

CDR_LE = b'\x00\x01\x00\x00'
_NS = 1_000_000_000
_PRIMITIVES = {'double': 'd', 'float': 'f', 'int64': 'q', 'uint64': 'Q', 'int32': 'i', 'uint32': 'I',
               'int16': 'h', 'uint16': 'H', 'int8': 'b', 'uint8': 'B', 'octet': 'B', 'char': 'B', 'boolean': '?'}
_DOUBLES = 'sequence<double>'
#: index of linear_acceleration.z among the doubles of sensor_msgs/Imu (:func:`imu_doubles`)
IMU_ACCEL_Z = 27
_EMPTY = np.empty(0)
_EMPTY.flags.writeable = False


def _pad(offset: int, size: int) -> int:
    """Padding that aligns the payload ``offset`` to ``size``."""
    return -offset % size


def _header(stamp_ns: int, frame_id: str) -> bytes:
    sec, nsec = divmod(int(stamp_ns), _NS)
    fid = frame_id.encode() + b'\x00'
    return CDR_LE + struct.pack('<iII', sec, nsec, len(fid)) + fid


def _put_stamps(out: np.ndarray, stamps: np.ndarray) -> None:
    """builtin_interfaces/Time of each stamp (ns) into bytes 4-11 of each row (int32 sec, uint32 nanosec)."""
    sec, nsec = np.divmod(stamps, _NS)
    if sec.size and (sec.min() < -2**31 or sec.max() >= 2**31):
        raise ValueError(f'stamps: {int(stamps.min())} .. {int(stamps.max())} ns is outside builtin_interfaces/Time '
                         '(int32 seconds)')
    out[:, 4:8] = sec.astype('<i4')[:, None].view(np.uint8)
    out[:, 8:12] = nsec.astype('<u4')[:, None].view(np.uint8)


class _Stamp:
    __slots__ = ('sec', 'nanosec')

    def __init__(self, sec, nanosec):
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ('stamp', 'frame_id')

    def __init__(self, stamp, frame_id):
        self.stamp, self.frame_id = stamp, frame_id


class StampedView:
    """A decoded message: ``header.stamp.sec`` / ``.nanosec``, ``header.frame_id`` and each field as an
    attribute (a ``sequence<double>`` as a read-only float64 array viewing the received bytes)."""

    def __init__(self, sec: int, nanosec: int, frame_id: str, fields: dict):
        self.header = _Header(_Stamp(sec, nanosec), frame_id)
        self.__dict__.update(fields)


class _Plan:
    """The byte layout of one shape of a message (frame-id length, each string's and sequence's length): a
    struct format of everything but the sequences' elements (the padding as pad bytes, the elements'
    room as pad bytes too), the elements' byte offsets, the total size."""

    __slots__ = ('fmt', 'size', 'arrays', 'lengths', 'primitives', 'shape_bytes')

    def __init__(self, fields, frame_len: int, lengths: tuple):
        fmt = ['<4siII', f'{frame_len}s']
        off = 12 + frame_len                              # payload offset (after the 4-byte encapsulation)
        arrays, primitives, it = [], [], iter(lengths)
        shape = [np.arange(4), np.arange(12, 16 + frame_len)]    # encapsulation, frame id with its length
        for name, kind, code, size in fields:
            if kind == 'p':
                pad = _pad(off, size)
                fmt.append(f'{pad}x{code}')
                off += pad
                primitives.append((name, 4 + off, code))
                off += size
            elif kind == 's':
                n = next(it)                              # bytes with the NUL
                pad = _pad(off, 4)
                fmt.append(f'{pad}xI{n}s')
                shape.append(4 + off + pad + np.arange(4 + n))
                off += pad + 4 + n
            else:
                n = next(it)                              # elements
                pad = _pad(off, 4)
                fmt.append(f'{pad}xI')
                shape.append(4 + off + pad + np.arange(4))
                off += pad + 4
                if n:
                    pad = _pad(off, 8)
                    fmt.append(f'{pad}x{8 * n}x')
                    off += pad
                    arrays.append((name, 4 + off, n))
                    off += 8 * n
        self.fmt = struct.Struct(''.join(fmt))
        self.size = 4 + off
        self.arrays = arrays
        self.primitives = primitives                      # (name, byte offset, struct code)
        self.lengths = lengths
        #: the bytes that make the shape (encapsulation, lengths, strings), not the padding: messages of one
        #: shape have them equal
        self.shape_bytes = np.concatenate(shape)


class HeaderLayout:
    """Encode and decode a message whose first field is ``std_msgs/Header header`` and whose others are
    primitives, strings or ``sequence<double>`` (``fields``: name -> rosidl type, in the message's order).

    Each shape of message (frame-id, string and sequence lengths) is laid out once (:class:`_Plan`): a
    stream of blocks of one length then costs one ``struct`` call and a copy per sequence."""

    def __init__(self, fields: dict):
        items = list(fields.items())
        if not items or items[0][1] != 'std_msgs/Header':
            raise ValueError(f'the first field must be std_msgs/Header header, not {items[:1]}')
        self.fields = []
        for name, typ in items[1:]:
            if typ in _PRIMITIVES:
                code = _PRIMITIVES[typ]
                self.fields.append((name, 'p', code, struct.calcsize(code)))
            elif typ == 'string':
                self.fields.append((name, 's', None, 4))
            elif typ == _DOUBLES:
                self.fields.append((name, 'a', None, 8))
            else:
                raise ValueError(f'{name}: type {typ} is not handled in place')
        self.names = [f[0] for f in self.fields]
        #: the sequence fields, in the message's order (the rows of :meth:`encode_arrays`)
        self.sequences = tuple(f[0] for f in self.fields if f[1] == 'a')
        self._strings = any(f[1] == 's' for f in self.fields)
        self._fast = {}                                   # (frame id, n) -> (template, primitives, indices)
        self._plans = {}                                  # (frame-id bytes, lengths) -> _Plan
        self._last = {}                                   # frame-id bytes -> the _Plan last decoded

    def _plan(self, frame_len: int, lengths: tuple) -> _Plan:
        key = (frame_len, lengths)
        plan = self._plans.get(key)
        if plan is None:
            if len(self._plans) >= 64:                    # (a stream of ever new shapes: no unbounded cache)
                self._plans.clear()
            plan = self._plans[key] = _Plan(self.fields, frame_len, lengths)
        return plan

    def encode(self, stamp_ns: int, frame_id: str, values: dict) -> bytes:
        """The serialized message (``values``: every field by name; a sequence as anything
        ``np.asarray(..., float)`` takes, a string as str)."""
        return bytes(self._encode(stamp_ns, frame_id, values)[1])

    def encode_arrays(self, stamp_ns: int, frame_id: str, scalars: dict, arrays) -> bytes:
        """The message whose sequences all have one length n, given as the rows of ``arrays`` (a
        (len(sequences), n) array in :attr:`sequences` order), the other fields in ``scalars``: the bytes
        :meth:`encode` gives, with one copy for all the sequences (the hybrid node's RideState blocks)."""
        arrays = np.asarray(arrays, float)
        if self._strings:
            return self.encode(stamp_ns, frame_id, {**scalars, **dict(zip(self.sequences, arrays))})
        key = (frame_id, arrays.shape[1])
        fast = self._fast.get(key)
        if fast is None:
            if len(self._fast) >= 64:
                self._fast.clear()
            n = arrays.shape[1]
            plan, buf = self._encode(0, frame_id, {name: (np.zeros(n) if name in self.sequences else 0)
                                                   for name in self.names})
            index = np.concatenate([(off - 4) // 8 + np.arange(m) for _name, off, m in plan.arrays]
                                   or [np.zeros(0, int)])
            fast = self._fast[key] = (bytes(buf), [(name, struct.Struct('<' + code), off)
                                                   for name, off, code in plan.primitives], index)
        template, primitives, index = fast
        buf = bytearray(template)
        struct.pack_into('<iI', buf, 4, *divmod(int(stamp_ns), _NS))
        for name, packer, off in primitives:
            packer.pack_into(buf, off, scalars[name])
        if index.size:
            # every element of a sequence is 8-aligned from the payload's start (after the 4-byte encapsulation)
            np.frombuffer(buf, '<f8', offset=4, count=(len(buf) - 4) // 8)[index] = arrays.ravel()
        return bytes(buf)

    def encode_many(self, stamps_ns, frame_id: str, values: dict) -> np.ndarray:
        """K messages of one shape at once, as the rows of a (K, bytes) uint8 array: row k is
        :meth:`encode` of stamp k (``values``: a primitive as a scalar or K values, a sequence as a (K, n)
        array or one n-sequence for all, a string as one str for all)."""
        stamps = np.asarray(stamps_ns, np.int64).reshape(-1)
        k = stamps.size
        per = {}
        for name, kind, _code, _size in self.fields:
            v = values[name]
            if kind == 'a':
                v = np.asarray(v, '<f8')
                per[name] = np.ascontiguousarray(np.broadcast_to(v, (k, v.shape[-1]) if v.ndim else (k, 0)))
            elif kind == 'p':
                per[name] = np.broadcast_to(np.asarray(v), (k,))
        if k == 0:
            return np.empty((0, 0), np.uint8)
        first = {name: (per[name][0] if name in per else values[name]) for name in self.names}
        plan, row = self._encode(int(stamps[0]), frame_id, first)
        out = np.empty((k, plan.size), np.uint8)
        out[:] = np.frombuffer(row, np.uint8)
        _put_stamps(out, stamps)
        for name, off, code in plan.primitives:
            col = np.ascontiguousarray(per[name], '<' + code)[:, None].view(np.uint8)
            out[:, off:off + col.shape[1]] = col
        for name, off, n in plan.arrays:
            out[:, off:off + 8 * n] = per[name].view(np.uint8)
        return out

    def _encode(self, stamp_ns: int, frame_id: str, values: dict) -> tuple:
        fid = frame_id.encode() + b'\x00'
        sec, nsec = divmod(int(stamp_ns), _NS)
        args = [CDR_LE, sec, nsec, len(fid), fid]
        lengths, arrays = [], {}
        for name, kind, _code, _size in self.fields:
            v = values[name]
            if kind == 'p':
                args.append(v)
            elif kind == 's':
                b = v.encode() + b'\x00'
                lengths.append(len(b))
                args += (len(b), b)
            else:
                a = arrays[name] = np.asarray(v, '<f8')
                lengths.append(a.size)
                args.append(a.size)
        plan = self._plan(len(fid), tuple(lengths))
        buf = bytearray(plan.size)
        plan.fmt.pack_into(buf, 0, *args)
        for name, off, n in plan.arrays:
            buf[off:off + 8 * n] = arrays[name].tobytes()
        return plan, buf

    def decode(self, raw) -> StampedView | None:
        """The message read in place (None if ``raw`` is not little-endian XCDR1); ValueError if it is
        shorter than its own lengths say."""
        raw = bytes(raw) if not isinstance(raw, bytes) else raw
        if raw[:2] != CDR_LE[:2]:
            return None
        try:
            n = struct.unpack_from('<I', raw, 12)[0]
            plan = self._last.get(n)
            if plan is not None and plan.size <= len(raw):
                got = self._read(plan, raw)
                if got is not None:
                    return got
            plan = self._plan(n, self._lengths(raw, n))
            got = self._read(plan, raw) if plan.size <= len(raw) else None
            if got is None:
                raise ValueError(f'{len(raw)} bytes, {plan.size} wanted')
            self._last[n] = plan
            return got
        except (struct.error, ValueError, UnicodeDecodeError) as exc:
            raise ValueError(f'malformed CDR ({len(raw)} bytes): {exc}') from None

    def decode_many(self, raws) -> dict | None:
        """Messages of one shape read at once: {'stamp_ns': int64 (K,), each primitive: (K,), each sequence:
        (K, n) float64, each string and 'frame_id': one str}; None unless they all have the first one's shape
        (the same byte length, frame id, strings and sequence lengths, little-endian XCDR1): then
        :meth:`decode` them one by one.  ValueError as :meth:`decode` for a malformed first message."""
        if not raws:
            return None
        first = self.decode(raws[0])
        size = len(raws[0])
        if first is None or any(len(r) != size for r in raws):
            return None
        plan = self._last[struct.unpack_from('<I', raws[0], 12)[0]]
        if plan.size > size:                              # (bytes past the data are not read, as by decode)
            return None
        rows = np.frombuffer(b''.join(raws), np.uint8).reshape(len(raws), size)
        shape = rows[:, plan.shape_bytes]
        if not (shape == shape[0]).all():
            return None
        sec = np.ascontiguousarray(rows[:, 4:8]).view('<i4').ravel().astype(np.int64)
        nsec = np.ascontiguousarray(rows[:, 8:12]).view('<u4').ravel().astype(np.int64)
        out = {'stamp_ns': sec * _NS + nsec, 'frame_id': first.header.frame_id}
        for name, kind, _code, _size in self.fields:
            if kind == 's':
                out[name] = getattr(first, name)
            elif kind == 'a':
                out[name] = np.empty((len(raws), 0))
        for name, off, code in plan.primitives:
            width = struct.calcsize(code)
            out[name] = np.ascontiguousarray(rows[:, off:off + width]).view('<' + code).ravel()
        for name, off, n in plan.arrays:
            out[name] = np.ascontiguousarray(rows[:, off:off + 8 * n]).view('<f8')
        return out

    def _lengths(self, raw: bytes, frame_len: int) -> tuple:
        """The strings' and sequences' lengths of ``raw``, read field by field."""
        off = 12 + frame_len
        lengths = []
        for _name, kind, _code, size in self.fields:
            if kind == 'p':
                off += _pad(off, size) + size
            else:
                off += _pad(off, 4)
                (m,) = struct.unpack_from('<I', raw, 4 + off)
                off += 4
                lengths.append(m)
                if kind == 's':
                    off += m
                elif m:
                    off += _pad(off, 8) + 8 * m
        return tuple(lengths)

    def _read(self, plan: _Plan, raw: bytes) -> StampedView | None:
        """``raw`` read with ``plan``; None if its lengths are not the plan's."""
        vals = plan.fmt.unpack_from(raw, 0)
        _, sec, nsec, _, fid = vals[:5]
        out, lengths, strings, i = {}, [], [], 5
        for name, kind, _code, _size in self.fields:
            if kind == 'p':
                out[name] = vals[i]
                i += 1
            elif kind == 's':
                lengths.append(vals[i])
                strings.append((name, vals[i + 1]))
                i += 2
            else:
                lengths.append(vals[i])
                out[name] = _EMPTY
                i += 1
        if tuple(lengths) != plan.lengths:
            return None
        for name, b in strings:
            out[name] = b[:-1].decode()
        for name, off, n in plan.arrays:
            out[name] = np.frombuffer(raw, '<f8', n, off)
        return StampedView(sec, nsec, fid[:-1].decode(), out)


class HeaderDoubles:
    """A message of a header and ``n`` doubles (Imu: 37, WrenchStamped and AccelStamped: 6), kept
    serialized: :meth:`message` patches the stamp and the doubles given by index and returns the bytes.
    ``initial``: the n values the template starts with (covariances, orientation)."""

    def __init__(self, frame_id: str, n: int, initial=None):
        head = _header(0, frame_id)
        pad = _pad(len(head) - 4, 8)
        self._first = len(head) + pad                     # byte offset of double 0
        vals = np.zeros(n) if initial is None else np.asarray(initial, '<f8')
        if vals.shape != (n,):
            raise ValueError(f'initial: {n} values wanted, got shape {vals.shape}')
        self._buf = bytearray(head + b'\x00' * pad + vals.tobytes())
        self.n = n

    def message(self, stamp_ns: int, values: dict) -> bytes:
        """The serialized message stamped ``stamp_ns`` with the doubles ``{index: value}`` set."""
        buf = self._buf
        struct.pack_into('<iI', buf, 4, *divmod(int(stamp_ns), _NS))
        first = self._first
        for i, v in values.items():
            struct.pack_into('<d', buf, first + 8 * i, v)
        return bytes(buf)

    def messages(self, stamps_ns, values: dict) -> np.ndarray:
        """K messages at once, as the rows of a (K, bytes) uint8 array: row k is :meth:`message` of stamp k
        with the doubles ``{index: K values}``."""
        stamps = np.asarray(stamps_ns, np.int64).reshape(-1)
        out = np.empty((stamps.size, len(self._buf)), np.uint8)
        out[:] = np.frombuffer(bytes(self._buf), np.uint8)
        _put_stamps(out, stamps)
        for i, v in values.items():
            off = self._first + 8 * i
            out[:, off:off + 8] = np.ascontiguousarray(np.broadcast_to(v, stamps.shape), '<f8')[:, None].view(np.uint8)
        return out


def accelerometer_imu(frame_id: str, variance: float) -> HeaderDoubles:
    """sensor_msgs/Imu of a vertical accelerometer as the suite fills it: no orientation and no angular
    velocity (covariance[0] = -1, REP 145), linear_acceleration.z the reading (:data:`IMU_ACCEL_Z`), x and y
    read 0 with the same noise (the quarter car has no lateral motion): ``variance`` on the diagonal."""
    d = np.zeros(37)
    d[3] = 1.0                                  # orientation w
    d[4] = -1.0                                 # orientation_covariance[0]
    d[16] = -1.0                                # angular_velocity_covariance[0]
    d[[28, 32, 36]] = float(variance)           # linear_acceleration_covariance 0, 4, 8
    return HeaderDoubles(frame_id, 37, d)


def imu_doubles(m) -> list:
    """The 37 doubles of a sensor_msgs/Imu in their order on the wire: orientation x y z w, its covariance
    (9), angular_velocity x y z, its covariance (9), linear_acceleration x y z, its covariance (9)."""
    o, w, a = m.orientation, m.angular_velocity, m.linear_acceleration
    return [o.x, o.y, o.z, o.w, *m.orientation_covariance, w.x, w.y, w.z, *m.angular_velocity_covariance,
            a.x, a.y, a.z, *m.linear_acceleration_covariance]


def header_double(raw, i: int) -> tuple | None:
    """(stamp in ns, double ``i`` after the header) of a serialized header-and-doubles message read in
    place, or None for an encoding not read here or bytes too short for it (the caller deserializes in
    full)."""
    if raw[:2] != CDR_LE[:2] or len(raw) < 16:
        return None
    sec, nsec, n = struct.unpack_from('<iII', raw, 4)
    off = 4 + ((12 + n + 7) & ~7) + 8 * i
    if off + 8 > len(raw):
        return None
    return sec * _NS + nsec, struct.unpack_from('<d', raw, off)[0]
