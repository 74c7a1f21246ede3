"""``ride_bag reindex``: what a killed recording leaves is recovered, up to its last complete chunk.

Offline (no ROS process):

* a finished BagWriter MCAP (small chunks), cut at byte offsets in the
  magic, in the header, at and inside chunks, in the summary and in the
  footer: reindex keeps exactly the messages of the chunks that are whole
  (the chunk boundaries and contents come from the ``mcap`` library reading
  the uncut file), bit for bit, in a complete file (the cut one is kept as
  ``.truncated``); before, every reader points to reindex;
* writers killed with SIGKILL (a child process that kills itself at a known
  point): MCAP keeps what a flush closed, sqlite3 what was committed;
* a split bag whose last file was never finished: that file is added;
* a good bag: reindex changes nothing (no file rewritten, metadata.yaml not
  touched), and a deleted metadata.yaml comes back byte-identical (mcap and
  sqlite3, metadata versions 9 and 8); ``tire-ride bag info --verify`` of
  the rebuilt bag says what it said of the original;
* the command line: one-line summary, ``--json``, ``tire-ride bag reindex``,
  exit 2 with ``<file>: <problem>`` on bad input.

With ROS (marked ``ros``): ``ride_bag record`` (mcap and sqlite3) of a
steady stream carrying a counter is killed with SIGKILL once the MCAP file
holds several chunks; the bags are unreadable and ``bag info``,
``bag analyze`` and ``ride_bag play`` point to reindex; after it, each bag
holds an unbroken prefix 0..m-1 of the stream, bit-identical to what was
published, every chunk that was in the file before the kill, and the MCAP
lost at most one chunk's worth.
"""
import json
import math
import os
import shutil
import signal
import sqlite3
import struct
import subprocess
import time
from pathlib import Path

import pytest
import yaml

from ros2_tire_ride.bag.errors import BagError
from ros2_tire_ride.bag.reader import BagReader, verify_bag
from ros2_tire_ride.bag.reindex import MCAP_MAGIC, reindex_bag, scan_mcap
from ros2_tire_ride.bag.typestore import ROAD_TYPE, suite_typestore
from ros2_tire_ride.bag.writer import BagWriter, default_qos

from bag_support import PY, ROOT, Proc, ride_bag_cmd, run_cli, run_main

#: the bytes of message k (rosbags' serializer: zero padding, so the same bytes every time, unlike rclpy's);
#: the publisher (raw publish) and the killed writers run the same code
MAKE = '''
def make(k, n=8, _ts=[]):
    import numpy as np
    if not _ts:
        from ros2_tire_ride.bag.typestore import suite_typestore
        _ts.append(suite_typestore())
    ts = _ts[0]
    T = ts.types
    ns = 1_000_000_000 + k * 5_000_000
    stamp = T['builtin_interfaces/msg/Time'](sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)
    m = T['ros2_tire_ride_msgs/msg/RoadProfile'](
        header=T['std_msgs/msg/Header'](stamp=stamp, frame_id='road'), sample_period=0.005, sequence=k, speed=19.2,
        distance=np.array([0.096 * k + 0.01 * i for i in range(n)]),
        elevation=np.array([1e-3 * ((7 * k + i) % 13) for i in range(n)]), elevation_rate=np.full(n, float(k)))
    return bytes(ts.serialize_cdr(m, 'ros2_tire_ride_msgs/msg/RoadProfile'))
'''
_ns: dict = {}
exec(MAKE, _ns)
payload = _ns['make']
NOTE_TYPE = 'std_msgs/msg/String'
TS = suite_typestore()


def note(k) -> bytes:
    return bytes(TS.serialize_cdr(TS.types[NOTE_TYPE](data=f'note {k}'), NOTE_TYPE))


