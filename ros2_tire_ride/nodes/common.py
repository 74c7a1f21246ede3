"""Shared plumbing of the nodes: parameters from the model schema, QoS, topic names.

Parameters are declared from :data:`ros2_tire_ride.model.parameters.SPECS`
with descriptors (description with unit, numeric range, or allowed values),
so ``--ros-args --params-file config/ride.yaml`` and the offline CLI read one
schema.  Every node validates a change in full (a value alone, then the
physical model it implies) and refuses it through the normal
``set_parameters`` result, keeping its last good state.
"""
from __future__ import annotations

import math
import signal
import sys
from collections.abc import Callable, Iterable

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..model.parameters import SPECS, ParameterError, check_known, read_parameter_file, validate_value
from ..topics import (  # noqa: F401
    ACCEL_TOPIC,
    COMFORT_TOPIC,
    ESTIMATE_TOPIC,
    ESTIMATED_FORCE_TOPIC,
    ESTIMATED_ROAD_TOPIC,
    FORCE_TOPIC,
    HUB_IMU_TOPIC,
    IMU_TOPIC,
    ODOM_TOPIC,
    ROAD_TOPIC,
    ROUGHNESS_TOPIC,
    SPECTRUM_TOPIC,
    STATE_TOPIC,
    STATS_TOPIC,
    TRAVEL_TOPIC,
)

#: Reliable, keep-last 1000: road and ride streams must be lossless in faster-than-real-time bursts.
STREAM_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
#: Reports (statistics, spectra): reliable, small queue.
REPORT_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)


def descriptor(name: str, read_only: bool = False) -> ParameterDescriptor:
    """ParameterDescriptor for schema entry ``name`` (description, unit, range).

    Dynamically typed: rclpy would refuse an integer for a float (``m_s: 250`` in
    a YAML file, ``ros2 param set ... vehicle.k 20000``) with a type code; the
    schema's own check (:func:`validate_value`) takes an integer as a float and a
    whole float as an integer, and refuses anything else with the name, the type
    wanted and the range.  The type and range stay in the descriptor for tools.
    """
    spec = SPECS[name]
    unit = f' [{spec.unit}]' if spec.unit else ''
    d = ParameterDescriptor(name=name, description=spec.description + unit, read_only=read_only,
                            dynamic_typing=True)
    if spec.choices is not None:
        d.type = ParameterType.PARAMETER_STRING
        d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    elif isinstance(spec.default, bool):
        d.type = ParameterType.PARAMETER_BOOL
    elif isinstance(spec.default, str):
        d.type = ParameterType.PARAMETER_STRING
    elif isinstance(spec.default, int):
        d.type = ParameterType.PARAMETER_INTEGER
        lo = int(spec.minimum) if spec.minimum is not None else -(2 ** 31)
        hi = int(spec.maximum) if spec.maximum is not None else 2 ** 31 - 1
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=0)]
    else:
        d.type = ParameterType.PARAMETER_DOUBLE
        lo = spec.minimum if spec.minimum is not None else -math.inf
        hi = spec.maximum if spec.maximum is not None else math.inf
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        d.additional_constraints = f'allowed range {spec.range_text} {spec.unit}'.strip()
    return d


class SchemaParameters:
    """Declares schema parameters on ``node`` and validates every change.

    ``check(values)`` receives the full candidate set (current values with the
    change applied) and raises :class:`ParameterError` to refuse it;
    ``apply(values, changed)`` runs after an accepted change.
    """

    def __init__(self, node: Node, names: Iterable[str], check: Callable[[dict], None],
                 apply: Callable[[dict, set], None], read_only: Iterable[str] = ()):
        self.node, self.names = node, list(names)
        self._check, self._apply = check, apply
        self.values: dict = {name: SPECS[name].default for name in self.names}
        read_only = set(read_only)
        # what the parameter file and -p give this node: every name must be known (to some node), each
        # value right before anything is declared (a clear message instead of rclpy's exception)
        overrides = dict(getattr(node, '_parameter_overrides', {}))
        check_known(overrides)
        for name in self.names:
            if name in overrides:
                validate_value(name, overrides[name].value)
        strict = bool(node.declare_parameter('strict_parameters', False, ParameterDescriptor(
            description='refuse to start when a parameter of this node is not set (no defaults)',
            read_only=True)).value)
        defaulted = [n for n in self.names if n not in overrides]
        if defaulted and strict:
            raise ParameterError(defaulted[0], 'not set and strict_parameters is true; not set: '
                                 + ', '.join(defaulted))
        if defaulted:
            node.get_logger().info('not set, using the defaults: '
                                   + ', '.join(f'{n} = {SPECS[n].default!r}' for n in defaulted))
        # registered before declaring so that initial overrides (YAML, -p) are checked too;
        # while declaring, each value is checked alone, the whole set once all are known
        self._declaring = True
        node.add_on_set_parameters_callback(self._on_set)
        for name in self.names:
            p = node.declare_parameter(name, SPECS[name].default, descriptor(name, name in read_only))
            self.values[name] = validate_value(name, p.value)
        self._declaring = False
        self._check(dict(self.values))
        node.add_post_set_parameters_callback(self._on_post_set)

    def _on_set(self, params) -> SetParametersResult:
        cand = dict(self.values)
        try:
            for p in params:
                if p.name in self.names:
                    cand[p.name] = validate_value(p.name, p.value)
            if not self._declaring:
                self._check(cand)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_post_set(self, params) -> None:
        changed = set()
        for p in params:
            if p.name in self.names:
                self.values[p.name] = validate_value(p.name, p.value)
                changed.add(p.name)
        if changed:
            self._apply(dict(self.values), changed)


