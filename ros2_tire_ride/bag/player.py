"""``ride_bag play``: publish a bag's messages with their recorded timing, as ``ros2 bag play`` does.

The serialized bytes from the bag are published as they are (rclpy's
``Publisher.publish(bytes)``): no decode or encode.  Message ``k`` with bag
time t_k goes out at wall time w_0 + (t_k - t_0) / rate (``-r``), where t_0
is the first message's time (plus ``--start-offset``); ``-l`` loops (the bag
time restarts, so the header stamps jump back: the nodes restart their
integration and statistics on that jump).  ``--clock [HZ]`` publishes
``/clock`` with the bag time at HZ (40 by default, like rosbag2) and before
the first message, so nodes with ``use_sim_time`` follow the bag.

Publishers use the recorded offered QoS (reliability, durability) with a
depth of at least 1000 for reliable topics, so a replay at a high rate does
not drop messages.  ``--wait-for-subscribers`` holds the start until every
publisher has a matched subscription (otherwise the first messages go to no
one, as with rosbag2; ``--wait-for-subscribers 2`` when a recorder listens
too); at the end the player waits (up to 5 s) until
reliable subscribers have acknowledged everything.

``--lockstep N`` (with ``--clock``) makes the player the clock's source in
lockstep with its consumers (:mod:`ros2_tire_ride.nodes.lockstep`): it starts
when N of them have joined on ``/lockstep`` and publishes a message only when
the slowest is at most ``--lockstep-lead`` behind it, so a replay loses
nothing however slow the machine; ``-r`` becomes an upper bound and ``-r 0``
means as fast as the consumers allow.  A message is placed in time by its
header stamp when it has one (what the consumers report their progress in:
a recorder stamps bag times when messages arrive, up to a lead later), else
by its bag time; ``/clock`` follows those times (at least every 10 ms).
"""
from __future__ import annotations

import math
import signal
import struct
import sys
import time

from .errors import BagError
from .reader import BagReader
from .recorder import _Stop, message_class

__all__ = ['run_play', 'parse_remaps', 'check_play_options']


def parse_remaps(items) -> dict:
    """``old:=new`` pairs -> {'/old': '/new'} (names made absolute)."""
    out = {}
    for item in items or ():
        if ':=' not in item:
            raise BagError(None, f'--remap {item!r}: expected old:=new')
        old, new = item.split(':=', 1)
        if not old or not new:
            raise BagError(None, f'--remap {item!r}: expected old:=new')
        old, new = (x if x.startswith('/') else '/' + x for x in (old, new))
        from rclpy.exceptions import InvalidTopicNameException
        from rclpy.validate_topic_name import validate_topic_name
        try:
            validate_topic_name(new)
        except InvalidTopicNameException as exc:
            raise BagError(None, f'--remap {item!r}: {new!r} is not a valid topic name '
                           f'({str(exc).splitlines()[0]})') from None
        out[old] = new
    return out


#: the options that mirror a parameter of the road publisher's clock take its range (model/parameters.py)
_AS_PARAMETER = (('--lockstep', 'lockstep', 'lockstep.consumers'),
                 ('--lockstep-lead', 'lockstep_lead', 'lockstep.lead'),
                 ('--lockstep-timeout', 'lockstep_timeout', 'lockstep.timeout'),
                 ('--wait-for-subscribers', 'wait_for_subscribers', 'wait_for_subscribers'))
MAX_CLOCK_HZ = 10000.0
#: -r: slower than this a replay does not end (one message of a second-long bag per quarter hour)
MIN_RATE = 1e-3


def check_play_options(opts) -> None:
    """Refuse a play option outside its range (:class:`BagError` naming it), before anything is opened."""
    from ..model.parameters import ParameterError, validate_value
    for flag, attr, name in _AS_PARAMETER:
        value = getattr(opts, attr, None)
        if value is None:
            continue
        try:
            validate_value(name, value)
        except ParameterError as exc:
            raise BagError(None, f'{flag}: {exc.problem.rstrip()} (the range of the parameter {name})') \
                from None
    lockstep = int(getattr(opts, 'lockstep', 0) or 0)
    if lockstep and not opts.clock:
        raise BagError(None, '--lockstep needs --clock: the player is then the clock its consumers follow')
    if not (math.isfinite(opts.rate) and (opts.rate >= MIN_RATE or (lockstep and opts.rate == 0))):
        raise BagError(None, f'--rate {opts.rate:g}: allowed a finite factor >= {MIN_RATE:g} (or 0 with --lockstep: '
                       'as fast as the consumers allow)')
    if opts.clock and not 0 < opts.clock <= MAX_CLOCK_HZ:
        raise BagError(None, f'--clock {opts.clock:g} Hz: allowed (0, {MAX_CLOCK_HZ:g}] Hz (or no --clock)')


