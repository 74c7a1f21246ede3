"""Bag writing and reading without ROS running: formats, independent readers, errors, analyze, simulate.

Independent checks: the ``mcap`` library and ``sqlite3`` read the files
(schemas, counts, definitions) and rclpy's own deserializer decodes the
payloads; the RIHS01 hashes are compared with the ones rosidl generated at
build time (share/ros2_tire_ride_msgs/msg/*.json); ``bag analyze`` against
numpy/scipy computed directly on the samples; ``bag simulate`` against the
block-lifted batch recursion of DiscreteModalModel.simulate driven by a
scipy CubicHermiteSpline of the road (a second implementation of the same
exact discretization).
"""
import json
import math
import shutil
import sqlite3
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.interpolate
import scipy.signal
import yaml

from ros2_tire_ride.bag.errors import BagError
from ros2_tire_ride.bag.reader import BagReader, bag_info, stamp_ns
from ros2_tire_ride.bag.typestore import (
    ACCEL_TYPE,
    ROAD_TYPE,
    STATE_TYPE,
    STATS_TYPE,
    SUITE_TOPICS,
    WRENCH_TYPE,
    msg_defs_dir,
    suite_typestore,
)
from ros2_tire_ride.bag.writer import BagWriter, default_qos
from ros2_tire_ride.model.parameters import load_parameter_file

from bag_support import CONFIG, ROOT, run_cli, run_main, write_road_bag

VALUES = load_parameter_file(CONFIG)
TS = suite_typestore()
T = TS.types


def _time(ns):
    return T['builtin_interfaces/msg/Time'](sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)


def _header(ns, frame='base_link'):
    return T['std_msgs/msg/Header'](stamp=_time(ns), frame_id=frame)


def ride_state(ns, k, period=0.005, **kw):
    """A RideState block of one sample (rosbags types); keyword values are the sample's fields."""
    f = dict(z_s=1e-3 * k, z_s_rate=0.1, hub_height=2e-3, tire_deflection=-1e-3, x_u=1e-6, t_z=100.0 + k,
             t_x=-20.0, a_s=0.5, road_elevation=0.0)
    f.update(kw)
    arrays = {key: np.array([float(v)]) for key, v in f.items()}
    return T[STATE_TYPE](header=_header(ns), sample_period=period, sequence=k, speed=19.2, omega_bar=60.0,
                         road_speed=19.2, bridged=0, **arrays)


# ---------------------------------------------------------------- names and types

def test_topic_names_and_types_agree_with_the_nodes():
    from geometry_msgs.msg import AccelStamped, WrenchStamped

    from ros2_tire_ride.nodes import common
    from ros2_tire_ride_msgs.msg import RideState, RideStatistics, RoadProfile, Spectrum

    def typename(cls):
        mod = cls.__module__.split('.')
        return f'{mod[0]}/{mod[1]}/{cls.__name__}'
    assert SUITE_TOPICS[common.ROAD_TOPIC] == typename(RoadProfile)
    assert SUITE_TOPICS[common.FORCE_TOPIC] == typename(WrenchStamped)
    assert SUITE_TOPICS[common.ACCEL_TOPIC] == typename(AccelStamped)
    assert SUITE_TOPICS[common.STATE_TOPIC] == typename(RideState)
    assert SUITE_TOPICS[common.STATS_TOPIC] == typename(RideStatistics)
    assert SUITE_TOPICS[common.SPECTRUM_TOPIC] == typename(Spectrum)
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu, JointState

    from ros2_tire_ride_msgs.msg import RideEstimate
    assert SUITE_TOPICS[common.IMU_TOPIC] == SUITE_TOPICS[common.HUB_IMU_TOPIC] == typename(Imu)
    assert SUITE_TOPICS[common.TRAVEL_TOPIC] == typename(JointState)
    assert SUITE_TOPICS[common.ESTIMATE_TOPIC] == typename(RideEstimate)
    assert SUITE_TOPICS[common.ESTIMATED_FORCE_TOPIC] == typename(WrenchStamped)
    assert SUITE_TOPICS[common.ESTIMATED_ROAD_TOPIC] == typename(RoadProfile)
    assert SUITE_TOPICS[common.ODOM_TOPIC] == typename(Odometry)
    # every topic the nodes name is recorded by default
    assert {v for k, v in vars(common).items() if k.endswith('_TOPIC')} <= set(SUITE_TOPICS)
    assert msg_defs_dir() == ROOT / 'msg_defs' / 'msg'


def test_msg_defs_fall_back_to_the_installed_share(monkeypatch, tmp_path):
    """Outside the source tree the definitions come from share/ros2_tire_ride_msgs/msg."""
    from ros2_tire_ride.bag import typestore
    monkeypatch.setattr(typestore, '__file__', str(tmp_path / 'a' / 'b' / 'typestore.py'))
    d = typestore.msg_defs_dir()
    assert d == Path(sys.prefix) / 'share' / 'ros2_tire_ride_msgs' / 'msg'
    for f in (ROOT / 'msg_defs' / 'msg').glob('*.msg'):
        if (d / f.name).exists():
            assert _msg_lines((d / f.name).read_text()) == _msg_lines(f.read_text())


def test_typestore_hashes_match_the_rosidl_build():
    """RIHS01 of the parsed msg_defs == the hashes rosidl generated for the installed package."""
    share = Path(sys.prefix) / 'share' / 'ros2_tire_ride_msgs' / 'msg'
    for js in sorted(share.glob('*.json')):
        doc = json.loads(js.read_text())
        want = {h['type_name']: h['hash_string'] for h in doc['type_hashes']}
        name = f'ros2_tire_ride_msgs/msg/{js.stem}'
        assert TS.hash_rihs01(name) == want[name]


# ---------------------------------------------------------------- write / read

def _write_sample_bag(path, storage='mcap', distro='kilted', n=300, **kw):
    """Road, state and a report with known contents, written from rclpy-serialized bytes (as the recorder)."""
    from rclpy.serialization import serialize_message

    from ros2_tire_ride_msgs.msg import RideState, RideStatistics, RoadProfile

    sent = {'/road/profile': [], '/ride/state': [], '/ride/statistics': []}
    with BagWriter(path, storage=storage, distro=distro, **kw) as w:
        c_road = w.add_connection('/road/profile', ROAD_TYPE, [default_qos(1000)])
        c_state = w.add_connection('/ride/state', STATE_TYPE, [default_qos(1000)])
        c_stats = w.add_connection('/ride/statistics', STATS_TYPE, [default_qos(10)])
        for k in range(n):
            ns = 1_000_000_000 + k * 5_000_000
            r = RoadProfile()
            r.header.stamp.sec, r.header.stamp.nanosec = divmod(ns, 10 ** 9)
            r.header.frame_id = 'road'
            r.sample_period, r.sequence, r.speed = 0.001, 5 * k, 19.2
            r.distance = [0.096 * k + 0.0192 * i for i in range(5)]
            r.elevation, r.elevation_rate = [1e-3 * math.sin(k + 0.2 * i) for i in range(5)], [0.01] * 5
            w.write(c_road, ns, bytes(serialize_message(r)))
            sent['/road/profile'].append(r)
            s = RideState()
            s.header.stamp.sec, s.header.stamp.nanosec = divmod(ns, 10 ** 9)
            s.header.frame_id = 'base_link'
            s.sample_period, s.sequence, s.speed = 0.0005, 10 * k, 19.2
            for f in ('road_elevation', 'z_s', 'z_s_rate', 'hub_height', 'x_u', 't_x'):
                setattr(s, f, [1e-3 * k] * 10)      # every array filled, as the node does (rosbags cannot
            s.t_z, s.a_s = [100.0 + k + 0.1 * i for i in range(10)], [0.01 * k] * 10     # read empty ones)
            s.tire_deflection = [-1e-4 * k] * 10
            w.write(c_state, ns, bytes(serialize_message(s)))
            sent['/ride/state'].append(s)
            if k % 100 == 99:
                st = RideStatistics()
                st.header.stamp.sec, st.header.stamp.nanosec = divmod(ns, 10 ** 9)
                st.window_length, st.sample_count, st.averaging = 5.0, k + 1, 'sliding'
                st.signal_names, st.units = ['T_z', 'a_s'], ['N', 'm/s^2']
                st.mean_squares, st.rms = [1.5, 2.5], [math.sqrt(1.5), math.sqrt(2.5)]
                w.write(c_stats, ns, bytes(serialize_message(st)))
                sent['/ride/statistics'].append(st)
    return sent