class InputDiagnostics:
    """Counters of one node input on ``/diagnostics`` (1 Hz), and a log line when a watched one moves.

    ``watched``: counters that mean dropped, bridged or restarted input; any of
    them above zero makes the status WARN.  A node with several inputs
    publishes them in one DiagnosticArray, the first input's status first
    (``publish(..., also=[other.status(...)])``; the others made with
    ``publish=False``).
    """

    def __init__(self, node: Node, what: str, hardware_id: str, watched: Iterable[str], publish: bool = True):
        from diagnostic_msgs.msg import DiagnosticArray
        self.node, self.what, self.hardware_id, self.watched = node, what, hardware_id, tuple(watched)
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10) if publish else None
        self._last: dict = {}

    def status(self, counters: dict, extra: dict | None = None):
        """This input's DiagnosticStatus (and the log line when a watched counter moved)."""
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
        st = DiagnosticStatus(name=f'{self.node.get_name()}: {self.what}', hardware_id=self.hardware_id)
        bad = any(counters[k] for k in self.watched)
        st.level = DiagnosticStatus.WARN if bad else DiagnosticStatus.OK
        st.message = f'{self.what}: samples dropped, bridged or restarted' if bad else 'ok'
        st.values = [KeyValue(key=k, value=str(v)) for k, v in {**counters, **(extra or {})}.items()]
        if any(counters[k] != self._last.get(k, 0) for k in self.watched):
            self.node.get_logger().warning(
                f'{self.what}: ' + ', '.join(f'{k} {counters[k]}' for k in self.watched))
        self._last = dict(counters)
        return st

    def publish(self, counters: dict, extra: dict | None = None, also=()) -> None:
        """One DiagnosticArray: this input's status, then ``also`` (other inputs' statuses)."""
        from diagnostic_msgs.msg import DiagnosticArray
        arr = DiagnosticArray()
        arr.header.stamp = self.node.get_clock().now().to_msg()
        arr.status = [self.status(counters, extra), *also]
        self.pub.publish(arr)


def release_node(node) -> None:
    """What a consumer node does on its way down, before ``Node.destroy_node``: LEAVING on ``/lockstep`` (the
    clock's source stops waiting for it at once) and its model or design worker stopped."""
    if getattr(node, 'lockstep', None) is not None:
        node.lockstep.leave()
    if getattr(node, '_pool', None) is not None:
        node._pool.shutdown(wait=False, cancel_futures=True)


#: longest stop of a node (s), from the first SIGINT or SIGTERM or the end of its spin loop, whichever comes
#: first; then its threads' stacks are dumped and it exits 1
TEARDOWN_S = 20.0


