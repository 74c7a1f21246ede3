"""``ride_bag record``: a ROS node that records topics to a rosbag2 bag, as ``ros2 bag record`` does.

Subscriptions are raw (``create_subscription(..., raw=True)``): the CDR
bytes from the middleware go straight to the storage writer, with no
decode or encode on the hot path.  By default the suite's topics are
recorded (``road/profile``, ``ride/*``, ``/clock``, ``/diagnostics``;
relative names resolve in the recorder's namespace, so ``--ros-args -r
__ns:=/car1`` records one car); named topics of other types are subscribed
once discovery shows their type, ``--all`` records every topic seen.

QoS: the suite's streams are subscribed reliable, volatile, keep-last
``--qos-depth`` (1000, like the nodes' STREAM_QOS) so bursts are not lost;
other topics adapt to their publishers (best effort if any publisher is,
transient local if all are).  The publishers' offered profiles go into the
bag's metadata, for the player.

With ``--use-sim-time`` the recorder is a lockstep consumer
(:mod:`ros2_tire_ride.nodes.lockstep`): it joins once its subscriptions have
matched the publishers it knows (and those ``--wait-for-publishers`` names:
a node it has not discovered yet would otherwise start unrecorded), and
reports as progress the last ``/clock``
it has written (it records ``/clock`` for that even when not asked to), so a
clock source in lockstep never overruns its queues.

Message times are the recorder's clock at receipt: wall time, or ``/clock``
with ``--use-sim-time`` (messages received before the first ``/clock`` are
kept and written with the first clock value, so nothing is dropped; rosbag2
drops them).

SIGINT (Ctrl-C) and SIGTERM stop the recording cleanly: the subscriptions
are drained of what already arrived (until 0.2 s pass without a message,
at most 3 s), the storage file is finished and ``metadata.yaml`` written.
A second signal skips the drain.  A ``--duration`` or ``--max-total-size``
stop takes what is already waiting in the queues too.  The storage is flushed to the OS every
second (sqlite commits, MCAP chunks), and ``metadata.yaml`` is rewritten at
every split, so even a killed recorder leaves its finished files readable.
"""
from __future__ import annotations

import importlib
import shutil
import signal
import struct
import sys
import time

from .errors import BagError
from .typestore import STREAM_TOPICS, SUITE_TOPICS
from .writer import BagWriter, default_qos, qos_from_rclpy

__all__ = ['BagRecorder', 'run_record', 'message_class']

#: messages kept while waiting for the first /clock (sim time); beyond, they are dropped and counted
EARLY_LIMIT = 200_000
#: longest drain after a signal (s): a backlog is written while messages keep coming out of the queues
DRAIN_S = 3.0


def message_class(msgtype: str):
    """The Python class of ``pkg/msg/Type`` (imports ``pkg.msg``); raises BagError if not installed."""
    try:
        pkg, kind, name = msgtype.split('/')
    except ValueError:
        raise BagError(None, f'type name {msgtype!r} is not of the form pkg/msg/Type') from None
    try:
        module = importlib.import_module(f'{pkg}.{kind}')
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise BagError(None, f'type {msgtype} has no installed Python module ({pkg}.{kind}.{name})') from None


class _Stop:
    """Signal state: first SIGINT/SIGTERM asks for a clean stop, a second one skips the drain."""

    def __init__(self):
        self.requested = False
        self.hard = False
        self.signal = None

    def is_set(self) -> bool:          # the threading.Event interface the lockstep gate waits on
        return self.requested

    def __call__(self, signum, _frame):
        if self.requested:
            self.hard = True
        self.requested = True
        self.signal = signum

    def install(self):
        import faulthandler
        signal.signal(signal.SIGINT, self)
        signal.signal(signal.SIGTERM, self)
        faulthandler.register(signal.SIGUSR1, all_threads=True)     # every thread's stack, as a node's


