"""Lockstep under a simulated clock: the clock's source never runs ahead of its consumers.

Gazebo's lockstep and CARLA's synchronous mode make a simulator wait for the
nodes it drives; here the source of ``/clock`` (``road_profile_publisher``
with ``publish_clock``, or ``ride_bag play --lockstep``) does:

* every consumer under simulated time (``hybrid_model_node``,
  ``spectral_analysis_node``, ``ride_observer_node``, ``ride_bag record
  --use-sim-time``, the demo when it takes the estimates) publishes
  :class:`LockstepProgress` on the absolute topic ``/lockstep``: JOINING
  (its input subscriptions matched, nothing received yet; repeated every
  0.2 s of wall time, with how many endpoints each of its topics has
  matched),
  RUNNING with the stamp up to which it has processed everything it
  received (whenever that moved by ``REPORT_STEP_S`` of simulated time, and
  the latest one at the next heartbeat), and LEAVING when it shuts down;
* the source publishes a road block only if its last sample is at most
  ``lockstep.lead`` ahead of the slowest consumer's progress (a JOINING
  consumer counts as having processed nothing before the first sample), and
  holds the start until ``lockstep.consumers`` consumers have joined and
  stayed ready for ``SETTLE_S`` (1 s of wall time, five heartbeats), each
  matched to every endpoint the source's own graph knows on its topics (a
  consumer that has not yet discovered a node counts itself matched: CI once
  started a spectral node 11.6 s of stream late so).  So no
  queue on the way ever holds more than the lead (0.2 s of stream, 40 road
  blocks, against keep-last queues of 1000): nothing is lost whatever the
  machine's speed, and ``clock_rate`` is only an upper bound.
* A consumer that stops progressing for ``lockstep.timeout`` seconds of wall
  time while the source waits for it is dropped with an error naming it (a
  dead node must not hang the suite); one that leaves is dropped at once.

Several consumers in their own namespaces (four corners) all report on the
one ``/lockstep`` topic, as they all follow the one ``/clock``.
:class:`ConsumerBook` is the ROS-free bookkeeping; :class:`LockstepGate` and
:class:`LockstepReporter` are the rclpy sides.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ros2_tire_ride_msgs.msg import LockstepProgress

__all__ = ['LOCKSTEP_TOPIC', 'LOCKSTEP_QOS', 'REPORT_STEP_S', 'ConsumerBook', 'LockstepGate',
           'LockstepReporter', 'endpoints_matched', 'unmatched']

LOCKSTEP_TOPIC = '/lockstep'
LOCKSTEP_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
#: a consumer reports RUNNING progress each time it moved by this much simulated time (s): below the smallest
#: lead (lockstep.lead > 0.05 s), so a source never waits for a heartbeat, and once per 50 ms road block of
#: the suite (reports every 20 ms took 13 % of the hybrid node's CPU)
REPORT_STEP_S = 0.04
JOIN_PERIOD_S = 0.2
#: the start gate holds until every consumer has been ready this long (wall s): a consumer re-checks its
#: matches at each heartbeat, and a publisher that learns of a late reader only then says WAITING; so a
#: reader matched on its own side but not yet on the writer's (discovery is not symmetric in time) is not
#: started (the first blocks would not reach it).  A margin against discovery, not a guarantee
SETTLE_S = 1.0


@dataclass
class _Consumer:
    state: int
    stamp_ns: int | None
    changed: float          # wall time (monotonic) of the last change of its progress


class ConsumerBook:
    """The consumers a clock source waits for (no ROS here: tested on its own).

    ``update(name, state, stamp_ns, now)`` records a LockstepProgress;
    :meth:`horizon_ns` is the latest stamp the source may publish.
    """

    def __init__(self, lead_s: float, timeout_s: float):
        self.lead_ns = int(round(lead_s * 1e9))
        self.timeout_s = float(timeout_s)
        self.consumers: dict[str, _Consumer] = {}
        self.joined: set[str] = set()        # every consumer that was ready once (for the start gate)
        self.waiting: set[str] = set()       # consumers whose endpoints are not all matched right now
        self.dropped: dict[str, str] = {}    # name -> why
        #: name -> (((topic, publishers matched), ...), ((topic, subscribers matched), ...)), as last reported
        self.endpoints: dict[str, tuple[tuple[tuple[str, int], ...], tuple[tuple[str, int], ...]]] = {}

    def update(self, name: str, state: int, stamp_ns: int, now: float, subscribed=(), published=()) -> None:
        """Record one report; ``subscribed`` and ``published`` are its (topic, matched) pairs."""
        if state == LockstepProgress.LEAVING:
            self.consumers.pop(name, None)
            self.endpoints.pop(name, None)
            self.dropped[name] = 'left'
            return
        if name in self.dropped and self.dropped[name] != 'left':
            return                           # timed out once: not waited for again
        self.dropped.pop(name, None)
        self.endpoints[name] = (tuple(subscribed), tuple(published))
        if state == LockstepProgress.WAITING:
            self.waiting.add(name)
            return
        self.waiting.discard(name)
        self.joined.add(name)
        stamp = int(stamp_ns) if state == LockstepProgress.RUNNING else None
        c = self.consumers.get(name)
        if c is None:
            self.consumers[name] = _Consumer(state, stamp, now)
        elif stamp is not None and (c.stamp_ns is None or stamp > c.stamp_ns):
            c.state, c.stamp_ns, c.changed = state, stamp, now

    def short_of(self, publishers_known, subscribers_known) -> str | None:
        """What a ready consumer has not matched yet that the source knows of (None: nothing).

        ``publishers_known(topic)`` and ``subscribers_known(topic)`` count the
        endpoints in the source's graph.  The source has discovered every consumer
        (it takes their reports), so its graph holds each consumer's endpoints
        even where another consumer has not discovered them yet.
        """
        for name in sorted(set(self.consumers) - self.waiting):
            subscribed, published = self.endpoints.get(name, ((), ()))
            for pairs, known, what in ((subscribed, publishers_known, 'publishers'),
                                       (published, subscribers_known, 'subscribers')):
                for topic, matched in pairs:
                    n = known(topic)
                    if matched < n:
                        return f'{name} has matched {matched} of the {n} {what} on {topic} that this source knows'
        return None

    def horizon_ns(self, start_ns: int) -> int | None:
        """Latest stamp the source may publish (None: no consumer, no limit)."""
        if not self.consumers:
            return None
        slowest = min(start_ns - 1 if c.stamp_ns is None else c.stamp_ns for c in self.consumers.values())
        return slowest + self.lead_ns

    def slowest(self) -> tuple[str, _Consumer] | None:
        if not self.consumers:
            return None
        return min(self.consumers.items(), key=lambda kv: -1 if kv[1].stamp_ns is None else kv[1].stamp_ns)

    def expire(self, blocked_ns: int, now: float) -> list[tuple[str, _Consumer]]:
        """Drop the consumers holding the source at ``blocked_ns`` that have not moved for the timeout."""
        out = []
        for name, c in list(self.consumers.items()):
            behind = c.stamp_ns is None or c.stamp_ns + self.lead_ns < blocked_ns
            if behind and now - c.changed > self.timeout_s:
                out.append((name, c))
                del self.consumers[name]
                self.dropped[name] = f'no progress for {self.timeout_s:g} s'
        return out


class LockstepGate:
    """The source's side: subscribes ``/lockstep`` and lets a block through when the consumers allow.

    ``wait(t_end_ns, start_ns, deadline)`` blocks (in the caller's thread, not
    the executor's) until a block ending at ``t_end_ns`` may go out or the
    monotonic ``deadline`` passes; it returns whether it may.
    """

    def __init__(self, node, lead_s: float, timeout_s: float, consumers: int = 0):
        self.node = node
        self.book = ConsumerBook(lead_s, timeout_s)
        self.wanted = int(consumers)
        self._ready_since = None      # monotonic time since which the start gate has been open
        self._short = None            # what a consumer has not matched yet (logged once each)
        self._cond = threading.Condition()
        self.sub = node.create_subscription(LockstepProgress, LOCKSTEP_TOPIC, self._on_progress, LOCKSTEP_QOS)

    def _on_progress(self, msg: LockstepProgress):
        with self._cond:
            joined = len(self.book.joined)
            self.book.update(msg.node, msg.state, msg.stamp.sec * 1_000_000_000 + msg.stamp.nanosec,
                             time.monotonic(), zip(msg.subscribed, msg.publishers_matched),
                             zip(msg.published, msg.subscribers_matched))
            if len(self.book.joined) > joined:
                self.node.get_logger().info(f'lockstep: {msg.node} joined ({len(self.book.joined)} of '
                                            f'{self.wanted} awaited)')
            self._cond.notify_all()

    def all_joined(self) -> bool:
        """The start gate: the awaited number of consumers are ready, none is waiting for a match, and none
        has matched fewer endpoints than this node's graph knows on its topics."""
        if len(self.book.joined - self.book.waiting) < self.wanted or self.book.waiting:
            return False
        short = self.book.short_of(self.node.count_publishers, self.node.count_subscribers)
        if short is not None and short != self._short:
            self.node.get_logger().info(f'lockstep: not starting yet: {short}')
        self._short = short
        return short is None

    def wait_joined(self, deadline: float, halt: threading.Event) -> bool:
        with self._cond:                 # (the book changes in the executor's thread)
            now = time.monotonic()
            if now - getattr(self, '_told', now - 10.0) >= 10.0 and not self.all_joined():
                self._told = now
                self.node.get_logger().info(f'lockstep: waiting for {self.wanted} consumers on {LOCKSTEP_TOPIC}; '
                                            f'joined: {", ".join(sorted(self.book.joined)) or "none"}')
            while not halt.is_set():
                now = time.monotonic()
                if self.all_joined():            # (the callers come back every few tenths: kept across calls)
                    self._ready_since = now if self._ready_since is None else self._ready_since
                    if now - self._ready_since >= SETTLE_S:
                        for c in self.book.consumers.values():
                            c.changed = now          # a stall is counted from the start, not the wait for it
                        return True
                else:
                    self._ready_since = None
                left = deadline - now
                if left <= 0:
                    return False
                self._cond.wait(min(left, 0.1))
            return False

    def wait(self, t_end_ns: int, start_ns: int, deadline: float, halt: threading.Event) -> bool:
        log = self.node.get_logger()
        with self._cond:
            while not halt.is_set():
                h = self.book.horizon_ns(start_ns)
                if h is None or t_end_ns <= h:
                    return True
                now = time.monotonic()
                for name, c in self.book.expire(t_end_ns, now):
                    at = 'before its first sample' if c.stamp_ns is None else f'at {c.stamp_ns * 1e-9:.3f} s'
                    log.error(f'lockstep: {name} has not progressed for {self.book.timeout_s:g} s (stuck {at}); '
                              'not waiting for it any more')
                if now >= deadline:
                    return False
                self._cond.wait(min(deadline - now, 0.1))
            return False


def endpoints_matched(node, subscriptions=(), publishers=(), need_publisher: bool = True) -> bool:
    """Whether every subscription is matched to each publisher the graph knows on its topic (and, with
    ``need_publisher``, to at least one), and every publisher to each subscriber it knows.

    A consumer joins the lockstep only then, so that the first blocks after the
    clock starts do not go to a reader that has not matched its writer yet
    (volatile topics keep nothing for late readers).
    """
    return unmatched(node, subscriptions, publishers, need_publisher) is None


def unmatched(node, subscriptions=(), publishers=(), need_publisher: bool = True) -> str | None:
    """What :func:`endpoints_matched` waits for, in words (None: nothing)."""
    for sub in subscriptions:
        known = node.count_publishers(sub.topic_name)
        matched = sub.get_publisher_count()
        if matched < max(known, 1 if need_publisher else 0):
            return f'{sub.topic_name}: {matched} of {max(known, 1)} publishers matched'
    for pub in publishers:
        known = node.count_subscribers(pub.topic_name)
        if pub.get_subscription_count() < known:
            return f'{pub.topic_name}: {pub.get_subscription_count()} of {known} subscribers matched'
    return None


_LAST_TIME_NS = (2**31 - 1) * 1_000_000_000 + 999_999_999     # builtin_interfaces/Time: int32 sec


def _running_template(name: str):
    """(prefix, pack): a RUNNING report at (sec, nanosec) serialized is ``prefix + pack(sec, nanosec)`` (the
    stamp is the message's last field).  rclpy's conversion of the message cost a consumer four raw
    publishes; checked here by reading one back (not byte for byte: Fast CDR leaves padding unset)."""
    import struct

    from rclpy.serialization import deserialize_message, serialize_message
    prefix = serialize_message(LockstepProgress(node=name, state=LockstepProgress.RUNNING))[:-8]
    pack = struct.Struct('<iI' if prefix[1] == 1 else '>iI').pack     # CDR header: 0x0001 little endian
    back = deserialize_message(prefix + pack(2**31 - 1, 999_999_999), LockstepProgress)
    if (back.node, back.state, back.stamp.sec, back.stamp.nanosec) != \
            (name, LockstepProgress.RUNNING, 2**31 - 1, 999_999_999):
        raise RuntimeError(f'LockstepProgress: unexpected serialized layout ({back})')
    return prefix, pack


class LockstepReporter:
    """The consumer's side: publishes its progress on ``/lockstep`` (only under simulated time).

    ``subscriptions`` (or a callable that gives them, for a consumer that
    subscribes as it discovers topics) and ``publishers`` are its inputs and
    outputs: it is ready once they are matched (:func:`unmatched`, with
    ``need_publisher``) and ``ready()``, when given, returns None too (else what it
    waits for).  Until its first input it sends JOINING when ready, WAITING when
    not, with the matches of each endpoint, and says why every 5 s.
    """

    def __init__(self, node, subscriptions=(), publishers=(), need_publisher: bool = True, ready=None):
        self.node = node
        self._subscriptions = subscriptions if callable(subscriptions) else (lambda: subscriptions)
        self._publishers = tuple(publishers)
        self._need_publisher = need_publisher
        self._ready = ready
        self._waiting_since = time.monotonic()
        self.name = node.get_fully_qualified_name()
        self.pub = node.create_publisher(LockstepProgress, LOCKSTEP_TOPIC, LOCKSTEP_QOS)
        self._sent_ns = None          # progress last published
        self._latest_ns = None        # progress last reached
        self._msg = LockstepProgress(node=self.name, state=LockstepProgress.WAITING)
        self._running = _running_template(self.name)
        self._timer = node.create_timer(JOIN_PERIOD_S, self._heartbeat,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _heartbeat(self):
        m = self._msg
        if m.state in (LockstepProgress.JOINING, LockstepProgress.WAITING):
            subs = list(self._subscriptions())
            # the matches first, then the check: a match made in between makes the report short, not ready
            m.subscribed = [s.topic_name for s in subs]
            m.publishers_matched = [s.get_publisher_count() for s in subs]
            m.published = [p.topic_name for p in self._publishers]
            m.subscribers_matched = [p.get_subscription_count() for p in self._publishers]
            why = unmatched(self.node, subs, self._publishers, self._need_publisher)
            if why is None and self._ready is not None:
                why = self._ready()
            m.state = LockstepProgress.JOINING if why is None else LockstepProgress.WAITING
            now = time.monotonic()
            if why is None:
                self._waiting_since = now
            elif now - self._waiting_since >= 5.0:
                self._waiting_since = now
                self.node.get_logger().info(f'lockstep: not joining yet, {why}')
        if self._latest_ns is not None and self._latest_ns != self._sent_ns:
            self.progress(self._latest_ns, force=True)       # the last progress, however small the step
            return
        self.pub.publish(m)

    def progress(self, stamp_ns: int, force: bool = False) -> None:
        """Everything up to ``stamp_ns`` is processed."""
        self._latest_ns = int(stamp_ns)
        if self._sent_ns is not None and not force and stamp_ns - self._sent_ns < REPORT_STEP_S * 1e9:
            return
        self._sent_ns = int(stamp_ns)
        # (a stamp past the last instant a Time holds is reported as that instant: no clock goes further)
        sec, nsec = divmod(min(int(stamp_ns), _LAST_TIME_NS), 1_000_000_000)
        m = self._msg                      # what the heartbeat repeats
        if m.state != LockstepProgress.RUNNING:
            m.state = LockstepProgress.RUNNING
            m.subscribed, m.publishers_matched, m.published, m.subscribers_matched = [], [], [], []
        m.stamp.sec, m.stamp.nanosec = sec, nsec
        prefix, pack = self._running
        self.pub.publish(prefix + pack(sec, nsec))

    def leave(self) -> None:
        """Publish LEAVING (the source stops waiting for this node) and stop the heartbeat."""
        self._timer.cancel()
        self._msg.state = LockstepProgress.LEAVING
        try:
            self.pub.publish(self._msg)
            # delivered before the node goes (a clock source would otherwise wait out its timeout)
            from rclpy.duration import Duration
            self.pub.wait_for_all_acked(Duration(seconds=1.0))
        except Exception:  # noqa: BLE001 - the context may be going down already
            pass