def _fails(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert 'Traceback' not in r.stderr and 'Traceback' not in r.stdout, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    for n in needles:
        assert n in r.stderr, (n, r.stderr)


def _messages(bag):
    """[(topic, t_ns, raw bytes)] of a bag in its order (BagReader: rosbags)."""
    with BagReader(bag) as b:
        return [(topic, t, bytes(raw)) for topic, _typ, t, raw in b.messages()]


def _meta(bag):
    return yaml.safe_load((Path(bag) / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def _write_bag(path, storage='mcap', distro='kilted', n=600, chunk_size=1 << 14, **kw):
    """Road messages 0..n-1 every 5 ms and a String note every 10th; returns [(topic, t, raw)] written."""
    sent = []
    with BagWriter(path, storage=storage, distro=distro, chunk_size=chunk_size, **kw) as w:
        road = w.add_connection('/road/profile', ROAD_TYPE, [default_qos(1000)])
        notes = w.add_connection('/notes', NOTE_TYPE, [default_qos(10, transient_local=True)])
        for k in range(n):
            t = 1_000_000_000 + k * 5_000_000
            w.write(road, t, payload(k))
            sent.append(('/road/profile', t, payload(k)))
            if k % 10 == 0:
                w.write(notes, t, note(k))
                sent.append(('/notes', t, note(k)))
    return sent


def _chunks(file):
    """[(start offset, length, [(topic, log_time, data)])] of each chunk, and the summary: the mcap library
    reading the complete file through its index."""
    from mcap.reader import make_reader
    from mcap.records import Message
    from mcap.stream_reader import StreamReader, breakup_chunk
    with open(file, 'rb') as fh:
        summary = make_reader(fh).get_summary()
        out = []
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            fh.seek(ci.chunk_start_offset)
            chunk = next(StreamReader(fh, skip_magic=True, emit_chunks=True).records)
            out.append((ci.chunk_start_offset, ci.chunk_length,
                        [(summary.channels[m.channel_id].topic, m.log_time, m.data) for m in breakup_chunk(chunk)
                         if isinstance(m, Message)]))
    return out, summary


# ---------------------------------------------------------------- truncated MCAP files

@pytest.fixture(scope='module')
def finished(tmp_path_factory):
    bag = tmp_path_factory.mktemp('finished') / 'rec'
    sent = _write_bag(bag, custom_data={'vehicle': 'quarter car'})
    file = bag / 'rec_0.mcap'
    chunks, summary = _chunks(file)
    data = file.read_bytes()
    summary_start = struct.unpack_from('<Q', data, len(data) - 8 - 20)[0]      # the footer's summary_start
    assert len(chunks) >= 6 and [m for *_, ms in chunks for m in ms] == sent
    return bag, sent, chunks, summary, data, summary_start


def _cuts(chunks, size, summary_start):
    """{where: (cut offset, where the complete part ends)}."""
    c = chunks
    c3 = c[2][0]
    return {
        'in the magic': (5, 0),
        'in the header': (20, 8),
        'right after the header': (c[0][0], c[0][0]),
        'in the record head of chunk 3': (c3 + 4, c3),
        'inside chunk 3': (c3 + c[2][1] // 2, c3),
        'one byte short of chunk 3': (c3 + c[2][1] - 1, c3),
        'right after chunk 3': (c3 + c[2][1], c3 + c[2][1]),                # its message index is not there
        'right after chunk 3 and its index': (c[3][0], c[3][0]),
        'inside the last chunk': (c[-1][0] + c[-1][1] // 3, c[-1][0]),
        'in the summary': (summary_start + 10, summary_start),              # the data section is whole
        'in the footer': (size - 12, summary_start),
    }


CUTS = ['in the magic', 'in the header', 'right after the header', 'in the record head of chunk 3',
        'inside chunk 3', 'one byte short of chunk 3', 'right after chunk 3', 'right after chunk 3 and its index',
        'inside the last chunk', 'in the summary', 'in the footer']


@pytest.mark.parametrize('where', CUTS)
def test_truncated_mcap_keeps_exactly_the_complete_chunks(tmp_path, finished, where):
    src, sent, chunks, summary, data, summary_start = finished
    cut, good_end = _cuts(chunks, len(data), summary_start)[where]
    bag = tmp_path / 'rec'
    bag.mkdir()
    file = bag / 'rec_0.mcap'
    file.write_bytes(data[:cut])                      # a killed recorder: no metadata.yaml, no footer
    whole = [c for c in chunks if c[0] + c[1] <= cut]
    expected = [m for *_, ms in whole for m in ms]

    # unreadable, and every reader says what to run
    with pytest.raises(BagError) as e:
        BagReader(bag).open()
    assert str(e.value).endswith(f'(run: ride_bag reindex {bag})') and 'metadata.yaml' in str(e.value)
    with pytest.raises(BagError) as e:
        BagReader(file).open()
    assert str(e.value).startswith(f'{file}: ') and str(e.value).endswith(f'(run: ride_bag reindex {file})')
    _fails(run_main('info', str(bag), tire_ride=True), 'ride_bag reindex')
    assert scan_mcap(file)['message_count'] == len(expected)          # reading it changes nothing
    assert file.read_bytes() == data[:cut]

    s = reindex_bag(bag)
    (f,) = s['files']
    assert f['state'] == 'truncated' and f['rewritten'] and f['original'] == 'rec_0.mcap.truncated'
    assert f['recovered'] == s['recovered'] == len(expected) == f['message_count']
    assert f['chunks'] == len(whole)
    assert f['dropped_bytes'] == cut - good_end
    assert (bag / 'rec_0.mcap.truncated').read_bytes() == data[:cut]      # the original, kept
    assert s['metadata'] == 'written' and s['version'] == 9

    # the new file: complete (a summary), the same schemas and channels, the complete chunks' messages
    got = _messages(bag)
    assert got == expected                                                  # bytes, times, order
    from mcap.reader import make_reader
    with open(file, 'rb') as fh:
        new = make_reader(fh).get_summary()
    assert new.statistics.message_count == len(expected)
    old_ch = {c.topic: (c.message_encoding, c.metadata, summary.schemas[c.schema_id])
              for c in summary.channels.values()}
    for c in new.channels.values():
        enc, meta, schema = old_ch[c.topic]
        assert (c.message_encoding, c.metadata) == (enc, meta)
        assert (new.schemas[c.schema_id].name, new.schemas[c.schema_id].encoding,
                new.schemas[c.schema_id].data) == (schema.name, schema.encoding, schema.data)
    assert {c.topic for c in new.channels.values()} == {t for t, *_ in expected} | (
        {c.topic for c in summary.channels.values()} if whole else set())

    # metadata.yaml: what the writer would have written for these messages
    meta, orig = _meta(bag), _meta(src)
    assert meta['message_count'] == len(expected) and meta['relative_file_paths'] == ['rec_0.mcap']
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    for t in orig['topics_with_message_count']:
        name = t['topic_metadata']['name']
        if name in topics:
            assert topics[name]['topic_metadata'] == t['topic_metadata']           # type, QoS, hash
            assert topics[name]['message_count'] == sum(1 for x in expected if x[0] == name)
    if expected:
        assert meta['starting_time']['nanoseconds_since_epoch'] == expected[0][1]
        assert meta['duration']['nanoseconds'] == expected[-1][1] - expected[0][1]
        assert verify_bag(bag) == {n: sum(1 for x in expected if x[0] == n) for n in topics}

    # once more: nothing left to do
    again = reindex_bag(bag)
    assert again['rewritten'] == [] and again['metadata'] == 'unchanged' and again['files'][0]['state'] == 'complete'


def test_cut_points_cover_every_case(finished):
    """The cuts above: none, some and all chunks whole; cut inside a record and at a boundary."""
    _src, sent, chunks, _summary, data, summary_start = finished
    kept = {w: sum(len(ms) for s, n, ms in chunks if s + n <= c)
            for w, (c, _end) in _cuts(chunks, len(data), summary_start).items()}
    assert kept['in the header'] == 0 and kept['inside chunk 3'] == len(chunks[0][2]) + len(chunks[1][2])
    assert kept['right after chunk 3'] == kept['right after chunk 3 and its index'] > kept['inside chunk 3']
    assert kept['in the summary'] == kept['in the footer'] == len(sent)


KILLED_WRITER = MAKE + r'''
import os, signal, sys
from ros2_tire_ride.bag.writer import BagWriter, default_qos
path, storage, n_flushed, n_open = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
w = BagWriter(path, storage=storage, chunk_size=1 << 14)
w.open()
c = w.add_connection('/road/profile', 'ros2_tire_ride_msgs/msg/RoadProfile', [default_qos(1000)])
for k in range(n_flushed + n_open):
    if k == n_flushed:
        w.flush()                 # MCAP: the open chunk is closed and handed to the OS; sqlite3: commit
    w.write(c, 1_000_000_000 + k * 5_000_000, make(k))
sys.stdout.flush()
os.kill(os.getpid(), signal.SIGKILL)
'''


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_writer_killed_with_sigkill(tmp_path, storage):
    """kill -9 of a writer: what its last flush closed (MCAP) / committed (sqlite3) is recovered, no more."""
    bag = tmp_path / 'killed'
    n_flushed, n_open = 500, 40                        # 40 messages stay well inside one 16 KiB chunk
    r = subprocess.run([PY, '-c', KILLED_WRITER, str(bag), storage, str(n_flushed), str(n_open)], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == -signal.SIGKILL, r.stderr
    assert not (bag / 'metadata.yaml').exists()
    _fails(run_main('info', str(bag)), 'metadata.yaml', f'(run: ride_bag reindex {bag})')
    s = reindex_bag(bag)
    (f,) = s['files']
    assert f['message_count'] == n_flushed, f
    if storage == 'mcap':
        assert f['state'] == 'truncated' and f['chunks'] > 1 and s['rewritten'] == ['killed_0.mcap']
    else:
        assert f['state'] == 'sqlite3' and s['rewritten'] == []
        assert f['journal'] == (bag / 'killed_0.db3-journal').exists()   # killed inside a transaction
    got = _messages(bag)
    assert got == [('/road/profile', 1_000_000_000 + k * 5_000_000, payload(k)) for k in range(n_flushed)]
    meta = _meta(bag)
    assert meta['storage_identifier'] == storage and meta['message_count'] == n_flushed
    assert meta['topics_with_message_count'][0]['topic_metadata']['offered_qos_profiles'][0]['depth'] == 1000


def test_split_bag_whose_last_file_was_never_finished(tmp_path):
    """metadata.yaml of a split bag lists the finished files; reindex adds the unfinished one."""
    bag = tmp_path / 'split'
    w = BagWriter(bag, storage='mcap', max_bag_size=60_000, chunk_size=1 << 13)
    w.open()
    c = w.add_connection('/road/profile', ROAD_TYPE, [default_qos()])
    for k in range(900):
        w.write(c, 1_000_000_000 + k * 5_000_000, payload(k))
    n_files = len(w.files)
    assert n_files >= 3
    w.flush()
    for k in range(900, 910):                          # in the open chunk: lost
        w.write(c, 1_000_000_000 + k * 5_000_000, payload(k))
    w.abort()                                          # no footer, as if killed
    before = _meta(bag)
    assert len(before['relative_file_paths']) == n_files - 1
    s = reindex_bag(bag)
    assert [f['state'] for f in s['files']] == ['complete'] * (n_files - 1) + ['truncated']
    assert s['rewritten'] == [f'split_{n_files - 1}.mcap'] and s['message_count'] == 900
    meta = _meta(bag)
    assert meta['relative_file_paths'] == [f'split_{i}.mcap' for i in range(n_files)]
    assert meta['files'][:-1] == before['files']
    assert [raw for _, _, raw in _messages(bag)] == [payload(k) for k in range(900)]


# ---------------------------------------------------------------- good bags: nothing changes

def _stat(bag):
    return {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(bag.iterdir())}


@pytest.mark.parametrize('storage,distro', [('mcap', 'kilted'), ('sqlite3', 'kilted'), ('mcap', 'humble'),
                                            ('sqlite3', 'humble')])
def test_good_bag_is_left_alone_and_its_metadata_rebuilt_identically(tmp_path, storage, distro):
    bag = tmp_path / 'good'
    _write_bag(bag, storage, distro, n=800, max_bag_size=50_000, custom_data={'run': '7', 'road': 'B'})
    original = (bag / 'metadata.yaml').read_text()
    assert len(_meta(bag)['relative_file_paths']) >= 2
    info = run_main('info', str(bag), '--verify', '--json', tire_ride=True)
    assert info.returncode == 0, info.stderr
    before = _stat(bag)
    s = reindex_bag(bag)
    assert s['metadata'] == 'unchanged' and s['rewritten'] == [] and s['recovered'] == 0
    assert _stat(bag) == before                                            # not a byte, not an mtime
    assert s['version'] == (8 if distro == 'humble' else 9) and s['ros_distro'] == distro

    (bag / 'metadata.yaml').unlink()
    _fails(run_main('info', str(bag), '--verify', tire_ride=True), f'(run: ride_bag reindex {bag})')
    s = reindex_bag(bag)
    assert s['metadata'] == 'written' and s['rewritten'] == [] and s['previous_metadata'] == 'none'
    assert (bag / 'metadata.yaml').read_text() == original                # from the files alone
    again = run_main('info', str(bag), '--verify', '--json', tire_ride=True)
    assert again.returncode == 0 and json.loads(again.stdout) == json.loads(info.stdout)
    assert sorted(p.name for p in bag.iterdir()) == sorted(before)         # no stray file


def test_humble_sqlite_bag_of_rosbag2(tmp_path):
    """A bag without message definitions, type hashes or metadata table (rosbag2 Humble): version 8."""
    bag = tmp_path / 'humble'
    bag.mkdir()
    db = sqlite3.connect(bag / 'humble_0.db3')
    db.executescript('''
        CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
        INSERT INTO schema VALUES (3, 'humble');
        CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
                            serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
        CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL,
                              data BLOB NOT NULL);''')
    from rosbags.rosbag2.metadata import dump_qos_v8
    db.execute('INSERT INTO topics VALUES (1, ?, ?, ?, ?)', ('/road/profile', ROAD_TYPE, 'cdr',
                                                             dump_qos_v8([default_qos(100)])))
    for k in range(30):
        db.execute('INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?, ?)', (100 + k, payload(k)))
    db.commit()
    db.close()
    s = reindex_bag(bag)
    assert s['version'] == 8 and s['ros_distro'] == 'humble' and s['message_count'] == 30
    meta = _meta(bag)
    tm = meta['topics_with_message_count'][0]['topic_metadata']
    assert isinstance(tm['offered_qos_profiles'], str) and tm['type_description_hash'].startswith('RIHS01_')
    assert [raw for *_, raw in _messages(bag)] == [payload(k) for k in range(30)]


# ---------------------------------------------------------------- command line

def test_command_line(tmp_path, finished):
    _src, _sent, chunks, _summary, data, _ = finished
    bag = tmp_path / 'rec'
    bag.mkdir()
    cut = chunks[2][0] + 100
    (bag / 'rec_0.mcap').write_bytes(data[:cut])
    r = run_cli('reindex', str(bag))                                       # the console script
    assert r.returncode == 0, r.stderr
    line = r.stdout.strip()
    assert len(line.splitlines()) == 1
    n = len(chunks[0][2]) + len(chunks[1][2])
    assert f'{bag}: 1 mcap file, {n} messages' in line and 'rec_0.mcap was truncated' in line
    assert 'rec_0.mcap.truncated' in line and 'metadata.yaml written (version 9' in line
    r = run_main('reindex', str(bag), '--json', tire_ride=True)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s['message_count'] == n and s['rewritten'] == [] and s['metadata'] == 'unchanged'
    r = run_main('reindex', str(bag))
    assert r.returncode == 0 and 'no file needed recovery' in r.stdout and 'already up to date' in r.stdout

    # one .mcap file: recovered in place, no metadata.yaml
    single = tmp_path / 'single.mcap'
    single.write_bytes(data[:cut])
    r = run_main('reindex', str(single), '--json')
    assert r.returncode == 0 and json.loads(r.stdout)['recovered'] == n and json.loads(r.stdout)['metadata'] is None
    assert (tmp_path / 'single.mcap.truncated').exists() and not (tmp_path / 'metadata.yaml').exists()
    assert len(_messages(single)) == n


def test_command_line_errors(tmp_path):
    _fails(run_main('reindex', str(tmp_path / 'nowhere')), 'ride_bag reindex: error: ', 'nowhere: no such bag')
    _fails(run_main('reindex', str(tmp_path / 'nowhere'), tire_ride=True), 'tire-ride bag: error: ', 'no such bag')
    empty = tmp_path / 'empty'
    empty.mkdir()
    _fails(run_main('reindex', str(empty)), f'{empty}: holds no storage file')
    garbage = tmp_path / 'garbage'
    garbage.mkdir()
    (garbage / 'garbage_0.mcap').write_bytes(b'this is no mcap file' * 10)
    _fails(run_cli('reindex', str(garbage)), str(garbage / 'garbage_0.mcap'), 'not an MCAP file')
    assert sorted(p.name for p in garbage.iterdir()) == ['garbage_0.mcap']          # left alone
    db = tmp_path / 'db'
    db.mkdir()
    (db / 'db_0.db3').write_bytes(b'not a database at all' * 100)
    _fails(run_main('reindex', str(db)), str(db / 'db_0.db3'), 'sqlite3')
    mixed = tmp_path / 'mixed'
    _write_bag(mixed, n=20)
    shutil.copy(db / 'db_0.db3', mixed / 'mixed_1.db3')
    _fails(run_main('reindex', str(mixed)), 'both .mcap and .db3')
    _fails(run_main('reindex', str(ROOT / 'config' / 'ride.yaml')), 'unrecognized storage file')


# ---------------------------------------------------------------- a real recorder, killed

PUBLISHER = MAKE + r'''
import os, sys, time
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros2_tire_ride_msgs.msg import RoadProfile
need, go, stop, rate = int(sys.argv[1]), sys.argv[2], sys.argv[3], float(sys.argv[4])
rclpy.init()
node = rclpy.create_node('reindex_publisher')
qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
pub = node.create_publisher(RoadProfile, 'road/profile', qos)
t_end = time.monotonic() + 60
while (pub.get_subscription_count() < need or not os.path.exists(go)) and time.monotonic() < t_end:
    time.sleep(0.02)
print('GO', flush=True)
k, t0 = 0, time.monotonic()
while not os.path.exists(stop):
    time.sleep(max(0.0, t0 + k / rate - time.monotonic()))
    pub.publish(make(k))                                             # raw: these very bytes
    k += 1
    if k % 10 == 0:
        print(f'SENT {k} {time.monotonic():.6f}', flush=True)          # k messages published by then
print(f'STOPPED {k}', flush=True)
'''
RATE = 200.0
CHUNKS_BEFORE_KILL = 4


def _committed(db):
    """Rows a sqlite3 recorder has committed (read-only, while it writes)."""
    try:
        con = sqlite3.connect(f'file:{db}?mode=ro', uri=True, timeout=1.0)
        try:
            return con.execute('SELECT COUNT(*) FROM messages').fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def _sent(lines, t, after=False):
    """Messages published by monotonic time ``t`` (a lower bound; with ``after`` the first count reported
    after ``t``: an upper bound)."""
    best = None if after else 0
    for line in lines:
        parts = line.split()
        if parts[:1] == ['SENT']:
            k, when = int(parts[1]), float(parts[2])
            if after and when >= t:
                return k
            if not after and when <= t:
                best = max(best, k)
    return best


@pytest.mark.ros
def test_recorder_killed_mid_stream_is_recovered(tmp_path, capsys):
    d = tmp_path
    recs = {s: Proc(ride_bag_cmd('record', '-o', d / s, '-s', s, 'road/profile'), d / f'{s}.log')
            for s in ('mcap', 'sqlite3')}
    go, stop = d / 'go', d / 'stop'
    pub = None
    try:
        for p in recs.values():
            assert p.wait_for('recording to', 60), p.output()
        pub = Proc([PY, '-c', PUBLISHER, str(len(recs)), go, stop, str(RATE)], d / 'publisher.log')
        for p in recs.values():
            assert p.wait_for('/road/profile: 1 publisher(s) matched', 60), p.output()
        go.write_text('go')
        assert pub.wait_for('GO', 60), pub.output()
        mcap_file, db_file = d / 'mcap' / 'mcap_0.mcap', d / 'sqlite3' / 'sqlite3_0.db3'
        # mid-stream: once the MCAP file holds several complete chunks, sqlite3 has committed twice as much as
        # one of them, and the publisher is well into the next chunk (conditions, not times; the deadline only
        # guards against a hang)
        deadline = time.monotonic() + 120
        while True:
            scan = scan_mcap(mcap_file) if mcap_file.exists() else {'chunks': 0, 'message_count': 0}
            committed = _committed(db_file) if db_file.exists() else 0
            published = _sent(pub.output().splitlines(), math.inf)
            if scan['chunks'] >= CHUNKS_BEFORE_KILL and committed >= 2 * scan['message_count'] / scan['chunks'] \
                    and published >= scan['message_count'] + RATE / 2:
                break
            assert time.monotonic() < deadline, (scan, committed, pub.output()[-500:])
            assert all(p.alive() for p in recs.values()) and pub.alive()
            time.sleep(0.05)
        t_kill = time.monotonic()
        for p in recs.values():
            p.send(signal.SIGKILL)
        rcs = {s: p.wait(15) for s, p in recs.items()}
        assert rcs == {'mcap': -signal.SIGKILL, 'sqlite3': -signal.SIGKILL}, rcs
        stop.write_text('stop')
        assert pub.wait_for('STOPPED', 30), pub.output()
        lines = pub.output().splitlines()
    finally:
        for p in recs.values():
            p.stop(signal.SIGKILL, 1)
        if pub is not None:
            pub.stop(signal.SIGINT, 5)
    assert pub.alive() is False
    sent_low, sent_high = _sent(lines, t_kill), _sent(lines, t_kill, after=True)
    total = int(next(x for x in lines if x.startswith('STOPPED')).split()[1])
    sent_high = total if sent_high is None else sent_high
    assert total >= sent_high >= sent_low > 0

    # unreadable, and the tools point to reindex
    bag = d / 'mcap'
    assert not (bag / 'metadata.yaml').exists()
    hint = f'(run: ride_bag reindex {bag})'
    _fails(run_main('info', str(bag), tire_ride=True), 'metadata.yaml', hint)
    _fails(run_main('analyze', str(bag), '--no-predict', tire_ride=True), hint)
    _fails(run_main('play', str(bag)), hint)
    _fails(run_main('info', str(mcap_file)), str(mcap_file), 'truncated', f'(run: ride_bag reindex {mcap_file})')
    _fails(run_main('info', str(d / 'sqlite3')), f'(run: ride_bag reindex {d / "sqlite3"})')

    out = {}
    for s in ('mcap', 'sqlite3'):
        r = run_cli('reindex', str(d / s), '--json')
        assert r.returncode == 0, r.stderr
        out[s] = json.loads(r.stdout)
        msgs = _messages(d / s)
        with BagReader(d / s) as b:
            seq = [m.sequence for _, m in b.read('/road/profile')]
        assert seq == list(range(len(seq))), s                              # unbroken, in order, from 0
        assert [raw for _, _, raw in msgs] == [payload(k) for k in range(len(seq))], s     # bit-identical
        assert verify_bag(d / s) == {'/road/profile': len(seq)}
    m, q = out['mcap'], out['sqlite3']
    (mf,) = m['files']
    assert mf['state'] == 'truncated' and mf['rewritten'] and (bag / 'mcap_0.mcap.truncated').exists()
    assert mf['chunks'] >= CHUNKS_BEFORE_KILL > 1                          # several chunks were written
    assert m['recovered'] == m['message_count'] >= scan['message_count']   # every chunk seen before the kill
    assert q['message_count'] >= committed
    import inspect
    chunk_size = inspect.signature(BagWriter).parameters['chunk_size'].default      # the recorder's
    per_chunk = math.ceil(chunk_size / (len(payload(0)) + 31)) + 1          # the most one chunk holds
    lost = sent_low - m['message_count']
    with capsys.disabled():
        print(f"\nkilled mid-stream: published {sent_low}..{sent_high} by the kill ({total} in all); MCAP: "
              f"{mf['chunks']} complete chunks, {m['message_count']} messages recovered (>= {scan['message_count']} "
              f"in the {scan['chunks']} chunks seen before the kill), lost <= {max(lost, 0)} "
              f"(one chunk holds <= {per_chunk}), {mf['dropped_bytes']} bytes of an incomplete record dropped; "
              f"sqlite3: {q['message_count']} recovered (>= {committed} committed before the kill)")
    assert lost <= per_chunk
    assert MCAP_MAGIC == (bag / 'mcap_0.mcap').read_bytes()[-8:]
    assert os.path.getsize(bag / 'mcap_0.mcap.truncated') >= mf['dropped_bytes']