def _ros_equal(a, b):
    """Field-wise equality of two rclpy messages (the bytes may differ in CDR padding)."""
    return a == b


@pytest.mark.parametrize('storage,distro,version', [('mcap', 'kilted', 9), ('sqlite3', 'kilted', 9),
                                                    ('mcap', 'humble', 8), ('sqlite3', 'humble', 8)])
def test_round_trip_and_metadata_versions(tmp_path, storage, distro, version):
    from rclpy.serialization import deserialize_message

    from ros2_tire_ride_msgs.msg import RideState, RideStatistics, RoadProfile
    bag = tmp_path / 'b'
    sent = _write_sample_bag(bag, storage, distro)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == version and meta['storage_identifier'] == storage
    assert meta['ros_distro'] == distro
    assert meta['relative_file_paths'] == [f'b_0.{"mcap" if storage == "mcap" else "db3"}']
    qos = meta['topics_with_message_count'][0]['topic_metadata']['offered_qos_profiles']
    if version == 9:
        # v9: a YAML list with enum names (Jazzy, Kilted)
        assert isinstance(qos, list) and qos[0]['reliability'] == 'reliable' and qos[0]['depth'] == 1000
    else:
        # v8 (Humble can parse it): a YAML string with enum values
        assert isinstance(qos, str) and yaml.safe_load(qos)[0]['reliability'] == 1
    assert {t['topic_metadata']['name']: t['message_count'] for t in meta['topics_with_message_count']} == \
        {k: len(v) for k, v in sent.items()}
    classes = {'/road/profile': RoadProfile, '/ride/state': RideState, '/ride/statistics': RideStatistics}
    with BagReader(bag) as b:
        assert b.version == version and b.storage_id == storage
        got = {k: [] for k in sent}
        for topic, typ, t_ns, raw in b.messages():
            got[topic].append((t_ns, raw, b.decode(raw, typ, topic)))
    for topic, msgs in sent.items():
        assert len(got[topic]) == len(msgs)
        for m, (t_ns, raw, dec) in zip(msgs, got[topic]):
            assert t_ns == stamp_ns(m.header.stamp)
            assert _ros_equal(deserialize_message(raw, classes[topic]), m)       # rclpy reads the stored bytes
            assert dec.header.stamp.sec == m.header.stamp.sec and dec.header.frame_id == m.header.frame_id
    st = got['/ride/statistics'][-1][2]
    assert list(st.signal_names) == ['T_z', 'a_s'] and list(st.mean_squares) == [1.5, 2.5]


def _msg_lines(text):
    """Field lines of a .msg text (no comments, no blank lines, single spaces)."""
    out = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if line:
            out.append(' '.join(line.split()))
    return out


