"""rosbag2 bag writer: MCAP or sqlite3 storage, metadata version 8 or 9, optional splitting.

MCAP files are written with the ``mcap`` library (chunks of
``chunk_size`` bytes go to the file as they fill, and :meth:`BagWriter.flush`
closes the open chunk, so a killed recorder loses at most the last chunk;
``ride_bag reindex`` recovers the complete ones), sqlite3 files with rosbags'
:class:`~rosbags.rosbag2.storage_sqlite3.Sqlite3Writer` (committed at every
flush).  This class adds what :class:`rosbags.rosbag2.Writer` does not have:
rosbag2's file naming (``<bag>_<i>.mcap``), splitting by size or duration
(``--max-bag-size`` / ``--max-bag-duration`` of ``ros2 bag record``),
periodic flushing, and a ``metadata.yaml`` rewritten at every split so that
the finished files of a bag stay readable even if the process is killed.

Versions: 9 (Jazzy, Kilted; QoS profiles as a YAML list) or 8 (the newest
Humble can read: QoS profiles as a YAML string).  Every connection carries
its message definition and RIHS01 hash from the typestore, so other tools
(rosbag2, Foxglove, the ``mcap`` CLI, rosbags) can decode the custom types.
"""
from __future__ import annotations

import functools
import os
import time
from io import StringIO
from pathlib import Path

import numpy as np
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    MessageDefinition,
    MessageDefinitionFormat,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.metadata import dump_qos_v8, dump_qos_v9
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from ruamel.yaml import YAML

from .errors import BagError
from .typestore import suite_typestore

__all__ = ['BagWriter', 'STORAGES', 'DISTRO_VERSION', 'running_distro', 'qos_from_rclpy', 'default_qos']

STORAGES = {'mcap': '.mcap', 'sqlite3': '.db3'}
#: metadata version written for each distro: Humble cannot parse version 9's QoS list.
DISTRO_VERSION = {'humble': 8, 'iron': 8, 'jazzy': 9, 'kilted': 9, 'rolling': 9}


def running_distro() -> str:
    """The ROS 2 distribution in use: ``ROS_DISTRO`` (a ROS install's setup script, the Makefile), else the
    installed rclpy wheel (``ros-jazzy-rclpy``: Jazzy; ``ros-rclpy`` 9.x: Kilted, 7.x: Jazzy), else Kilted."""
    import os
    from importlib import metadata
    env = os.environ.get('ROS_DISTRO', '').strip().lower()
    if env in DISTRO_VERSION:
        return env
    try:
        metadata.version('ros-jazzy-rclpy')
        return 'jazzy'
    except metadata.PackageNotFoundError:
        pass
    try:
        major = int(metadata.version('ros-rclpy').split('.')[0])
    except (metadata.PackageNotFoundError, ValueError):
        return 'kilted'
    return {7: 'jazzy', 9: 'kilted'}.get(major, 'kilted')


@functools.cache
def _block_index_type():
    """An MCAP MessageIndex whose ``records`` may hold (n, 2) uint64 arrays of (log_time, offset) rows beside
    the library's tuples (:meth:`_McapFile.write_many`), written in one piece: the record
    ``MessageIndex.write`` makes of the same rows, without two ``struct.pack`` calls per message."""
    from mcap.opcode import Opcode
    from mcap.records import MessageIndex

    class BlockIndex(MessageIndex):
        def write(self, stream):
            parts, loose = [], []
            for r in self.records:
                if isinstance(r, np.ndarray):
                    if loose:
                        parts.append(np.array(loose, np.uint64).reshape(-1, 2))
                        loose = []
                    parts.append(r)
                else:
                    loose.append(r)
            if loose:
                parts.append(np.array(loose, np.uint64).reshape(-1, 2))
            rows = np.concatenate(parts).astype('<u8') if parts else np.empty((0, 2), '<u8')
            stream.start_record(Opcode.MESSAGE_INDEX)
            stream.write2(self.channel_id)
            stream.write4(rows.size * 8)
            stream.write(rows.tobytes())
            stream.finish_record()

    return BlockIndex