class _StopBound:
    """:data:`TEARDOWN_S` for the process to exit, counted from :meth:`arm` or from the first SIGINT or
    SIGTERM, then faulthandler dumps every thread's stack to stderr and exits 1 (its own C thread: no GIL
    needed).  A signal is seen by a thread reading the signal wakeup fd (written by the C handler), so the
    bound starts even if the main thread, which runs the Python handlers, is blocked in C and never
    gets to them.  The middleware has hung in a node's teardown (once in about twenty live runs on one core
    beside a busy loop, after the node had logged its end); then the stacks say where."""

    def __init__(self):
        import faulthandler
        import os
        import threading
        self._fh, self._os = faulthandler, os
        self._lock = threading.Lock()
        self._armed = False
        self._r, self._w = os.pipe()
        os.set_blocking(self._w, False)
        self._old_fd = signal.set_wakeup_fd(self._w, warn_on_full_buffer=False)
        self._thread = threading.Thread(target=self._watch, name='stop_bound', daemon=True)
        self._thread.start()

    def _watch(self):
        while True:
            b = self._os.read(self._r, 1)
            if not b or b[0] == 0:               # closed (0: see close)
                return
            if b[0] in (signal.SIGINT, signal.SIGTERM):
                self.arm()
                return

    def arm(self):
        with self._lock:
            if not self._armed:
                self._fh.dump_traceback_later(TEARDOWN_S, exit=True)
                self._armed = True

    def close(self):
        """The wakeup fd as it was, the watcher gone; the bound, once armed, stays: it covers the exit of
        the process too (Python's finalization, where the middleware's objects are destroyed, until
        faulthandler itself is finalized at its end)."""
        with self._lock:
            self._armed = True                   # (the watcher must not arm it again)
        signal.set_wakeup_fd(self._old_fd)
        self._os.write(self._w, b'\0')
        self._thread.join(timeout=1.0)
        self._os.close(self._r)
        self._os.close(self._w)


def run_node(factory: Callable[[], Node], args=None) -> int:
    """init, spin an EventsExecutor, shutdown: a node process's main (its return is the exit status, and the
    process's exit follows).  A bad startup parameter exits 2 with its message.

    SIGINT and SIGTERM end the spin loop; the node is destroyed (its threads
    and timers stopped, LEAVING sent on /lockstep) before the context goes, so
    nothing publishes into a dead context.  A stop longer than
    :data:`TEARDOWN_S` from the signal, the process's exit included, dumps
    every thread's stack to stderr and exits 1 (:class:`_StopBound`).
    SIGUSR1 dumps every thread's stack to stderr at any time (the node goes on).
    """
    import faulthandler

    from rclpy.signals import SignalHandlerOptions
    stop = []

    def on_signal(signum, _frame):
        stop.append(signum)
    argv = list(sys.argv if args is None else args)
    try:
        for path in params_files(argv):          # the CLI's reading of the file: the same messages
            read_parameter_file(path)
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except ParameterError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    except rclpy._rclpy_pybind11.RCLError as exc:       # malformed --ros-args
        print(f'error: {str(exc).splitlines()[0]}', file=sys.stderr)
        return 2
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    bound = _StopBound()
    # SIGUSR1 prints every thread's stack to stderr, at once, whatever the main thread is blocked in (the
    # handler is faulthandler's, in C): what a supervisor sends a node that did not stop, before SIGKILL
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    node = executor = None
    try:
        try:
            node = factory()
        except (ParameterError, rclpy.exceptions.InvalidParameterValueException) as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 2
        executor = make_executor()
        executor.add_node(node)
        # EventsExecutor.spin() (rclpy 9.1) runs a timer once and then stalls; spin_once with a
        # timeout is reliable, so the loop is ours
        while rclpy.ok() and not stop:
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        bound.arm()
        try:
            # the executor first: it lets go of the node's subscriptions, timers and services now (remove_node
            # only queues that for a next spin, and the executor's destructor, at run_node's return, would do it
            # after the context's shutdown), so that destroy_node destroys them at once, the context still up
            if executor is not None:
                executor.shutdown()
                executor = None
            if node is not None:
                node.destroy_node()
            if rclpy.ok():
                rclpy.try_shutdown()
        finally:
            bound.close()
        for s, h in old.items():
            signal.signal(s, h)
    return 0


def params_files(argv) -> list[str]:
    """The ``--params-file`` arguments in ``--ros-args`` of a command line."""
    out, in_ros = [], False
    for i, a in enumerate(argv):
        if a == '--ros-args':
            in_ros = True
        elif a == '--':
            in_ros = False
        elif in_ros and a == '--params-file' and i + 1 < len(argv):
            out.append(argv[i + 1])
    return out


def make_executor():
    """EventsExecutor where available (keeps up at kHz rates on 2 cores), else single-threaded."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    except ImportError:  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()


def stamp_to_sec(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def sec_to_stamp(t: float, msg_stamp) -> None:
    """Write time ``t`` (s) into a builtin_interfaces/Time."""
    ns = int(round(t * 1e9))
    msg_stamp.sec, msg_stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