class BagRecorder:
    """Builds the recorder node around a :class:`BagWriter` (constructed after rclpy.init)."""

    def __init__(self, opts, writer: BagWriter):
        import rclpy
        from rclpy.node import Node
        from rclpy.parameter import Parameter

        overrides = [Parameter('use_sim_time', value=True)] if opts.use_sim_time else []
        self.node = Node(opts.node_name, parameter_overrides=overrides)
        self.rclpy = rclpy
        self.writer = writer
        self.opts = opts
        self.depth = int(opts.qos_depth)
        self.clock = self.node.get_clock()
        self.sim = bool(self.node.get_parameter('use_sim_time').value)
        self.subs = {}
        self.conns = {}
        self.types = {}
        self.received = 0
        self.counts = {}
        self._early = []           # (topic, type, raw) received before the first /clock (sim time)
        self.dropped_early = 0
        self.lost = {}
        self._warned = set()
        self.lockstep = None
        if self.sim:                  # a consumer of the simulated clock: the clock's source waits for it
            from ..nodes.lockstep import LockstepReporter
            self.lockstep = LockstepReporter(self.node, lambda: [s for s in self.subs.values() if s is not None],
                                             need_publisher=False, ready=self._unready)
        self._clock_topic = self._resolve('/clock')
        suite = {self._resolve(t): ty for t, ty in SUITE_TOPICS.items()}
        self._streams = {self._resolve(t) for t in STREAM_TOPICS}
        if opts.topics:
            self.wanted = {self._resolve(t): suite.get(self._resolve(t)) for t in opts.topics}
        elif opts.all:
            self.wanted = {}
        else:
            self.wanted = suite
        if self.sim and not opts.all and self._clock_topic not in self.wanted:
            self.wanted[self._clock_topic] = suite[self._clock_topic]      # its measure of progress
        self.await_publishers = {self._resolve(t, '--wait-for-publishers'): n
                                 for t, n in getattr(opts, 'wait_for_publishers', {}).items()}
        for topic in self.await_publishers:
            if not opts.all and topic not in self.wanted:
                raise BagError(None, f'--wait-for-publishers {topic}: not a recorded topic (recorded: '
                               f'{", ".join(sorted(self.wanted))})')
        for topic, typ in self.wanted.items():
            if typ is not None:
                self._subscribe(topic, typ)
        from rclpy.clock import Clock, ClockType
        # a steady-clock timer: with use_sim_time a ROS-time timer would wait for /clock
        self.discovery = self.node.create_timer(0.2, self._discover, clock=Clock(clock_type=ClockType.STEADY_TIME)) \
            if (opts.all or any(t is None for t in self.wanted.values())) else None
        if self.discovery is not None:
            self._discover()

    def _unready(self) -> str | None:
        """What keeps the recorder out of the lockstep besides a publisher it knows of not matched yet (None:
        nothing): a --wait-for-publishers topic short of its publishers."""
        for topic, n in self.await_publishers.items():
            sub = self.subs.get(topic)
            matched = 0 if sub is None else sub.get_publisher_count()
            if matched < n:
                return f'{topic}: {matched} of {n} publishers matched (--wait-for-publishers)'
        return None

    # ---- topics
    def _resolve(self, topic: str, option: str = '') -> str:
        try:
            return self.node.resolve_topic_name(topic)
        except Exception:  # noqa: BLE001 - invalid name
            raise BagError(None, f'{option}{": " if option else ""}invalid topic name {topic!r}') from None

    def _qos_for(self, topic: str):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        reliable, transient = True, False
        if topic not in self._streams:
            pubs = self.node.get_publishers_info_by_topic(topic)
            if pubs:
                reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in pubs)
                transient = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in pubs)
        return QoSProfile(depth=self.depth, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)

    def _subscribe(self, topic: str, msgtype: str):
        if topic in self.subs:
            return
        if msgtype not in self.writer.typestore.fielddefs:
            self._warn_once(topic, f'{topic}: type {msgtype} has no known definition; not recorded')
            self.subs[topic] = None
            return
        try:
            cls = message_class(msgtype)
        except BagError as exc:
            self._warn_once(topic, f'{topic}: {exc.problem}; not recorded')
            self.subs[topic] = None
            return
        self.types[topic] = msgtype

        def callback(raw, _topic=topic, _type=msgtype):
            self._on_raw(_topic, _type, raw)

        from rclpy.event_handler import SubscriptionEventCallbacks
        events = SubscriptionEventCallbacks(
            matched=lambda info, _topic=topic: self._on_matched(_topic, info),
            message_lost=lambda info, _topic=topic: self._on_lost(_topic, info))
        self.subs[topic] = self.node.create_subscription(cls, topic, callback, self._qos_for(topic), raw=True,
                                                         event_callbacks=events)

    def _on_matched(self, topic, info):
        """Log every change of matched publishers (tests and users see when a stream is connected)."""
        self.node.get_logger().info(f'{topic}: {info.current_count} publisher(s) matched')

    def _on_lost(self, topic, info):
        """The middleware reports messages it dropped before delivery (counted, reported at the end)."""
        self.lost[topic] = int(info.total_count)
        self._warn_once(('lost', topic), f'{topic}: the middleware lost {info.total_count} message(s)')

    def _warn_once(self, key, text):
        if key not in self._warned:
            self._warned.add(key)
            self.node.get_logger().warning(text)

    def _discover(self):
        hidden = self.opts.include_hidden_topics
        for name, types in self.node.get_topic_names_and_types():
            if name in self.subs or not types:
                continue
            if self.opts.all:
                if not hidden and any(part.startswith('_') for part in name.split('/')):
                    continue
                if self.node.count_publishers(name) == 0:
                    continue            # only subscribed so far (as rosbag2 without --include-unpublished-topics)
            elif name not in self.wanted:
                continue
            if len(types) > 1:
                self._warn_once(name, f'{name}: several types {types}; recording {types[0]}')
            self._subscribe(name, types[0])
            if self.subs.get(name) is not None:
                self.node.get_logger().info(f'subscribed to {name} [{types[0]}]')

    # ---- messages
    def _connection(self, topic, msgtype):
        pubs = self.node.get_publishers_info_by_topic(topic)
        qos = [qos_from_rclpy(p.qos_profile) for p in pubs] or [default_qos(self.depth)]
        conn = self.writer.add_connection(topic, msgtype, qos)
        self.conns[topic] = conn
        return conn

    def _on_raw(self, topic, msgtype, raw):
        t = self.clock.now().nanoseconds
        if self.sim and t == 0:
            if len(self._early) < EARLY_LIMIT:
                self._early.append((topic, msgtype, raw))
            else:
                self.dropped_early += 1
                self._warn_once('early', f'no /clock after {EARLY_LIMIT} messages: dropping until one arrives')
            return
        if self._early:
            self._flush_early(t)
        conn = self.conns.get(topic)
        if conn is None:
            conn = self._connection(topic, msgtype)
        self.writer.write(conn, t, raw)
        self.received += 1
        self.counts[topic] = self.counts.get(topic, 0) + 1
        if self.lockstep is not None and topic == self._clock_topic:
            # progress: the last /clock taken from its own (recorded, first in first out) queue; the node's
            # clock would do no good, its subscription keeps only the newest /clock and runs ahead
            sec, nsec = struct.unpack_from('<iI' if raw[1] == 1 else '>iI', raw, 4)
            self.lockstep.progress(sec * 1_000_000_000 + nsec)

    def _flush_early(self, t):
        early, self._early = self._early, []
        for topic, msgtype, raw in early:
            conn = self.conns.get(topic) or self._connection(topic, msgtype)
            self.writer.write(conn, t, raw)
            self.received += 1
            self.counts[topic] = self.counts.get(topic, 0) + 1

    def finish(self):
        """Write what arrived before any /clock (never reached one): stamped with wall time."""
        if self._early:
            self._flush_early(time.time_ns())

    def destroy(self):
        if self.lockstep is not None:
            self.lockstep.leave()
        self.node.destroy_node()