def _qos(conn_qos):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    reliable, transient, depth = True, False, 1000
    if conn_qos:
        q = conn_qos[0]
        reliable = q.reliability.name != 'BEST_EFFORT'
        transient = q.durability.name == 'TRANSIENT_LOCAL'
        depth = max(int(q.depth) or 1, 1000 if reliable else 100)
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)


def run_play(opts, ros_args) -> int:
    """Play the bag ``opts.bag``; returns the exit status."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    check_play_options(opts)
    lockstep = int(getattr(opts, 'lockstep', 0) or 0)
    remaps = parse_remaps(opts.remap)
    stop = _Stop()
    bag = BagReader(opts.bag).open()
    try:
        topics = bag.topics()
        names = {t.name for t in topics}
        if opts.topics:
            want = {t if t.startswith('/') else '/' + t for t in opts.topics}
            missing = want - names
            if missing:
                raise BagError(bag.path, 'has no topic ' + ', '.join(sorted(missing)) + '; topics: '
                               + ', '.join(sorted(names)))
        else:
            want = set(names)
        stray = sorted(set(remaps) - want)
        if stray:                           # (a remap of nothing played was ignored)
            raise BagError(bag.path, '--remap of a topic not played: ' + ', '.join(stray) + '; played: '
                           + ', '.join(sorted(want)))
        if opts.clock:
            want.discard('/clock')          # the player's own clock replaces the recorded one
        classes = {}
        for t in topics:
            if t.name not in want or t.count == 0:
                continue
            try:
                classes[t.name] = (message_class(t.type), t)
            except BagError as exc:
                if opts.topics:
                    raise BagError(bag.path, f'topic {t.name}: {exc.problem}') from None
                print(f'ride_bag play: warning: {t.name}: {exc.problem}; not played', file=sys.stderr)
        if not classes:
            raise BagError(bag.path, 'has no message to play' + (' on ' + ', '.join(sorted(want)) if want else ''))
        if opts.start_offset > 0 and bag.start_ns + opts.start_offset * 1e9 > bag.end_ns:
            raise BagError(bag.path, f'--start-offset {opts.start_offset:g} s is beyond the bag, which lasts '
                           f'{bag.duration_ns * 1e-9:.3f} s (allowed: 0 .. {bag.duration_ns * 1e-9:.3f})')
        stop.install()
        try:
            rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
        except Exception as exc:  # noqa: BLE001
            raise BagError(opts.bag, f'cannot start ROS: {exc}') from None
        node = Node(opts.node_name)
        executor = None
        try:
            pubs = {name: node.create_publisher(cls, remaps.get(name, name), _qos(t.qos))
                    for name, (cls, t) in classes.items()}
            clock_pub = None
            if opts.clock:
                from rclpy.qos import QoSProfile
                from rosgraph_msgs.msg import Clock
                clock_pub = node.create_publisher(Clock, '/clock', QoSProfile(depth=100))
            need = int(opts.wait_for_subscribers or 0)
            if need > 0:
                t_end = time.monotonic() + opts.wait_timeout
                while not stop.requested and time.monotonic() < t_end and \
                        any(p.get_subscription_count() < need for p in pubs.values()):
                    time.sleep(0.02)
                lonely = [f'{n} ({p.get_subscription_count()})' for n, p in pubs.items()
                          if p.get_subscription_count() < need]
                if lonely:
                    node.get_logger().warning(f'fewer than {need} subscribers after {opts.wait_timeout:g} s on '
                                              + ', '.join(lonely))
                for name, pub in pubs.items():
                    who = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                                 for i in node.get_subscriptions_info_by_topic(remaps.get(name, name)))
                    print(f'ride_bag play: {remaps.get(name, name)}: {pub.get_subscription_count()} matched; '
                          f"subscribers known: {', '.join(who) or '-'}", flush=True)
            t_go = time.monotonic() + opts.delay
            while not stop.requested and time.monotonic() < t_go:      # (a signal ends the wait too)
                time.sleep(min(0.05, max(t_go - time.monotonic(), 0.0)))
            print(f'ride_bag play: {bag.path}: ' + ', '.join(f'{n} -> {remaps.get(n, n)}' if n in remaps else n
                                                               for n in sorted(pubs))
                  + f' at {opts.rate:g}x' + (' (loop)' if opts.loop else '')
                  + (f', /clock in lockstep with {lockstep} consumers' if lockstep else
                     f', /clock at {opts.clock:g} Hz' if opts.clock else ''), flush=True)
            import threading
            gate = spinner = None
            done = threading.Event()
            if lockstep:
                from ..nodes.common import make_executor
                from ..nodes.lockstep import LockstepGate
                gate = LockstepGate(node, opts.lockstep_lead, opts.lockstep_timeout, lockstep)
                executor = make_executor()
                executor.add_node(node)

                def spin():
                    while not done.is_set() and rclpy.ok():
                        executor.spin_once(timeout_sec=0.05)
                spinner = threading.Thread(target=spin, name='player_spin', daemon=True)
                spinner.start()
                from ..nodes.lockstep import endpoints_matched
                while not stop.requested and not (gate.wait_joined(time.monotonic() + 0.2, stop) and
                                                  endpoints_matched(node, (), list(pubs.values()) + [clock_pub])):
                    pass
            t_play = time.monotonic()
            stamped = {name: _has_header(bag.typestore, t.type) for name, (_cls, t) in classes.items()}
            try:
                sent = _play_loop(bag, pubs, clock_pub, opts, stop, gate, stamped)
            finally:
                t_play = time.monotonic() - t_play
                done.set()
                if spinner is not None:
                    spinner.join(timeout=1.0)
            for p in pubs.values():
                if stop.hard:
                    break
                p.wait_for_all_acked(Duration(seconds=5.0))
            print(f'ride_bag play: published {sum(sent.values())} messages in {t_play:.3f} s ('
                  + ', '.join(f'{n}: {k}' for n, k in sorted(sent.items())) + ')'
                  + (f'; stopped by {signal.Signals(stop.signal).name}' if stop.signal else ''), flush=True)
            return 0
        finally:
            if executor is not None:
                executor.shutdown()     # lets go of the node's entities, so that destroy_node destroys them (run_node)
            node.destroy_node()
            if rclpy.ok():
                rclpy.try_shutdown()
    finally:
        bag.close()


def _has_header(typestore, msgtype: str) -> bool:
    """Whether messages of ``msgtype`` start with a std_msgs/Header (their stamp is then at CDR offset 4)."""
    fields = typestore.fielddefs.get(msgtype, (None, ()))[1] if typestore is not None else ()
    return bool(fields) and fields[0][1][1] == 'std_msgs/msg/Header'


def _header_ns(raw) -> int:
    """The header stamp of a CDR message that starts with std_msgs/Header."""
    order = '<' if raw[1] == 1 else '>'
    sec, nsec = struct.unpack_from(order + 'iI', raw, 4)
    return sec * 1_000_000_000 + nsec


def _play_loop(bag, pubs, clock_pub, opts, stop, gate=None, stamped=None) -> dict:
    from rosgraph_msgs.msg import Clock

    sent = {n: 0 for n in pubs}
    rate = float(opts.rate)
    period = 1.0 / opts.clock if opts.clock else None
    offset_ns = int(round(opts.start_offset * 1e9))
    clock_msg = Clock()

    def publish_clock(t_ns):
        clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
        clock_pub.publish(clock_msg)

    last_clock = None
    first_msg = None
    while True:
        t0 = bag.start_ns + offset_ns
        w0 = None
        next_clock = None
        for topic, _typ, t_ns, raw in bag.messages(list(pubs), check_counts=not offset_ns):
            if t_ns < t0:
                continue
            if w0 is None:
                w0 = time.monotonic()
                if clock_pub is not None:
                    publish_clock(t0)
                    last_clock = t0
                    next_clock = w0 + period
            due = w0 + (t_ns - t0) * 1e-9 / rate if rate > 0 else 0.0
            if gate is not None:
                # lockstep: time goes on only as far as the consumers allow, /clock follows it
                t_msg = _header_ns(raw) if stamped.get(topic) else t_ns
                if first_msg is None:
                    first_msg = t_msg
                while not stop.requested and not gate.wait(t_msg, first_msg, time.monotonic() + 0.1, stop):
                    pass
                while not stop.requested and time.monotonic() < due:
                    time.sleep(min(due - time.monotonic(), 0.05))
                if stop.requested:
                    return sent
                if t_msg - last_clock >= 10_000_000:
                    publish_clock(t_msg)
                    last_clock = t_msg
            else:
                while True:
                    if stop.requested:
                        return sent
                    now = time.monotonic()
                    if clock_pub is not None and now >= next_clock:
                        # bag time now; never ahead of the next message
                        publish_clock(min(t0 + (now - w0) * rate * 1e9, t_ns))
                        next_clock += period
                        if next_clock < now:
                            next_clock = now + period
                    if now >= due:
                        break
                    wake = due if clock_pub is None else min(due, next_clock)
                    time.sleep(min(max(wake - now, 0.0), 0.05))
            pubs[topic].publish(raw if isinstance(raw, bytes) else bytes(raw))
            sent[topic] += 1
        if gate is not None and last_clock is not None:
            publish_clock(max(last_clock, bag.end_ns))
            # the replay has ended once every consumer has taken it all
            last = max(last_clock, first_msg or last_clock)
            start = first_msg or last
            while not stop.requested and not gate.wait(last + gate.book.lead_ns, start, time.monotonic() + 0.1, stop):
                pass
        if not opts.loop or stop.requested or w0 is None:
            return sent