class _McapFile:
    """One MCAP storage file (the storage-plugin interface BagWriter uses), on the ``mcap`` library.

    Schemas are the message definitions (``ros2msg``/``ros2idl``), channels carry
    rosbag2's ``offered_qos_profiles`` metadata, and the file ends with rosbag2's
    ``rosbag2`` metadata record, as rosbag2's own MCAP plugin writes them.
    """

    def __init__(self, path: Path, chunk_size: int):
        from mcap.writer import CompressionType, Writer
        self.file = open(path, 'xb')
        self.writer = Writer(self.file, chunk_size=chunk_size, compression=CompressionType.NONE)
        self.chunk_size = chunk_size
        self.writer.start('ros2', 'ros2_tire_ride')
        self.schemas: dict[str, int] = {}
        self.channels: dict[int, int] = {}
        self._unflushed = 0          # bytes added since the file position last moved
        self._pos = self.file.tell()

    def add_msgtype(self, connection: Connection) -> None:
        fmt = 'ros2msg' if connection.msgdef.format == MessageDefinitionFormat.MSG else 'ros2idl'
        self.schemas[connection.msgtype] = self.writer.register_schema(
            connection.msgtype, fmt, connection.msgdef.data.encode())

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        self.channels[connection.id] = self.writer.register_channel(
            connection.topic, connection.ext.serialization_format, self.schemas[connection.msgtype],
            {'offered_qos_profiles': offered_qos_profiles})

    def write(self, connection: Connection, timestamp: int, data) -> None:
        self.writer.add_message(self.channels[connection.id], log_time=timestamp, data=data,
                                publish_time=timestamp)
        self._unflushed += len(data) + 31           # message record overhead
        pos = self.file.tell()
        if pos != self._pos:
            self._pos, self._unflushed = pos, 0

    def write_many(self, connection: Connection, timestamps, rows) -> None:
        """Messages of one size at once (``rows``: a C-contiguous (K, bytes) uint8 array; ``timestamps``: K ns):
        the same file, byte for byte, as :meth:`write` of each in turn (``test/bag/test_bag_io.py``), with
        their records built by numpy.  mcap's Writer has no batch call, so this fills its open chunk and
        statistics the way ``Writer.add_message`` does (mcap is pinned to the version this was written and
        tested against, requirements-common.txt)."""
        from mcap.opcode import Opcode
        BlockIndex = _block_index_type()
        w = self.writer
        chunk, stats = w._Writer__chunk_builder, w._Writer__statistics
        channel = self.channels[connection.id]
        k, size = rows.shape
        if k == 0:
            return
        stamps = np.asarray(timestamps, np.uint64)
        rec = np.empty(k, np.dtype([('op', 'u1'), ('len', '<u8'), ('channel', '<u2'), ('sequence', '<u4'),
                                    ('log_time', '<u8'), ('publish_time', '<u8'), ('data', 'u1', (size,))]))
        rec['op'], rec['len'], rec['channel'], rec['sequence'] = Opcode.MESSAGE, 22 + size, channel, 0
        rec['log_time'] = rec['publish_time'] = stamps
        rec['data'] = rows
        raw = memoryview(rec.view(np.uint8))
        step = rec.itemsize
        t_list = stamps.tolist()
        i = 0
        while i < k:
            # messages up to the one after which the chunk exceeds chunk_size (add_message then closes it)
            room = self.chunk_size - chunk.count
            j = min(k, i + (room // step + 1 if room >= 0 else 1))
            part = t_list[i:j]
            base = chunk.count
            index = chunk.message_indices.get(channel)
            if type(index) is not BlockIndex:     # none yet, or the library's (from add_message): ours, in place
                index = chunk.message_indices[channel] = BlockIndex(channel_id=channel,
                                                                    records=index.records if index else [])
            index.records.append(np.column_stack((stamps[i:j], base + step * np.arange(j - i, dtype=np.uint64))))
            lo, hi = min(part), max(part)
            chunk.message_start_time = lo if chunk.num_messages == 0 else min(chunk.message_start_time, lo)
            chunk.message_end_time = max(chunk.message_end_time, hi)
            chunk.num_messages += j - i
            stats.message_start_time = lo if stats.message_count == 0 else min(stats.message_start_time, lo)
            stats.message_end_time = max(stats.message_end_time, hi)
            stats.channel_message_counts[channel] += j - i
            stats.message_count += j - i
            chunk.record_writer.write(raw[i * step:j * step])
            self._unflushed += (j - i) * step
            if chunk.count > self.chunk_size:
                w._Writer__finalize_chunk()
                pos = self.file.tell()
                if pos != self._pos:
                    self._pos, self._unflushed = pos, 0
            i = j

    def size(self) -> int:
        """Bytes of the file: on disk (or in the buffer) plus the open chunk."""
        return self._pos + self._unflushed

    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS."""
        self.writer.flush()
        self._pos, self._unflushed = self.file.tell(), 0

    def close(self, version: int, metadata: str) -> None:
        _ = version
        self.writer.add_metadata('rosbag2', {'serialized_metadata': metadata})
        self.writer.finish()
        self.file.close()

    def abort(self) -> None:
        self.file.close()


class _FileTarget:
    """Stands in for the bag directory when creating a rosbags storage writer.

    rosbags' storage writers name their file ``<dir>/<dir name><ext>``
    (``path / f'{path.name}.mcap'``); rosbag2 names split files
    ``<bag>_<i><ext>``.  ``target / anything`` returns the wanted file.
    """

    def __init__(self, file: Path):
        self.file = file
        self.name = file.stem

    def __truediv__(self, _other):
        return self.file


def default_qos(depth: int = 1000, reliable: bool = True, transient_local: bool = False) -> Qos:
    """A rosbags Qos record (what goes into ``offered_qos_profiles``); zero times = rmw defaults."""
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, int(depth),
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


def qos_from_rclpy(profile) -> Qos:
    """rosbags Qos from an rclpy QoSProfile (e.g. a publisher's offered profile)."""
    def enum(cls, value, default):
        try:
            return cls(int(value))
        except (ValueError, TypeError):
            return default

    def t(duration):
        # rmw's "infinite" is 2^63 - 1 ns = {9223372036 s, 854775807 ns}, as rosbag2 writes it
        ns = int(duration.nanoseconds) if hasattr(duration, 'nanoseconds') else 0
        ns = min(max(ns, 0), 2 ** 63 - 1)
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(enum(QosHistory, profile.history, QosHistory.UNKNOWN), int(profile.depth),
               enum(QosReliability, profile.reliability, QosReliability.UNKNOWN),
               enum(QosDurability, profile.durability, QosDurability.UNKNOWN),
               t(profile.deadline), t(profile.lifespan),
               enum(QosLiveliness, profile.liveliness, QosLiveliness.UNKNOWN),
               t(profile.liveliness_lease_duration), bool(profile.avoid_ros_namespace_conventions))


def yaml_text(obj) -> str:
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    s = StringIO()
    yaml.dump(obj, s)
    return s.getvalue()


class BagFile:
    """One storage file of the bag and its bookkeeping."""

    def __init__(self, path: Path, storage):
        self.path = path
        self.storage = storage
        self.start = 2 ** 63 - 1
        self.end = 0
        self.count = 0
        self.counts: dict[int, int] = {}
        self.bytes = 0

    def info(self) -> dict:
        start = self.start if self.count else 0
        return {'path': self.path.name, 'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': max(0, self.end - start) if self.count else 0},
                'message_count': self.count}


class BagWriter:
    """Writes a rosbag2 bag directory; use as a context manager or call open()/close().

    ``add_connection(topic, msgtype, qos)`` then ``write(connection, t_ns, data)``
    with serialized CDR ``data`` (bytes straight from an rclpy raw
    subscription, or from rosbags' serializer).  ``max_bag_size`` (bytes) and
    ``max_bag_duration`` (s) split the bag into further files, whichever
    comes first, as rosbag2 does; 0 disables.
    """

    def __init__(self, path, *, storage: str = 'mcap', version: int | None = None, distro: str | None = None,
                 typestore=None, max_bag_size: int = 0, max_bag_duration: float = 0.0,
                 custom_data: dict | None = None, flush_interval: float = 1.0, chunk_size: int = 1 << 18):
        self.path = Path(path)
        if storage not in STORAGES:
            raise BagError(self.path, f'storage {storage!r} is not supported; choose one of '
                           + ', '.join(STORAGES))
        distro = (running_distro() if distro is None else distro).lower()
        if distro not in DISTRO_VERSION:
            raise BagError(self.path, f'distro {distro!r} unknown; choose one of ' + ', '.join(DISTRO_VERSION))
        self.version = DISTRO_VERSION[distro] if version is None else int(version)
        if self.version not in (8, 9):
            raise BagError(self.path, f'metadata version {self.version} cannot be written (8 or 9)')
        if self.version > DISTRO_VERSION[distro]:         # (it was written, and Humble's rosbag2 fails on it)
            raise BagError(self.path, f'metadata version {self.version}: {distro} reads version '
                           f'{DISTRO_VERSION[distro]} at most')
        if max_bag_size < 0 or max_bag_duration < 0:
            raise BagError(self.path, 'split limits must be >= 0 (0 disables splitting)')
        self.storage_id = storage
        self.distro = distro
        self.typestore = typestore if typestore is not None else suite_typestore()
        self.max_bag_size = int(max_bag_size)
        self.max_bag_duration_ns = int(round(float(max_bag_duration) * 1e9))
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.flush_interval = float(flush_interval)
        self.chunk_size = int(chunk_size)
        self.connections: list[Connection] = []
        self.counts: dict[int, int] = {}
        self.files: list[BagFile] = []
        self._current: BagFile | None = None
        self._last_flush = time.monotonic()
        self.bytes_written = 0
        self.closed = False
        self._qos_yaml: dict[str, str] = {}

    # ---- lifecycle
    def __enter__(self):
        self.open()
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False

    def open(self):
        try:
            self.path.mkdir(mode=0o755, parents=True)
        except FileExistsError:
            raise BagError(self.path, 'exists already; choose a new output directory') from None
        except OSError as exc:
            raise BagError(self.path, f'cannot create the bag directory: {exc.strerror}') from None
        self._open_file()

    def _open_file(self):
        ext = STORAGES[self.storage_id]
        path = self.path / f'{self.path.name}_{len(self.files)}{ext}'
        try:
            if self.storage_id == 'mcap':
                storage = _McapFile(path, self.chunk_size)
            else:
                storage = Sqlite3Writer(_FileTarget(path), CompressionMode.NONE)
        except OSError as exc:
            raise BagError(path, f'cannot create storage file: {exc.strerror}') from None
        f = BagFile(path, storage)
        added = set()
        for c in self.connections:
            if c.msgtype not in added:
                storage.add_msgtype(c)
                added.add(c.msgtype)
            storage.add_connection(c, self._storage_qos(c))
        self.files.append(f)
        self._current = f

    def _dump_qos(self, qos):
        return dump_qos_v9(qos) if self.version >= 9 else dump_qos_v8(qos)

    def _storage_qos(self, c: Connection) -> str:
        dumped = self._dump_qos(list(c.ext.offered_qos_profiles))
        if isinstance(dumped, str):
            return dumped
        key = repr(dumped)                 # (a bag's topics mostly share one QoS: one YAML dump of each)
        if key not in self._qos_yaml:
            self._qos_yaml[key] = yaml_text(dumped).strip() if dumped else '[]'
        return self._qos_yaml[key]

    # ---- connections and messages
    def add_connection(self, topic: str, msgtype: str, qos=(), msgdef: str | None = None,
                       rihs01: str | None = None) -> Connection:
        """Register ``topic`` of ``msgtype``; the definition comes from the typestore."""
        if self._current is None:
            raise BagError(self.path, 'bag is not open')
        if msgdef is None or rihs01 is None:
            if msgtype not in self.typestore.fielddefs:
                raise BagError(self.path, f'topic {topic}: type {msgtype} is unknown (not in the '
                               'ROS 2 Kilted typestore nor in msg_defs/), so its definition cannot be stored')
            msgdef, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
            rihs01 = self.typestore.hash_rihs01(msgtype)
        fmt = MessageDefinitionFormat.IDL if msgdef.startswith('=' * 80 + '\nIDL: ') else MessageDefinitionFormat.MSG
        for c in self.connections:
            if c.topic == topic and c.msgtype == msgtype:
                return c
        conn = Connection(id=len(self.connections) + 1, topic=topic, msgtype=msgtype,
                          msgdef=MessageDefinition(fmt, msgdef), digest=rihs01, msgcount=0,
                          ext=ConnectionExtRosbag2(serialization_format='cdr',
                                                   offered_qos_profiles=list(qos)),
                          owner=self)
        storage = self._current.storage
        if all(c.msgtype != msgtype for c in self.connections):
            storage.add_msgtype(conn)
        storage.add_connection(conn, self._storage_qos(conn))
        self.connections.append(conn)
        self.counts[conn.id] = 0
        return conn

    def write(self, connection: Connection, timestamp: int, data) -> None:
        """Write one serialized message at ``timestamp`` (ns); splits first if a limit is reached."""
        f = self._current
        if self.max_bag_size or self.max_bag_duration_ns:
            if f.count and ((self.max_bag_size and self._file_size(f) >= self.max_bag_size) or
                            (self.max_bag_duration_ns and timestamp - f.start >= self.max_bag_duration_ns)):
                self.split()
                f = self._current
        f.storage.write(connection, timestamp, data)
        n = len(data)
        f.count += 1
        f.counts[connection.id] = f.counts.get(connection.id, 0) + 1
        f.bytes += n
        self.bytes_written += n
        if timestamp < f.start:
            f.start = timestamp
        if timestamp > f.end:
            f.end = timestamp
        self.counts[connection.id] += 1

    def write_many(self, connection: Connection, timestamps, rows) -> None:
        """Serialized messages of one size at once: ``rows`` a (K, bytes) uint8 array, a message per row, at
        ``timestamps`` (K ns); the bag is the one :meth:`write` of each in turn makes.  MCAP without
        splitting: records built by numpy (:meth:`_McapFile.write_many`); otherwise message by message."""
        rows = np.ascontiguousarray(rows, np.uint8)
        stamps = np.asarray(timestamps, np.int64).reshape(-1)
        if rows.ndim != 2 or rows.shape[0] != stamps.size:
            raise ValueError(f'rows: {stamps.size} messages wanted as a 2-D array, got shape {rows.shape}')
        if not stamps.size:
            return
        f = self._current
        if self.storage_id != 'mcap' or self.max_bag_size or self.max_bag_duration_ns:
            for t, row in zip(stamps.tolist(), rows):
                self.write(connection, t, row.tobytes())
            return
        f.storage.write_many(connection, stamps, rows)
        k, n = rows.shape
        f.count += k
        f.counts[connection.id] = f.counts.get(connection.id, 0) + k
        f.bytes += k * n
        self.bytes_written += k * n
        f.start = min(f.start, int(stamps.min()))
        f.end = max(f.end, int(stamps.max()))
        self.counts[connection.id] += k

    def _file_size(self, f: BagFile) -> int:
        """Bytes of the current file: on disk plus the MCAP chunk still in memory (sqlite: data + overhead)."""
        if self.storage_id == 'mcap':
            return f.storage.size()
        return f.bytes + 40 * f.count

    def maybe_flush(self, now: float | None = None) -> None:
        """Hand what is written to the OS every ``flush_interval`` s (commit sqlite, flush MCAP chunks)."""
        now = time.monotonic() if now is None else now
        if now - self._last_flush < self.flush_interval or self._current is None:
            return
        self._last_flush = now
        self.flush()

    def flush(self) -> None:
        s = self._current.storage
        if self.storage_id == 'mcap':
            s.flush()
        else:
            s.conn.commit()

    def split(self) -> None:
        """Close the current file and continue in ``<bag>_<i+1>``."""
        self._close_file(self._current)
        self._current = None
        self._write_metadata()
        self._open_file()

    def _close_file(self, f: BagFile):
        meta = self.metadata([f])['rosbag2_bagfile_information']
        f.storage.close(self.version, yaml_text(meta).strip())

    # ---- metadata
    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def metadata(self, files) -> dict:
        """The ``metadata.yaml`` document of ``files`` (:class:`BagFile`) with this writer's connections."""
        counted = [f for f in files if f.count]
        start = min((f.start for f in counted), default=0)
        end = max((f.end for f in counted), default=0)
        info = {
            'version': self.version,
            'storage_identifier': self.storage_id,
            'relative_file_paths': [f.path.name for f in files],
            'duration': {'nanoseconds': max(0, end - start)},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(f.count for f in files),
            'topics_with_message_count': [
                {'topic_metadata': {'name': c.topic, 'type': c.msgtype, 'serialization_format': 'cdr',
                                    'offered_qos_profiles': self._dump_qos(list(c.ext.offered_qos_profiles)),
                                    'type_description_hash': c.digest},
                 'message_count': sum(f.counts.get(c.id, 0) for f in files)}
                for c in self.connections],
            'compression_format': '',
            'compression_mode': '',
            'files': [f.info() for f in files],
            'custom_data': dict(self.custom_data) or None,
            'ros_distro': self.distro,
        }
        return {'rosbag2_bagfile_information': info}

    def _write_metadata(self):
        """metadata.yaml listing the finished files, replaced atomically."""
        files = [f for f in self.files if f is not self._current]
        tmp = self.path / 'metadata.yaml.tmp'
        tmp.write_text(yaml_text(self.metadata(files)), 'utf8')
        os.replace(tmp, self.path / 'metadata.yaml')

    def close(self) -> None:
        """Finish the current file and write the final ``metadata.yaml``."""
        if self.closed or self._current is None:
            return
        self._close_file(self._current)
        self._current = None
        self._write_metadata()
        self.closed = True

    def abort(self) -> None:
        """Close the files without finishing them (after an error)."""
        if self._current is not None:
            try:
                self._current.storage.abort()
            finally:
                self._current = None
        self.closed = True