def _make_executor():
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    except ImportError:  # pragma: no cover
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()


def run_record(opts, ros_args) -> int:
    """Record until a signal or a limit; returns the exit status."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    stop = _Stop()
    stop.install()
    writer = BagWriter(opts.output, storage=opts.storage, version=opts.metadata_version, distro=opts.distro,
                       max_bag_size=opts.max_bag_size, max_bag_duration=opts.max_bag_duration,
                       custom_data=opts.custom_data)
    try:
        rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - e.g. a bad --ros-args / params file
        raise BagError(opts.output, f'cannot start ROS: {exc}') from None
    rec = None
    executor = None
    try:
        writer.open()
        rec = BagRecorder(opts, writer)
        executor = _make_executor()
        executor.add_node(rec.node)
        topics = sorted(t for t, s in rec.subs.items() if s is not None)
        pending = sorted(t for t, ty in rec.wanted.items() if ty is None)
        print(f'ride_bag record: recording to {writer.path} ({opts.storage}, metadata v{writer.version}): '
              + (', '.join(topics) if topics else '(no topic yet)')
              + (f'; waiting for {", ".join(pending)}' if pending else '')
              + ('; discovering all topics' if opts.all else ''), flush=True)
        t0 = time.monotonic()
        limit_hit = None
        while not stop.requested and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            writer.maybe_flush(now)
            if opts.duration and now - t0 >= opts.duration:
                limit_hit = f'duration {opts.duration:g} s reached'
                break
            if opts.max_total_size and writer.bytes_written >= opts.max_total_size:
                limit_hit = f'size {opts.max_total_size} bytes reached'
                break
        if stop.requested:
            # drain what the middleware already holds: until 0.2 s pass quietly, at most DRAIN_S
            t_end = time.monotonic() + DRAIN_S
            last, quiet = rec.received, time.monotonic()
            while not stop.hard and time.monotonic() < t_end and rclpy.ok():
                executor.spin_once(timeout_sec=0.02)
                if rec.received != last:
                    last, quiet = rec.received, time.monotonic()
                elif time.monotonic() - quiet > 0.2:
                    break
        elif limit_hit:
            # what had arrived by the limit is recorded too (it was dropped without a word): the queues are
            # taken while they hold something, at most DRAIN_S; what comes after the limit is not waited for
            t_end = time.monotonic() + DRAIN_S
            last = None
            while last != rec.received and time.monotonic() < t_end and rclpy.ok() and not stop.requested:
                last = rec.received
                executor.spin_once(timeout_sec=0.0)
        rec.finish()
        writer.close()
        why = limit_hit or (f'signal {signal.Signals(stop.signal).name}' if stop.signal else 'shutdown')
        print(f'ride_bag record: {why}; {writer.message_count} messages in {writer.path} ('
              + ', '.join(f'{t}: {n}' for t, n in sorted(rec.counts.items())) + ')'
              + (f'; {rec.dropped_early} dropped before any /clock' if rec.dropped_early else '')
              + ('; lost by the middleware: ' + ', '.join(f'{t}: {n}' for t, n in sorted(rec.lost.items()))
                 if rec.lost else ''), flush=True)
        return 0
    except BaseException as exc:
        if isinstance(exc, BagError) and writer.message_count == 0:
            # refused before recording anything (a bad topic name): leave no directory behind, so
            # the same command, corrected, does not find the output existing
            writer.abort()
            shutil.rmtree(writer.path, ignore_errors=True)
            raise
        if not writer.closed and writer._current is not None:
            try:
                writer.close()          # keep what was recorded
            except Exception:  # noqa: BLE001
                writer.abort()
        raise
    finally:
        if executor is not None:
            executor.shutdown()         # lets go of the node's entities, so that destroy destroys them (run_node)
        if rec is not None:
            rec.destroy()
        if rclpy.ok():
            rclpy.try_shutdown()
        sys.stdout.flush()