def test_mcap_library_confirms_the_bag(tmp_path):
    """The mcap library (independent reader): schemas with the definitions, channels, counts, payloads."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    from ros2_tire_ride_msgs.msg import RideState, RoadProfile
    bag = tmp_path / 'm'
    sent = _write_sample_bag(bag, 'mcap')
    with open(bag / 'm_0.mcap', 'rb') as f:
        r = make_reader(f)
        assert r.get_header().profile == 'ros2'
        s = r.get_summary()
        schemas = {sc.name: sc for sc in s.schemas.values()}
        for name in ('RoadProfile', 'RideState', 'RideStatistics'):
            sc = schemas[f'ros2_tire_ride_msgs/msg/{name}']
            assert sc.encoding == 'ros2msg'
            text = sc.data.decode()
            # the custom definition itself, then the nested ones (std_msgs/Header, builtin_interfaces/Time)
            first = text.split('=' * 80)[0]
            assert _msg_lines(first) == _msg_lines((msg_defs_dir() / f'{name}.msg').read_text())
            assert 'MSG: std_msgs/Header' in text and 'MSG: builtin_interfaces/Time' in text
        channels = {c.topic: c for c in s.channels.values()}
        assert set(channels) == set(sent)
        assert all(c.message_encoding == 'cdr' for c in channels.values())
        counts = s.statistics.channel_message_counts
        assert {c.topic: counts[cid] for cid, c in s.channels.items()} == {k: len(v) for k, v in sent.items()}
        got = {'/road/profile': [], '/ride/state': []}
        for _sc, ch, msg in r.iter_messages(topics=list(got)):
            cls = RoadProfile if ch.topic == '/road/profile' else RideState
            got[ch.topic].append((msg.log_time, deserialize_message(msg.data, cls)))
    for topic, msgs in got.items():
        assert [m for _, m in msgs] == sent[topic]
        assert [t for t, _ in msgs] == [stamp_ns(m.header.stamp) for m in sent[topic]]


def test_sqlite3_confirms_the_bag(tmp_path):
    from rclpy.serialization import deserialize_message

    from ros2_tire_ride_msgs.msg import RideState
    bag = tmp_path / 's'
    sent = _write_sample_bag(bag, 'sqlite3')
    db = sqlite3.connect(bag / 's_0.db3')
    topics = {name: (tid, typ, h) for tid, name, typ, h in
              db.execute('SELECT id, name, type, type_description_hash FROM topics')}
    assert set(topics) == set(sent)
    for name, msgs in sent.items():
        (n,) = db.execute('SELECT COUNT(*) FROM messages WHERE topic_id = ?', (topics[name][0],)).fetchone()
        assert n == len(msgs)
        assert topics[name][2] == TS.hash_rihs01(topics[name][1])
    defs = {t: (enc, text) for t, enc, text in
            db.execute('SELECT topic_type, encoding, encoded_message_definition FROM message_definitions')}
    enc, text = defs[STATE_TYPE]
    assert enc == 'ros2msg'
    assert _msg_lines(text.split('=' * 80)[0]) == _msg_lines((msg_defs_dir() / 'RideState.msg').read_text())
    rows = db.execute('SELECT timestamp, data FROM messages WHERE topic_id = ? ORDER BY id',
                      (topics['/ride/state'][0],)).fetchall()
    assert [deserialize_message(bytes(d), RideState) for _, d in rows] == sent['/ride/state']
    db.close()


def test_split_by_size_and_by_duration(tmp_path):
    from mcap.reader import make_reader
    bag = tmp_path / 'split'
    sent = _write_sample_bag(bag, 'mcap', n=2000, max_bag_size=60_000)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    files = meta['relative_file_paths']
    assert len(files) >= 3 and files == [f'split_{i}.mcap' for i in range(len(files))]
    assert sum(f['message_count'] for f in meta['files']) == meta['message_count'] == sum(map(len, sent.values()))
    for f in files:
        assert (bag / f).stat().st_size < 60_000 + 2 ** 20 + 50_000     # split once past the limit
        with open(bag / f, 'rb') as fh:
            assert make_reader(fh).get_summary().statistics.message_count > 0
    with BagReader(bag) as b:
        stamps = [t for _, _, t, _ in b.messages(['/ride/state'])]
    assert stamps == [stamp_ns(m.header.stamp) for m in sent['/ride/state']]

    bag = tmp_path / 'dur'
    _write_sample_bag(bag, 'sqlite3', n=1000, max_bag_duration=1.0)       # 5 s of messages
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert len(meta['relative_file_paths']) == 5
    assert all(f['duration']['nanoseconds'] < 1_000_000_000 for f in meta['files'])
    assert bag_info(bag)['message_count'] == 2 * 1000 + 10


@pytest.mark.parametrize('storage, split', [('mcap', 0), ('mcap', 40_000), ('sqlite3', 0)])
def test_messages_written_at_once_make_the_bag_written_one_by_one(tmp_path, storage, split):
    """BagWriter.write_many (bag simulate's batches; MCAP records built by numpy inside mcap's open chunk)
    against write of each message in turn: the same files, byte for byte, and the same metadata.yaml, over
    chunks of 3000 bytes that batches fill and overflow, empty and one-message batches, single writes
    between them, three topics of other sizes; with splitting and for sqlite3 the message-by-message path."""
    rng = np.random.default_rng(5)
    plan, t = [], 1_000_000_000
    for _ in range(60):
        topic, size, k = int(rng.integers(0, 3)), (40, 97, 300)[int(rng.integers(0, 3))], int(rng.integers(0, 40))
        stamps = t + np.cumsum(rng.integers(0, 3_000_000, k)).astype(np.int64)
        t = int(stamps[-1]) if k else t
        plan.append((topic, bool(rng.integers(0, 4) == 0), stamps, rng.integers(0, 256, (k, size), np.uint8)))
    bags = {}
    for how in ('many', 'one'):
        bag = tmp_path / how / 'bag'               # (the name is in the files)
        with BagWriter(bag, storage=storage, distro='jazzy', chunk_size=3000, max_bag_size=split) as w:
            conns = [w.add_connection(f'/t{i}', STATE_TYPE, [default_qos(10)]) for i in range(3)]
            for topic, single, stamps, rows in plan:
                if how == 'many' and not single:
                    w.write_many(conns[topic], stamps, rows)
                else:
                    for ts_, row in zip(stamps.tolist(), rows):
                        w.write(conns[topic], ts_, row.tobytes())
        bags[how] = bag
    contents = {}
    for how, bag in bags.items():
        contents[how] = {p.name: p.read_bytes() for p in bag.iterdir() if p.suffix != '.db3'}   # (sqlite: pages)
    assert contents['many'].keys() == contents['one'].keys()
    assert len(contents['one']) >= (4 if split else 1 if storage == 'sqlite3' else 2)     # split: 3+ files
    for name, data in contents['many'].items():
        assert data == contents['one'][name], name
    if storage == 'mcap' and not split:
        from mcap.reader import make_reader
        with open(bags['many'] / 'bag_0.mcap', 'rb') as fh:
            assert make_reader(fh).get_summary().statistics.chunk_count > 20     # batches across chunks
    with BagReader(bags['many']) as r:
        got = [(topic, t_ns, bytes(raw)) for topic, _, t_ns, raw in r.messages()]
    want = sorted(((f'/t{topic}', t_ns, row.tobytes()) for topic, _, stamps, rows in plan
                   for t_ns, row in zip(stamps.tolist(), rows)), key=lambda m: m[1])
    assert sorted(got, key=lambda m: m[1]) == want
    with BagWriter(tmp_path / 'bad', storage=storage) as w:
        c = w.add_connection('/t', STATE_TYPE)
        with pytest.raises(ValueError, match='3 messages wanted as a 2-D array'):
            w.write_many(c, [1, 2, 3], np.zeros((2, 8), np.uint8))


def test_finished_split_files_survive_an_unfinished_one(tmp_path):
    """After a split, metadata.yaml lists the finished files: readable even if the writer never closes."""
    bag = tmp_path / 'crash'
    w = BagWriter(bag, storage='mcap')
    w.open()
    c = w.add_connection('/ride/state', STATE_TYPE)
    for k in range(50):
        w.write(c, k, bytes(TS.serialize_cdr(ride_state(k, k), STATE_TYPE)))
    w.split()
    for k in range(50, 80):
        w.write(c, k, bytes(TS.serialize_cdr(ride_state(k, k), STATE_TYPE)))
    # "killed" here: the second file is unfinished
    with BagReader(bag) as b:
        assert [m.t_z[0] for _, m in b.read('/ride/state')] == [100.0 + k for k in range(50)]
    w.abort()


# ---------------------------------------------------------------- bags of rosbag2 itself (versions 5-9)

def _as_version(src: Path, dst: Path, version: int):
    """Rewrite metadata.yaml into the layout rosbag2 wrote at ``version`` (keys it did not have removed)."""
    shutil.copytree(src, dst)
    for f in dst.iterdir():
        if f.name.startswith(src.name):
            f.rename(dst / f.name.replace(src.name, dst.name))
    doc = yaml.safe_load((dst / 'metadata.yaml').read_text())
    info = doc['rosbag2_bagfile_information']
    info['version'] = version
    info['relative_file_paths'] = [p.replace(src.name, dst.name) for p in info['relative_file_paths']]
    for f in info['files']:
        f['path'] = f['path'].replace(src.name, dst.name)
    for t in info['topics_with_message_count']:
        q = t['topic_metadata']['offered_qos_profiles']
        if version < 9 and not isinstance(q, str):
            # before 9: the profiles as a YAML string with enum values
            from rosbags.rosbag2.metadata import dump_qos_v8, parse_qos
            t['topic_metadata']['offered_qos_profiles'] = dump_qos_v8(parse_qos(q))
        if version < 7:
            t['topic_metadata'].pop('type_description_hash', None)
    if version < 8:
        info.pop('ros_distro', None)
    if version < 6:
        info.pop('custom_data', None)
    (dst / 'metadata.yaml').write_text(yaml.safe_dump(doc))


def _humble_sqlite_bag(path: Path, topics):
    """A bag as rosbag2 Humble writes it: sqlite3 without message definitions, metadata version 5."""
    path.mkdir()
    db = sqlite3.connect(path / f'{path.name}_0.db3')
    db.executescript('''
        CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
        INSERT INTO schema VALUES (3, 'humble');
        CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
                            serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
        CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL,
                              data BLOB NOT NULL);
        CREATE INDEX timestamp_idx ON messages (timestamp ASC);''')
    entries, total, t_min, t_max = [], 0, None, None
    for i, (name, typ, msgs) in enumerate(topics, 1):
        db.execute('INSERT INTO topics VALUES (?, ?, ?, ?, ?)', (i, name, typ, 'cdr', ''))
        for t_ns, data in msgs:
            db.execute('INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)', (i, t_ns, data))
            t_min = t_ns if t_min is None else min(t_min, t_ns)
            t_max = t_ns if t_max is None else max(t_max, t_ns)
        total += len(msgs)
        entries.append({'topic_metadata': {'name': name, 'type': typ, 'serialization_format': 'cdr',
                                           'offered_qos_profiles': ''}, 'message_count': len(msgs)})
    db.commit()
    db.close()
    meta = {'rosbag2_bagfile_information': {
        'version': 5, 'storage_identifier': 'sqlite3', 'relative_file_paths': [f'{path.name}_0.db3'],
        'duration': {'nanoseconds': t_max - t_min}, 'starting_time': {'nanoseconds_since_epoch': t_min},
        'message_count': total, 'topics_with_message_count': entries, 'compression_format': '',
        'compression_mode': '',
        'files': [{'path': f'{path.name}_0.db3', 'starting_time': {'nanoseconds_since_epoch': t_min},
                   'duration': {'nanoseconds': t_max - t_min}, 'message_count': total}]}}
    (path / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    return path


@pytest.mark.parametrize('version', [5, 6, 7, 8, 9])
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_reads_rosbag2_metadata_versions_5_to_9(tmp_path, version, storage):
    src = tmp_path / 'src'
    sent = _write_sample_bag(src, storage, n=50)
    dst = tmp_path / f'v{version}'
    _as_version(src, dst, version)
    with BagReader(dst) as b:
        assert b.version == version
        assert [list(m.t_z) for _, m in b.read('/ride/state')] == [list(m.t_z) for m in sent['/ride/state']]


def test_custom_types_resolved_from_msg_defs_when_the_bag_has_no_definitions(tmp_path):
    states = [(1_000_000_000 + k * 5_000_000, bytes(TS.serialize_cdr(ride_state(1_000_000_000 + k * 5_000_000, k),
                                                                      STATE_TYPE))) for k in range(40)]
    bag = _humble_sqlite_bag(tmp_path / 'humble', [('/ride/state', STATE_TYPE, states)])
    with BagReader(bag) as b:
        assert b.version == 5
        (top,) = b.topics()
        assert not top.has_definition and top.known_type
        assert [m.t_z[0] for _, m in b.read('/ride/state')] == [100.0 + k for k in range(40)]
    r = run_main('analyze', str(bag), '--window', '0.1', '--no-predict', '--json')
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)['sample_count'] == 20


# ---------------------------------------------------------------- errors: file and problem, exit 2, no traceback

def _fails(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert 'Traceback' not in r.stderr and 'Traceback' not in r.stdout, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    for n in needles:
        assert n in r.stderr, (n, r.stderr)


@pytest.fixture(scope='module')
def good_bag(tmp_path_factory):
    d = tmp_path_factory.mktemp('good')
    _write_sample_bag(d / 'good', 'mcap', n=2000)
    return d / 'good'


def test_truncated_and_corrupt_storage_files(tmp_path, good_bag):
    trunc = tmp_path / 'trunc'
    shutil.copytree(good_bag, trunc)
    f = trunc / 'good_0.mcap'
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    _fails(run_cli('info', str(trunc)), str(f), 'truncated or corrupt')             # the real console script
    _fails(run_main('analyze', str(trunc), tire_ride=True), str(f), 'truncated or corrupt')

    # bytes overwritten inside a chunk: rosbags writes no chunk CRC, so the record structure breaks
    bad = tmp_path / 'bad'
    shutil.copytree(good_bag, bad)
    f = bad / 'good_0.mcap'
    data = bytearray(f.read_bytes())
    data[5000:9000] = bytes(range(256)) * 15 + bytes(160)
    f.write_bytes(bytes(data))
    _fails(run_main('info', str(bad), '--verify'), str(f), 'corrupt')
    _fails(run_cli('analyze', str(bad), '--no-predict', tire_ride=True), str(f), 'corrupt')

    empty = tmp_path / 'empty'
    shutil.copytree(good_bag, empty)
    (empty / 'good_0.mcap').write_bytes(b'')
    _fails(run_main('info', str(empty)), 'good_0.mcap', 'empty')

    db = tmp_path / 'db'
    _write_sample_bag(db, 'sqlite3', n=100)
    (db / 'db_0.db3').write_bytes(b'not a database at all' * 100)
    _fails(run_main('info', str(db)), 'db_0.db3', 'sqlite3')


def test_missing_or_broken_metadata(tmp_path, good_bag):
    nometa = tmp_path / 'nometa'
    shutil.copytree(good_bag, nometa)
    (nometa / 'metadata.yaml').unlink()
    _fails(run_cli('info', str(nometa)), str(nometa / 'metadata.yaml'), 'missing', 'good_0.mcap')
    _fails(run_main('simulate', str(nometa), '--params', str(CONFIG), '--out', str(tmp_path / 'o')),
           'metadata.yaml', 'missing')
    assert not (tmp_path / 'o').exists()
    # a bare storage file needs no metadata
    r = run_main('info', str(nometa / 'good_0.mcap'), '--json')
    assert r.returncode == 0 and json.loads(r.stdout)['message_count'] == 2 * 2000 + 20

    broken = tmp_path / 'broken'
    shutil.copytree(good_bag, broken)
    (broken / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed\n')
    _fails(run_main('info', str(broken)), 'metadata.yaml', 'not valid YAML')
    (broken / 'metadata.yaml').write_text('something: else\n')
    _fails(run_main('info', str(broken)), 'metadata.yaml', 'rosbag2_bagfile_information')

    lost = tmp_path / 'lost'
    shutil.copytree(good_bag, lost)
    (lost / 'good_0.mcap').rename(lost / 'elsewhere.mcap')
    _fails(run_main('info', str(lost)), str(lost / 'good_0.mcap'), 'missing')

    _fails(run_main('info', str(tmp_path / 'nowhere')), 'nowhere', 'no such bag')
    _fails(run_main('info', str(CONFIG)), 'ride.yaml', 'unrecognized storage file')


@pytest.mark.parametrize('args, needles', [
    (['--clock', '--lockstep', '1', '--lockstep-lead', '-1'],
     ['--lockstep-lead', '-1.0', '(0.05, 60]', 'lockstep.lead']),
    (['--clock', '--lockstep', '1', '--lockstep-lead', 'nan'], ['--lockstep-lead', 'nan', 'not finite']),
    (['--clock', '--lockstep', '1', '--lockstep-timeout', '0'], ['--lockstep-timeout', '(0.5, 3600]']),
    (['--clock', '--lockstep', '-3'], ['--lockstep', '-3', '[0, 10000]']),
    (['--wait-for-subscribers', '-2'], ['--wait-for-subscribers', '-2', '[0, 10000]']),
    (['--clock', '-5'], ['--clock -5 Hz', '(0, 10000]']),
    (['--clock', 'nan'], ['--clock nan Hz', '(0, 10000]']),
    (['-r', 'inf'], ['--rate inf', 'finite']),
    (['-r', '0'], ['--rate 0', 'with --lockstep']),
    (['--lockstep', '1'], ['--lockstep needs --clock']),
])
def test_play_refuses_options_out_of_range(good_bag, args, needles):
    """Before anything is opened or published: a negative lead waited forever, a nan lead raised a traceback,
    -3 consumers and a clock of -5 Hz were taken and shown as such, -r inf published the bag at once."""
    from ros2_tire_ride.bag.cli import build_ride_bag_parser
    from ros2_tire_ride.bag.player import check_play_options
    opts = build_ride_bag_parser().parse_args(['play', str(good_bag), *args])
    with pytest.raises(BagError) as err:
        check_play_options(opts)
    for n in needles:
        assert n in str(err.value), (n, str(err.value))


def test_play_refusal_from_the_console_script(good_bag):
    _fails(run_cli('play', str(good_bag), '--clock', '--lockstep', '1', '--lockstep-lead', 'nan'),
           'ride_bag play: error: --lockstep-lead', 'not finite')
    _fails(run_cli('play', str(good_bag), '-r', '1e-300'), '--rate 1e-300', '>= 0.001')     # waited for ever
    # rclpy's own refusals, raised as tracebacks before
    _fails(run_cli('play', str(good_bag), '--node-name', 'bad name'), "--node-name 'bad name'", 'not a valid')
    _fails(run_cli('play', str(good_bag), '-m', '/road/profile:=bad name'), "'/bad name' is not a valid topic")
    _fails(run_cli('play', str(good_bag), '-m', '/nope:=/x'), '--remap of a topic not played: /nope')    # ignored
    _fails(run_cli('play', str(good_bag), '--wait-timeout', '5'), '--wait-timeout applies to --wait-for-subscribers')
    for opt, value in (('--delay', 'inf'), ('--delay', '1e308'), ('--wait-timeout', '1e308')):
        r = run_cli('play', str(good_bag), opt, value)                # argparse: usage and the error
        assert r.returncode == 2 and 'allowed [0, 1e+07] s' in r.stderr and 'Traceback' not in r.stderr, r.stderr


def test_record_refusals_leave_nothing_behind(tmp_path):
    out = tmp_path / 'rec'
    _fails(run_cli('record', '-o', str(out), '--node-name', 'bad name', '/road/profile'), '--node-name')
    _fails(run_cli('record', '-o', str(out), '-b', '1', '/road/profile'), '--max-bag-size 1', 'at least 16384')
    _fails(run_cli('record', '-o', str(out), '--max-total-size', '-1', '/road/profile'), '--max-total-size -1')
    _fails(run_cli('record', '-o', str(out), '--custom-data', 'k=1', 'k=2', '/road/profile'), "key 'k' given twice")
    _fails(run_cli('record', '-o', str(out), '--custom-data', '=x', '/road/profile'), 'the KEY is empty')
    _fails(run_cli('record', '-o', str(out), '--distro', 'humble', '--metadata-version', '9', '/road/profile'),
           'metadata version 9: humble reads version 8 at most')
    r = run_cli('record', '-o', str(out), '-d', '1e308', '/road/profile')
    assert r.returncode == 2 and 'allowed [0, 1e+07] s' in r.stderr and 'Traceback' not in r.stderr, r.stderr
    _fails(run_cli('record', '-o', str(out), '--include-hidden-topics', '/road/profile'),      # was ignored
           '--include-hidden-topics applies to --all only')
    # the suite's recorder waits for the nodes' publishers before it joins the lockstep (launcher.Suite)
    _fails(run_cli('record', '-o', str(out), '--wait-for-publishers', '/road/profile', '--topics', '/road/profile'),
           '--wait-for-publishers needs --use-sim-time')
    for item, needle in (('/road/profile:0', 'N must be a whole number in [1, 1000]'),
                         ('/road/profile:2 /road/profile', "'/road/profile' given twice"),
                         ('/road/profile:x', 'N must be a whole number'), (':2', 'expected TOPIC or TOPIC:N'),
                         ('/ride/state', '/ride/state: not a recorded topic (recorded: /clock, /road/profile)'),
                         ('bad-name', "--wait-for-publishers: invalid topic name 'bad-name'")):
        _fails(run_cli('record', '-o', str(out), '--use-sim-time', '--topics', '/road/profile',
                       '--wait-for-publishers', *item.split()), needle)
    assert not out.exists()


def test_unknown_type_and_wrong_topics(tmp_path, good_bag):
    data = [(k, b'\x00\x01\x00\x00' + bytes(12)) for k in range(5)]
    bag = _humble_sqlite_bag(tmp_path / 'unknown', [('/ride/state', 'foo_msgs/msg/Bar', data)])
    r = run_main('info', str(bag))
    assert r.returncode == 0 and 'foo_msgs/msg/Bar' in r.stdout and 'Definition: missing' in r.stdout
    _fails(run_main('info', str(bag), '--verify'), str(bag), 'foo_msgs/msg/Bar is unknown')
    _fails(run_main('analyze', str(bag), tire_ride=True), str(bag), 'foo_msgs/msg/Bar', 'unknown')
    _fails(run_cli('play', str(bag), '--topics', '/ride/state'), str(bag), 'foo_msgs/msg/Bar')
    # wrong inputs for the tools
    _fails(run_main('simulate', str(good_bag), '--params', str(CONFIG), '--out', str(good_bag)), 'exists already')
    _fails(run_main('analyze', str(good_bag), '--topic', '/road/profile', tire_ride=True),
           'type ros2_tire_ride_msgs/msg/RoadProfile, not ros2_tire_ride_msgs/msg/RideState')
    _fails(run_main('analyze', str(good_bag), '--window', '-1', tire_ride=True), '--window: -1.0', 'spectral.window')
    _fails(run_main('analyze', str(good_bag), '--end', '0.5'), 'no /ride/state sample')
    _fails(run_main('analyze', str(good_bag), '--spectra', tire_ride=True), '--spectra', 'give --json too')
    band = tmp_path / 'band.yaml'
    band.write_text(CONFIG.read_text().replace('n_min: 0.01', 'n_min: 5.0').replace('n_max: 10.0', 'n_max: 1.0'))
    _fails(run_main('analyze', str(good_bag), '--params', str(band), tire_ride=True),     # every prediction NaN,
           'road.n_min: 5 must be below')                                                  # and exit 0
    for end in ('nan', 'inf', '100'):      # a traceback, an OverflowError, an empty window of NaN and exit 0
        _fails(run_main('analyze', str(good_bag), f'--end={end}'), f'--end {end} s: allowed up to the last')
    _fails(run_main('simulate', str(good_bag), '--out', str(tmp_path / 'x')), '--params FILE is required')
    states = tmp_path / 'states'
    with BagWriter(states) as w:
        c = w.add_connection('/ride/state', STATE_TYPE)
        w.write(c, 1, bytes(TS.serialize_cdr(ride_state(1, 0), STATE_TYPE)))
    _fails(run_main('simulate', str(states), '--params', str(CONFIG), '--out', str(tmp_path / 'y'), tire_ride=True),
           'no topic of type ros2_tire_ride_msgs/msg/RoadProfile')
    assert not (tmp_path / 'y').exists()


def test_writer_refuses_existing_directories_and_unknown_types(tmp_path):
    with pytest.raises(BagError, match='exists already'):
        BagWriter(tmp_path).open()
    with BagWriter(tmp_path / 'w') as w:
        with pytest.raises(BagError, match='foo_msgs/msg/Bar is unknown'):
            w.add_connection('/x', 'foo_msgs/msg/Bar')
    with pytest.raises(BagError, match='storage'):
        BagWriter(tmp_path / 'v', storage='rosbag1')


# ---------------------------------------------------------------- analyze

FS = 2000.0
BLOCK = 10
AMPL = np.array([300.0, 40.0, 2e-3, 1e-5, 0.01, 1.5])          # T_z, T_x, Z_u, X_u, Z_s, a_s
FREQ = np.array([12.0, 31.0, 7.0, 3.0, 1.5, 20.0])
FIELDS = ('t_z', 't_x', 'tire_deflection', 'x_u', 'z_s', 'a_s')
T0 = 2_000_000_000


def _block(k0, Y, speed=19.2):
    arrays = {f: np.ascontiguousarray(Y[k0:k0 + BLOCK, j]) for j, f in enumerate(FIELDS)}
    zeros = np.zeros(BLOCK)
    ns = T0 + round(k0 * 1e9 / FS)
    return ns, T[STATE_TYPE](header=_header(ns), sample_period=1 / FS, sequence=k0, speed=speed, omega_bar=60.0,
                             road_speed=speed, bridged=0, road_elevation=zeros, z_s_rate=zeros, hub_height=zeros,
                             **arrays)


def _sine_bag(path, n=13_000, bad=(), malformed=(), speed=19.2):
    """ride/state blocks of sines at 2 kHz; ``bad``: samples with a NaN in a_s; the block at 2.5 s is
    sent twice (its samples dropped as backwards the second time); ``malformed``: blocks (their first
    sample) sent with sample_period 0 or, every other one, a t_x of 9 samples."""
    t = np.arange(n) / FS
    Y = AMPL * np.sin(2 * np.pi * FREQ * t[:, None] + 0.3)
    Yb = Y.copy()
    for k in bad:
        Yb[k, 5] = math.nan
    with BagWriter(path) as w:
        c = w.add_connection('/ride/state', STATE_TYPE)
        for k0 in range(0, n, BLOCK):
            ns, m = _block(k0, Yb, speed)
            if k0 in malformed:
                if malformed.index(k0) % 2:
                    m.t_x = m.t_x[:9]
                else:
                    m.sample_period = 0.0
            w.write(c, ns, bytes(TS.serialize_cdr(m, STATE_TYPE)))
            if k0 == 1000:
                w.write(c, ns, bytes(TS.serialize_cdr(m, STATE_TYPE)))
    return Y


def test_analyze_equals_direct_numpy_and_scipy(tmp_path):
    from ros2_tire_ride.bag.analyze import analyze_bag
    bag = tmp_path / 'sines'
    Y = _sine_bag(bag, bad=(7000,))
    values = dict(VALUES, **{'spectral.window': 2.0, 'spectral.segment_length': 1000})
    a = analyze_bag(bag, values, predict=False)
    assert a.sample_count == 4000 and a.messages == 1301 and a.fs == FS
    assert a.counters == {'received': 12999, 'lost': 0, 'dropped_nonfinite': 1, 'dropped_backwards': 10,
                          'dropped_malformed': 0, 'resets': 0}
    last = Y[-4000:]              # the NaN (k = 7000) is far before the window
    for j, name in enumerate(('T_z', 'T_x', 'Z_u', 'X_u', 'Z_s', 'a_s')):
        # whole periods in the 2 s window: A^2/2, and the direct mean of the squares
        assert a.mean_squares[name] == pytest.approx(AMPL[j] ** 2 / 2, rel=1e-9)
        assert a.mean_squares[name] == pytest.approx(np.mean(last[:, j] ** 2), rel=1e-12)
        assert a.rms[name] == pytest.approx(math.sqrt(np.mean(last[:, j] ** 2)), rel=1e-12)
        f, p = scipy.signal.welch(last[:, j], fs=FS, window='hann', nperseg=1000, noverlap=500, detrend=False)
        fa, pa, n_avg = a.spectra[name]
        np.testing.assert_allclose(fa, f, rtol=0, atol=0)
        np.testing.assert_allclose(pa, p, rtol=1e-12, atol=1e-300)
        assert n_avg == 7 and fa[np.argmax(pa)] == pytest.approx(FREQ[j], abs=2.0)
    assert a.t_last == pytest.approx(2.0 + 12999 / FS) and a.t_first == pytest.approx(2.0 + 9000 / FS)
    # --end: the window (3.0, 5.0] s, samples k = 2001 .. 6000
    b = analyze_bag(bag, values, predict=False, end=5.0)
    assert b.sample_count == 4000
    assert b.mean_squares['T_z'] == pytest.approx(np.mean(Y[2001:6001, 0] ** 2), rel=1e-12)
    # the reports the node would have made on the way: one per second of stream, 2 .. 8 s
    assert [round(r.t_ns * 1e-9, 6) for r in a.reports] == [float(k) for k in range(2, 9)]


def test_analyze_refuses_malformed_blocks_whole_as_the_node(tmp_path):
    """A block with sample_period 0 and one with a short t_x (the spectral node's test's blocks): refused
    whole and counted as the node does (the same RideAnalyzer), the window without their 20 samples."""
    from ros2_tire_ride.bag.analyze import analyze_bag
    bag = tmp_path / 'sines'
    Y = _sine_bag(bag, malformed=(11000, 11010))
    values = dict(VALUES, **{'spectral.window': 2.0, 'spectral.segment_length': 1000})
    a = analyze_bag(bag, values, predict=False)
    assert a.counters['dropped_malformed'] == 20 and a.counters['lost'] == 0 and a.sample_count == 4000 - 20
    kept = np.r_[9000:11000, 11020:13000]
    assert a.mean_squares['T_z'] == pytest.approx(np.mean(Y[kept, 0] ** 2), rel=1e-12)
    r = run_main('analyze', str(bag), '--window', '2')
    assert r.returncode == 0 and '20 in malformed blocks' in r.stdout, r.stdout + r.stderr
    b = analyze_bag(bag, values, predict=False, end=7.505)             # --end inside the refused blocks (7.5 s)
    assert b.sample_count == 4000 - 11 and b.counters['dropped_malformed'] == 20


@pytest.mark.parametrize('speed', [1e-9, -19.2])
def test_analyze_goes_on_without_a_prediction_it_cannot_make(tmp_path, speed):
    """A speed no prediction is made for (1e-9 m/s ran the spectral integration for minutes; a negative one
    is refused by the parameters): said, the predictions NaN and the measurements made, as the node does."""
    from ros2_tire_ride.bag.analyze import analyze_bag
    bag = tmp_path / 'sines'
    _sine_bag(bag, n=6000, speed=speed)
    values = dict(VALUES, **{'spectral.window': 2.0})
    a = analyze_bag(bag, values, predict=True)
    assert a.sample_count == 4000 and a.mean_squares['T_z'] == pytest.approx(300.0 ** 2 / 2, rel=1e-9)
    assert all(math.isnan(v) for v in a.prediction.values()) and list(a.prediction_errors) == [speed]
    assert ('below the 0.1 m/s' if speed > 0 else 'omega_bar') in a.prediction_errors[speed]
    r = run_main('analyze', str(bag), '--window', '2')
    assert r.returncode == 0 and f'prediction for {speed:g} m/s failed' in r.stdout, r.stdout + r.stderr


def test_analyze_exponential_and_prediction_equal_the_node_functions(tmp_path):
    from ros2_tire_ride.bag.analyze import analyze_bag
    from ros2_tire_ride.model.statistics import ride_prediction
    bag = tmp_path / 'sines'
    Y = _sine_bag(bag, n=6000)
    values = dict(VALUES, **{'spectral.window': 1.0, 'spectral.averaging': 'exponential'})
    a = analyze_bag(bag, values, predict=True)
    alpha = 1 - math.exp(-(1 / FS) / 1.0)
    m = Y[0, 0] ** 2
    for k in range(1, 6000):          # the repeated block is dropped
        m += alpha * (Y[k, 0] ** 2 - m)
    assert a.mean_squares['T_z'] == pytest.approx(m, rel=1e-12)
    band, pred = ride_prediction(values, 19.2)
    assert a.band_hz == pytest.approx(band) and a.prediction == {s: pred[s] for s in a.prediction}
    assert set(a.prediction) == {'T_z', 'T_x', 'Z_u', 'X_u', 'Z_s', 'a_s', 'a_w'}   # a_w: ISO 2631-1 Wk RMS


def test_analyze_cli_json_and_plot(tmp_path):
    bag = tmp_path / 'sines'
    _sine_bag(bag)
    png = tmp_path / 'a.png'
    r = run_main('analyze', str(bag), '--window', '2', '--plot', str(png), '--json', tire_ride=True)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d['sample_count'] == 4000 and d['mean_squares']['T_z'] == pytest.approx(300.0 ** 2 / 2, rel=1e-9)
    assert d['predicted_mean_squares']['a_s'] > 0 and d['reports'] == 7
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20_000
    r = run_main('analyze', str(bag), '--window', '2')
    assert r.returncode == 0 and 'T_z' in r.stdout and 'predicted MS' in r.stdout and 'a_w' in r.stdout


def test_analyze_reports_iso_2631_comfort_of_a_s(tmp_path):
    """a_w of a recorded sine of a_s is |Wk(f)| times its RMS (bag analyze = ride/comfort)."""
    from ros2_tire_ride.bag.analyze import analyze_bag
    from ros2_tire_ride.model.comfort import weighting_magnitude
    bag = tmp_path / 'sines'
    _sine_bag(bag)
    a = analyze_bag(bag, VALUES, predict=True)
    amp = np.sqrt(2 * a.mean_squares['a_s'])       # the recorded sine's amplitude
    assert a.comfort['a_w'] == pytest.approx(weighting_magnitude('Wk', [FREQ[5]])[0] * amp / np.sqrt(2), rel=0.01)
    assert a.comfort['a_w_predicted'] > 0 and a.comfort['weighting'] == 'Wk'


# ---------------------------------------------------------------- simulate

def _batch_reference(road_bag, values):
    """Every knot by a second method: DiscreteModalModel.simulate (block-lifted) on a scipy Hermite road."""
    from ros2_tire_ride.model.hybrid import HybridModel
    with BagReader(road_bag) as b:
        msgs = [m for _, m in b.read('/road/profile')]
    t_ns = np.concatenate([stamp_ns(m.header.stamp) + np.round(np.arange(len(m.elevation)) * 1e6).astype(np.int64)
                           for m in msgs])
    t = (t_ns - t_ns[0]) * 1e-9
    z = np.concatenate([m.elevation for m in msgs])
    zd = np.concatenate([m.elevation_rate for m in msgs])
    spline = scipy.interpolate.CubicHermiteSpline(t, z, zd)
    h = 1.0 / values['model.integration_rate']
    n = int(np.floor(t[-1] / h + 1e-9)) + 1
    tk = np.arange(n) * h
    u, ud = spline(tk), spline(tk, 1)
    # u'' at a knot: the left-hand value (the segment that ends there), as the node's integrator uses it
    seg = np.clip(np.searchsorted(t, tk, side='left') - 1, 0, len(t) - 2)
    c = spline.c
    dx = tk - t[seg]
    udd = 6 * c[0, seg] * dx + 2 * c[1, seg]
    udd[0] = 0.0                               # the start knot is the static equilibrium, no road acceleration
    model = HybridModel.from_values(values, msgs[0].speed)
    d = model.discretize(h)
    m = model.modal
    z0 = -m.beta * u[0] / m.lam                # static equilibrium: lam z + beta u = 0
    y, _ = d.simulate(u, ud, udd, z0=z0)
    return t_ns[0] + np.round(tk * 1e9).astype(np.int64), y, d.names


def test_simulate_equals_a_second_discretization_and_writes_the_node_topics(tmp_path):
    from ros2_tire_ride.bag.simulate import simulate_bag
    from ros2_tire_ride.model.decimation import design
    road = write_road_bag(tmp_path / 'road', seconds=3.0)
    out = tmp_path / 'out'
    res = simulate_bag(road, VALUES, out, frame_id='base_link', contact_frame_id='tire_contact')
    # 2.999 s of road: knots 0 .. 5998; blocks to the last output knot (5990): the start knot, then 599 x 10;
    # decimated samples for the instants 52 knots (the 105-tap filter's delay) before each output knot
    # up to 5990: knots 8, 18, .. 5938
    assert res.samples == 3000 and res.blocks == 600 and res.outputs == len(range(8, 5990 - 52 + 1, 10))
    assert res.swaps == 0
    with BagReader(out) as b:
        assert {t.name: t.type for t in b.topics()} == {'/ride/contact_force': WRENCH_TYPE,
                                                         '/ride/body_acceleration': ACCEL_TYPE,
                                                         '/ride/state': STATE_TYPE,
                                                         '/imu/data': 'sensor_msgs/msg/Imu'}   # sensors.imu
        w = b.read('/ride/contact_force')
        a = b.read('/ride/body_acceleration')
        s = b.read('/ride/state')
        imu = b.read('/imu/data')
    # the body IMU: the node's sensor stream (model/sensors.py), same seed, fed the ride/state blocks
    from ros2_tire_ride.model.sensors import SensorStream, noise_from_values
    stream = SensorStream(('body',), 5e-4, VALUES['sensors.rate'], noise_from_values(VALUES), VALUES['sensors.seed'])
    want = [r for _, m in s for r in stream.push(stamp_ns(m.header.stamp), np.asarray(m.a_s)[:, None], ('a_s',))]
    assert [stamp_ns(m.header.stamp) for _, m in imu] == [t for t, _ in want] and len(want) > 590
    assert [m.linear_acceleration.z for _, m in imu] == [v[0] for _, v in want]
    assert imu[0][1].header.frame_id == 'imu_link' and imu[0][1].linear_acceleration_covariance[8] > 0
    starts = np.array([stamp_ns(m.header.stamp) for _, m in s])
    assert [t for t, _ in s] == list(starts)                          # bag time = header stamp
    assert starts[0] == 1_000_000_000 and np.all(np.diff(starts[1:]) == 5_000_000)
    assert all(m.header.frame_id == 'base_link' and m.speed == 19.2 and m.omega_bar == pytest.approx(60.0)
               for _, m in s)
    ref_ns, Y, names = _batch_reference(road, VALUES)
    knots = np.concatenate([stamp_ns(m.header.stamp) + np.round(np.arange(len(m.t_z)) * 5e5).astype(np.int64)
                            for _, m in s])
    np.testing.assert_array_equal(knots, ref_ns[:knots.size])
    fields = {'T_z': 't_z', 'T_x': 't_x', 'Z_u': 'tire_deflection', 'X_u': 'x_u', 'Z_s': 'z_s',
              'Z_s_rate': 'z_s_rate', 'a_s': 'a_s', 'hub': 'hub_height'}
    for name, field in fields.items():
        got = np.concatenate([getattr(m, field) for _, m in s])
        ref = Y[:got.size, names.index(name)]
        scale = np.sqrt(np.mean(ref ** 2))
        # same exact discretization, different arithmetic order (fused block products vs the lifted
        # simulator): rounding only, 1e-9 of the signal's RMS leaves orders of margin over what is observed
        assert np.max(np.abs(got - ref)) < 1e-9 * scale, name
    # the single samples: the decimation filter applied to the full-rate truth, stamped with their instant
    fir = design(2000.0, 10)
    D = fir.delay
    for topic, msgs, name, get in (('force z', w, 'T_z', lambda m: m.wrench.force.z),
                                   ('force x', w, 'T_x', lambda m: m.wrench.force.x),
                                   ('accel', a, 'a_s', lambda m: m.accel.linear.z)):
        x = Y[:, names.index(name)]
        xp = np.concatenate([np.full(D, x[0]), x])
        filt = np.convolve(xp, fir.taps, mode='valid')               # filt[k]: the instant of knot k
        st = np.array([stamp_ns(m.header.stamp) for _, m in msgs])
        k = (st - ref_ns[0]) // 500_000
        assert np.all((st + D * 500_000) % 5_000_000 == 0) and len(msgs) == res.outputs
        np.testing.assert_allclose([get(m) for _, m in msgs], filt[k], rtol=0,
                                   atol=1e-9 * np.sqrt(np.mean(x ** 2)), err_msg=topic)
    assert all(m.header.frame_id == 'tire_contact' for _, m in w)
    assert all(m.header.frame_id == 'base_link' for _, m in a)


def _spoil(k0, m):
    """Malformed road blocks as a faulty source sends them: a NaN and an infinite sample period, an
    elevation_rate one sample short in two blocks in a row (they were batched together: a numpy broadcast
    error), the very first block too (before any model exists)."""
    if k0 in (0, 1000):
        m.sample_period = math.nan
    elif k0 == 1005:
        m.sample_period = math.inf
    elif k0 in (1010, 1015):
        m.elevation_rate = m.elevation_rate[:-1]


def test_simulate_refuses_malformed_blocks_whole_as_the_node(tmp_path):
    """bag simulate (a traceback on these before) against the node's own path, RideIntegrator.push_block
    block by block: the same counters (20 + 5 samples refused, the sequence counting: nothing lost; the
    20-ms hole bridged) and the same knots to rounding; bag estimate refuses the same blocks' speeds."""
    from ros2_tire_ride.bag.estimate import estimate_bag
    from ros2_tire_ride.bag.simulate import simulate_bag
    from ros2_tire_ride.model.hybrid import HybridModel
    from ros2_tire_ride.model.integrator import RideIntegrator
    road = write_road_bag(tmp_path / 'road', seconds=3.0, mangle=_spoil)
    res = simulate_bag(road, VALUES, tmp_path / 'out', copy_road=True)
    integ = RideIntegrator(HybridModel.from_values(VALUES, 19.2), VALUES['model.integration_rate'],
                           VALUES['model.publish_rate'], VALUES['model.max_gap'])
    ref = []
    with BagReader(road) as b:
        for _, m in b.read('/road/profile'):
            ref += integ.push_block(stamp_ns(m.header.stamp), m.sample_period, m.elevation, m.elevation_rate,
                                    m.speed, m.sequence).blocks
    want = integ.counters.as_dict()
    assert want['dropped_malformed'] == 25 and want['lost'] == 0 and want['gaps'] == 1 and want['bridged'] > 0
    del want['messages']                          # (bag simulate pushes a batch of blocks at a time)
    assert {k: v for k, v in res.counters.items() if k != 'messages'} == want, (res.counters, want)
    with BagReader(tmp_path / 'out') as b:
        got = np.concatenate([m.t_z for _, m in b.read('/ride/state')])
    ref_tz = np.concatenate([blk.y[:, blk.names.index('T_z')] for blk in ref])
    assert got.size == ref_tz.size and np.max(np.abs(got - ref_tz)) < 1e-9 * np.sqrt(np.mean(ref_tz ** 2))
    est = estimate_bag(tmp_path / 'out', VALUES)
    assert est.counters['malformed_road_blocks'] == 5 and est.lost['malformed_road_blocks'] == 5
    every = write_road_bag(tmp_path / 'bad', seconds=0.02, mangle=lambda k0, m: _spoil(0, m))
    with pytest.raises(BagError, match='every road block is malformed, the first: sample_period nan'):
        simulate_bag(every, VALUES, tmp_path / 'none')


def test_simulate_reads_regular_runs_as_arrays_with_the_same_result(tmp_path, monkeypatch):
    """Runs of road blocks of one shape that continue each other are read at once (cdr decode_many, no
    block-by-block path): the output bag is byte for byte the one the block-by-block path writes, over a road
    with malformed blocks, a hole, speed changes, a refused speed and blocks of several lengths."""
    from ros2_tire_ride.bag import simulate
    speeds = lambda t: 19.2 if t < 1.2 else (25.6 if t < 2.0 else (900.0 if t < 2.3 else 25.6))   # noqa: E731

    def spoil(k0, m):
        _spoil(k0, m)
        if 1500 <= k0 < 1520:                     # a hole: blocks of no sample
            m.elevation, m.elevation_rate, m.distance = (np.zeros(0),) * 3
        elif 2700 <= k0 < 2800:                   # shorter blocks
            m.elevation, m.elevation_rate, m.distance = m.elevation[:3], m.elevation_rate[:3], m.distance[:3]
    road = write_road_bag(tmp_path / 'road', seconds=3.0, speeds=speeds, mangle=spoil)
    runs = []
    real = simulate._RoadRun.regular

    def regular(self, i, *a):
        j = real(self, i, *a)
        runs.append(0 if j is None else j - i)
        return j
    monkeypatch.setattr(simulate._RoadRun, 'regular', regular)
    fast = simulate.simulate_bag(road, VALUES, tmp_path / 'fast')
    # most blocks go as arrays, in runs between the faults, the hole, the speed steps and the shape changes
    assert sum(runs) >= 300 and max(runs) >= 150 and runs.count(0) >= 5, runs     # (389 of the 600 blocks)
    monkeypatch.setattr(simulate._RoadRun, 'regular', lambda *a: None)
    slow = simulate.simulate_bag(road, VALUES, tmp_path / 'slow')
    assert fast.counters == slow.counters and fast.counters['dropped_malformed'] == 25, fast.counters
    # (back from the refused 900 m/s to 25.6, the model's speed: no swap)
    assert (fast.swaps, fast.refused_speeds, fast.speeds) == (slow.swaps, slow.refused_speeds, slow.speeds) == \
        (1, 300, [19.2, 25.6])
    with BagReader(tmp_path / 'fast') as a, BagReader(tmp_path / 'slow') as b:
        assert {t.name: t.count for t in a.topics()} == {t.name: t.count for t in b.topics()}
        for t in a.topic_names():
            assert [(x[2], bytes(x[3])) for x in a.messages([t])] == [(x[2], bytes(x[3])) for x in b.messages([t])], t


def test_simulate_what_if_speed_changes_and_refused_speeds(tmp_path):
    from ros2_tire_ride.bag.simulate import simulate_bag
    from ros2_tire_ride.model.parameters import hybrid_from_flat
    speeds = lambda t: 19.2 if t < 1.0 else (25.6 if t < 2.0 else 900.0)     # noqa: E731 - 900 m/s: refused
    road = write_road_bag(tmp_path / 'road', seconds=2.5, speeds=speeds)
    res = simulate_bag(road, VALUES, tmp_path / 'out')
    assert res.swaps == 1 and res.refused_speeds == 500 and res.speeds == [19.2, 25.6]
    with BagReader(tmp_path / 'out') as b:
        s = [m for _, m in b.read('/ride/state')]
    a = VALUES['tire.a']
    assert {round(m.omega_bar * a, 9) for m in s} == {19.2, 25.6}     # the model at 25.6 keeps running at 900
    assert s[-1].speed == 25.6 and s[-1].road_speed == 900.0         # which speed the model used, and the road's
    # the swap at the first block at the new speed: ride block (995, 1000] ms has it at its last knot
    switch = [m for m in s if m.speed == 25.6][0]
    assert stamp_ns(switch.header.stamp) == 1_995_500_000
    # the stiffer what-if suspension: same road, other outputs
    stiff = dict(VALUES, **{'vehicle.k': 2 * VALUES['vehicle.k']})
    hybrid_from_flat(stiff)
    road2 = write_road_bag(tmp_path / 'road2', seconds=2.0)
    simulate_bag(road2, VALUES, tmp_path / 'soft')
    simulate_bag(road2, stiff, tmp_path / 'stiff')
    with BagReader(tmp_path / 'soft') as b1, BagReader(tmp_path / 'stiff') as b2:
        soft = np.concatenate([np.asarray(m.z_s) - m.hub_height for _, m in b1.read('/ride/state')])
        hard = np.concatenate([np.asarray(m.z_s) - m.hub_height for _, m in b2.read('/ride/state')])
    # same static equilibrium start, different dynamics
    assert soft[0] == pytest.approx(hard[0], abs=1e-12) and np.max(np.abs(soft - hard)) > 1e-4


def test_simulate_cli_and_info(tmp_path):
    road = write_road_bag(tmp_path / 'road', seconds=1.0, storage='sqlite3', distro='humble')
    r = run_cli('simulate', str(road), '--params', str(CONFIG), '--out', str(tmp_path / 'o'), '-s', 'sqlite3',
                '--json', tire_ride=True)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    # 0.999 s of road: knots 0 .. 1998, the last output knot 1990; decimated instants 52 knots before
    # each output knot: 8, 18, .. 1938
    assert d['samples'] == 1000 and d['blocks'] == 200 and d['outputs'] == len(range(8, 1990 - 52 + 1, 10))
    assert d['real_time_factor'] > 1
    info = bag_info(tmp_path / 'o')
    n_imu = {t['name']: t['count'] for t in info['topics']}['/imu/data']      # 200 Hz less the sensor's delay
    assert 190 < n_imu < 200
    assert info['storage'] == 'sqlite3' and info['version'] == 9
    assert info['message_count'] == 200 + 2 * d['outputs'] + n_imu
    assert bag_info(road)['version'] == 8
    r = run_main('info', str(tmp_path / 'o'))
    assert r.returncode == 0 and '/ride/state' in r.stdout and 'Count:      200' in r.stdout
    r = run_cli('--help', tire_ride=True)
    assert r.returncode == 0 and 'info' in r.stdout and 'simulate' in r.stdout
