"""The node demo (README's main job): the node suite over DDS, measured vs predicted mean squares.

A small Python launcher, since ``ros2 launch`` is not available from PyPI
(``launch/ride.launch.py`` starts the same executables with the same
parameter file on a real ROS 2 install).  It starts hybrid_model_node,
spectral_analysis_node and, when the hybrid node simulates the sensors
``observer.sensors`` needs (``sensors.imu`` ...), ride_observer_node
(``use_sim_time``), and road_profile_publisher driving ``/clock`` in
lockstep with them (``lockstep.consumers``: the nodes, plus the demo itself
when it takes the observer's estimates; ``clock_rate`` an upper bound, 0 =
as fast as the slowest allows; ``end_time`` = 1 s + ``duration``), all with
``--ros-args --params-file <params>``.  It prints the ``ride/statistics``
report stamped at 1 s + duration (the window ending there) beside the
prediction, the observer's estimates against the hybrid node's truth
(:func:`~ros2_tire_ride.model.observer.compare_on_grid`, as ``tire-ride
estimate`` prints them), then the input counters of every node; it exits
non-zero if any sample was lost, dropped or bridged, or the report's window
holds fewer samples than the stream has in it, since the numbers would then
not mean what they say.  If a node fails, every child is stopped and the
failing node's last log lines are printed.  With ``record`` a bag
recorder (``ride_bag record --use-sim-time``, one more lockstep consumer
that joins once it has matched every node's publishers, so it loses
nothing) records the suite's topics: the drive, its truth and the
observer's live estimates, what ``tire-ride plot estimate`` draws.

DDS stays on loopback: the launcher sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
and, unless one is set, a ``ROS_DOMAIN_ID`` no other run on the machine holds, for itself and its children.
"""
from __future__ import annotations

import functools
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .domains import claimed_environment

EXECUTABLES = ('road_profile_publisher', 'hybrid_model_node', 'spectral_analysis_node', 'ride_observer_node')
OBSERVER = 'ride_observer_node'
RECORDER = 'ride_bag'
#: wall seconds the recorder gets to drain and close its bag after SIGINT (its drain is at most 3 s)
RECORDER_STOP_S = 30.0
#: s between the SIGUSR1 that asks a child for its stacks and the SIGKILL
STACKS_S = 1.0
CLOCK_START_S = 1.0
#: road block length under the simulated clock: the simulation step.  Nothing waits for a block in
#: simulated time, and each message costs the nodes DDS and rclpy work (a reliable publish to another
#: process about 50-90 us of the publisher's CPU here), so blocks of 50 ms (not the 5 ms that keep
#: real-time latency low): bench_pipeline --sim ran 13-14x real time with them against 10-11x with
#: 20 ms blocks and 9x with 5 ms, the same results to every printed digit (bench/README.md)
SIM_STEP_S = 0.05
STALL_S = 60.0           # the demo gives up when simulated time has not moved for this long (wall s)


def ros_environment(env=None) -> dict:
    """Environment for ROS processes here: loopback-only discovery, an own domain id (claimed on this machine
    for this process's life, :mod:`~ros2_tire_ride.domains`, unless one is set)."""
    env = claimed_environment(env)
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


def executable(name: str) -> str:
    """Path of a console script of this package: beside the interpreter (a venv), in
    ``lib/ros2_tire_ride`` of an ament prefix (where ``ros2 run`` looks), else on PATH."""
    cand = Path(sys.executable).parent / name
    if cand.exists():
        return str(cand)
    try:
        from ament_index_python.packages import get_package_prefix
        cand = Path(get_package_prefix('ros2_tire_ride')) / 'lib' / 'ros2_tire_ride' / name
        if cand.exists():
            return str(cand)
    except Exception:  # noqa: BLE001 - no ament index, or the package is not registered in it
        pass
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(f'{name}: not beside {sys.executable}, not in lib/ros2_tire_ride of an '
                                'ament prefix (AMENT_PREFIX_PATH), not on PATH')
    return found


def suite_publishers(values, observer: bool) -> dict:
    """Topic -> how many of the suite's nodes publish it, on parameter ``values`` (with the observer or
    not): what the suite's recorder waits to have matched before it joins the lockstep.  A recorder that
    joins before it has discovered a slow-starting node misses that node's first messages; the lockstep's
    settling second (``SETTLE_S``) only makes that unlikely."""
    from . import topics as t
    from .model.sensors import simulated_sensors
    topics = [t.ROAD_TOPIC, '/clock',                                               # the road publisher
              t.STATE_TOPIC, t.FORCE_TOPIC, t.ACCEL_TOPIC,                          # the hybrid node
              *(t.SENSOR_TOPICS[s] for s in simulated_sensors(values)),
              t.STATS_TOPIC, t.SPECTRUM_TOPIC, t.COMFORT_TOPIC, t.ROUGHNESS_TOPIC]  # the spectral node
    if observer:
        topics += [t.ESTIMATE_TOPIC, t.ESTIMATED_FORCE_TOPIC, t.ESTIMATED_ROAD_TOPIC]
    pubs = dict.fromkeys(topics, 1)
    pubs['/diagnostics'] = 3 if observer else 2          # the hybrid, spectral and observer nodes
    return pubs


def node_commands(params_file, clock_rate: float, extra: dict | None = None, end_time: float = 0.0,
                  consumers: int = 2, observer: bool = False, record=None) -> dict:
    """Command lines of the nodes (name -> argv; ride_observer_node with ``observer``, the bag recorder
    ``ride_bag record`` into the directory ``record`` if given).

    Overrides are node-prefixed (``-p node:name:=value``): rclpy applies a parameter file's
    node section after its ``/**`` section, and a plain ``-p`` lands in ``/**``, so it would not
    override what the file sets for the node (config/ride.yaml's ``road_profile_publisher``)."""
    extra = extra or {}
    base = ['--ros-args', '--params-file', str(params_file)]
    road = 'road_profile_publisher'
    cmds = {
        road: [executable(road), *base,
               '-p', f'{road}:publish_clock:=true', '-p', f'{road}:clock_rate:={float(clock_rate)}',
               '-p', f'{road}:lockstep.consumers:={int(consumers)}',
               '-p', f'{road}:end_time:={float(end_time)}', '-p', f'{road}:publish_period:={SIM_STEP_S}'],
        'hybrid_model_node': [executable('hybrid_model_node'), *base, '-p', 'use_sim_time:=true'],
        'spectral_analysis_node': [executable('spectral_analysis_node'), *base, '-p', 'use_sim_time:=true'],
    }
    if observer:
        cmds[OBSERVER] = [executable(OBSERVER), *base, '-p', 'use_sim_time:=true']
    if record is not None:
        from .model.parameters import load_parameter_file
        values = {**load_parameter_file(params_file), **extra.get('hybrid_model_node', {})}
        cmds[RECORDER] = [executable(RECORDER), 'record', '--use-sim-time', '-o', str(record),
                          '--wait-for-publishers',
                          *(f'{t}:{n}' for t, n in suite_publishers(values, observer).items())]
    for name, overrides in extra.items():
        for k, v in overrides.items():
            cmds[name] += ['-p', f'{name}:{k}:={v}']
    return cmds


class NodeFailed(RuntimeError):
    """A child node exited; ``name``, its return code and the last lines of its log."""

    def __init__(self, name: str, returncode, tail: str):
        super().__init__(f'{name} exited with status {returncode}')
        self.name, self.returncode, self.tail = name, returncode, tail


class Suite:
    """The nodes as child processes (own process group each, logs in ``log_dir``); a context manager.

    The road publisher holds the clock until ``consumers`` have joined the
    lockstep, so they may start in any order.
    """

    def __init__(self, params_file, clock_rate=0.0, extra=None, env=None, log_dir=None, end_time=0.0,
                 consumers=2, observer=False, record=None):
        self.cmds = node_commands(params_file, clock_rate, extra, end_time, consumers, observer, record)
        self.env = ros_environment(env)
        self._tmp = None
        if log_dir is None:
            self._tmp = tempfile.mkdtemp(prefix='ride_demo_')
            log_dir = self._tmp
        self.log_dir = Path(log_dir)
        self.procs: dict[str, subprocess.Popen] = {}
        self._logs = {}

    def __enter__(self):
        os.environ.update({k: self.env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID')})
        try:
            for name in [n for n in (*EXECUTABLES[1:], RECORDER) if n in self.cmds] + ['road_profile_publisher']:
                log = self._logs[name] = open(self.log_dir / f'{name}.log', 'w')
                self.procs[name] = subprocess.Popen(self.cmds[name], env=self.env, stdout=log,
                                                    stderr=subprocess.STDOUT, start_new_session=True)
        except BaseException:
            self.stop()
            raise
        return self

    def log_path(self, name: str) -> Path:
        return self.log_dir / f'{name}.log'

    def tail(self, name: str, lines: int = 20) -> str:
        try:
            text = self.log_path(name).read_text(errors='replace')
        except OSError:
            return ''
        return '\n'.join(text.splitlines()[-lines:])

    def alive(self) -> dict:
        return {n: p.poll() is None for n, p in self.procs.items()}

    def check(self) -> None:
        """Raise :class:`NodeFailed` for the first child that has exited."""
        for name, p in self.procs.items():
            if p.poll() is not None:
                raise NodeFailed(name, p.returncode, self.tail(name))

    def __exit__(self, *exc):
        self.stop()

    def stop(self, timeout=5.0):
        """SIGINT to every child, SIGKILL to those still running ``timeout`` s later; the return codes.
        The recorder goes first, while the nodes still run: it drains what the middleware still holds for
        it (a reliable writer's unacknowledged messages die with its process), and gets RECORDER_STOP_S (a
        killed recorder leaves a bag to reindex)."""
        rec = self.procs.get(RECORDER)
        if rec is not None:
            self._stop([rec], RECORDER_STOP_S)
        self._stop([p for name, p in self.procs.items() if name != RECORDER], timeout)
        for f in self._logs.values():
            f.close()
        return {n: p.returncode for n, p in self.procs.items()}

    @staticmethod
    def _stop(procs, timeout):
        """SIGINT to ``procs``; one still running ``timeout`` s later gets SIGUSR1 (the nodes and ``ride_bag``
        then write every thread's stack to their log: where it hung), and SIGKILL STACKS_S s after it."""
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        deadline = time.monotonic() + timeout
        for p in procs:
            try:
                p.wait(max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                try:
                    os.kill(p.pid, signal.SIGUSR1)
                    p.wait(STACKS_S)
                except (ProcessLookupError, subprocess.TimeoutExpired):
                    pass
                if p.poll() is None:
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def _counters(diag_msgs) -> dict:
    """{(node, input): {key: value}} from the nodes' input diagnostics (status 'node: input'; the
    latest of each: the spectral node has two inputs, ride/state and road/profile)."""
    out = {}
    for arr in diag_msgs:
        for st in arr.status:
            kv = {x.key: x.value for x in st.values}
            node, _, what = st.name.partition(':')
            out[(node.strip(), what.strip())] = kv
    return out


def observer_plan(values) -> tuple:
    """(start the observer?, why not): it runs when the hybrid node simulates every sensor of
    ``observer.sensors``; with no sensor simulated it is left out, a partial set is an error."""
    from .model.sensors import observer_sensors, simulated_sensors
    have, want = simulated_sensors(values), observer_sensors(values)
    if not have:
        return False, 'no simulated sensors (sensors.imu, sensors.hub, sensors.travel all false)'
    missing = [s for s in want if s not in have]
    if missing:
        keys = {'body': 'sensors.imu', 'hub': 'sensors.hub', 'travel': 'sensors.travel'}
        raise ValueError(f"observer.sensors {values['observer.sensors']} needs "
                         + ', '.join(f'{keys[m]}: true' for m in missing) + ' (the hybrid node simulates '
                         + ('+'.join(have)) + ')')
    return True, ''


def run_demo(params_file, duration=60.0, clock_rate=0.0, speed_change=None, log=print, record=None) -> int:
    """Run the suite for ``duration`` simulated seconds and print measured vs predicted; the exit status.
    ``record``: a new directory the suite's topics are recorded to (a bag)."""
    from .model.parameters import ParameterError, load_parameter_file
    values = load_parameter_file(params_file)       # fail early, with the parameter's name
    try:
        observe, why_not = observer_plan(values)
    except ValueError as exc:
        raise ParameterError('observer.sensors', str(exc).split('observer.sensors ', 1)[-1]) from None
    env = ros_environment()
    os.environ.update({k: env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID')})
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node

    from ros2_tire_ride_msgs.msg import RideEstimate, RideState, RideStatistics

    from .nodes.common import ESTIMATE_TOPIC, REPORT_QOS, STATE_TOPIC, STATS_TOPIC, STREAM_QOS, make_executor
    from .nodes.lockstep import LockstepReporter
    from .topics import SENSOR_LATENCY_NS
    end_s = CLOCK_START_S + float(duration)
    end_ns = int(round(end_s * 1e9))
    road_ns = math.ceil(1e9 / float(values['road.sample_rate']))    # (the grid's stamps are rounded to ns)
    rate_text = f'up to {clock_rate:g}x' if clock_rate > 0 else 'as fast as the nodes allow'
    nodes = 4 if observe else 3
    log(f'ros2_tire_ride demo: {nodes} nodes in lockstep, {duration:g} s simulated {rate_text}, '
        f'speed {values["speed"]:g} m/s, road {values["road.model"]}, '
        f'ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]} (loopback only)')
    if not observe:
        log(f'ride_observer_node not started: {why_not}')
    rclpy.init(args=['--ros-args', '-p', 'use_sim_time:=true'])
    node = Node('ride_demo')
    got = {'stats': None, 'diag': [], 'est': [], 'states': []}

    def on_stats(m):
        if m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == end_ns:
            got['stats'] = m
    node.create_subscription(RideStatistics, STATS_TOPIC, on_stats, REPORT_QOS)
    node.create_subscription(DiagnosticArray, '/diagnostics', got['diag'].append, 100)
    reporter = None
    lag_ns = int(round(float(values['observer.lag']) * 1e9))
    if observe:
        # the demo takes the estimates and the truth (ride/state): a lockstep consumer too, so it loses nothing
        subs = [node.create_subscription(RideEstimate, ESTIMATE_TOPIC, got['est'].append, STREAM_QOS),
                node.create_subscription(RideState, STATE_TOPIC, got['states'].append, STREAM_QOS)]
        reporter = LockstepReporter(node, subs)
    ex = make_executor()
    ex.add_node(node)
    t_wall0 = time.monotonic()
    consumers = 2 + (2 if observe else 0) + (1 if record is not None else 0)
    suite = Suite(params_file, clock_rate, env=env, end_time=end_s, consumers=consumers, observer=observe,
                  record=record)
    try:
        with suite:
            changed, speed_set = False, None
            last_t, last_move = -1.0, time.monotonic()
            while True:
                ex.spin_once(timeout_sec=0.05)
                if reporter is not None:
                    taken = _taken(got, lag_ns + SENSOR_LATENCY_NS)
                    if taken:
                        reporter.progress(taken)
                suite.check()
                now = node.get_clock().now().nanoseconds * 1e-9
                if now > last_t:
                    last_t, last_move = now, time.monotonic()
                elif time.monotonic() - last_move > STALL_S:
                    log(f'error: simulated time has not moved for {STALL_S:g} s (at {now:.3f} s)', file=sys.stderr)
                    for name in suite.cmds:
                        log(f'--- {name} (last lines)\n{suite.tail(name)}', file=sys.stderr)
                    return 1
                if speed_change is not None and not changed and now > CLOCK_START_S + duration / 2:
                    speed_set, changed = _set_speed(node, speed_change), True
                if speed_set is not None and speed_set.done():
                    res = speed_set.result().results[0]
                    speed_set = None
                    if not res.successful:      # (the CLI checks the speed first: this is a last guard)
                        log(f'error: the road publisher refused speed {speed_change:g} m/s: {res.reason}',
                            file=sys.stderr)
                        return 2
                    log(f'speed set to {speed_change:g} m/s')
                if got['stats'] is not None and _final_counters(got['diag'], end_ns, road_ns, observe) and \
                        (not observe or _took_everything(got, end_ns, lag_ns)):
                    break
            wall = time.monotonic() - t_wall0
    except NodeFailed as exc:
        log(f'error: {exc}; stopped the other nodes.  Last lines of its log ({suite.log_path(exc.name)}):\n'
            f'{exc.tail}', file=sys.stderr)
        return 1
    finally:
        if reporter is not None:
            reporter.leave()
        ex.shutdown()                   # lets go of the node's entities, so that destroy_node destroys them (run_node)
        node.destroy_node()
        rclpy.try_shutdown()
    stats = got['stats']
    log(f'{duration:.1f} s simulated in {wall:.1f} s wall ({duration / wall:.1f}x real time, start-up included); '
        f'report at {end_s:g} s: window {stats.window_length:g} s, {stats.sample_count} samples at '
        f'{stats.sample_rate:g} Hz, band {stats.band_min_hz:.3g}-{stats.band_max_hz:.3g} Hz at {stats.speed:g} m/s')
    log(f'{"signal":8s} {"measured E(y^2)":>16s} {"predicted":>14s} {"ratio":>8s}  unit')
    for name, unit, ms, pr in zip(stats.signal_names, stats.units, stats.mean_squares,
                                  stats.predicted_mean_squares):
        unit2 = f'({unit})^2' if '/' in unit else f'{unit}^2'
        log(f'{name:8s} {ms:16.5g} {pr:14.5g} {ms / pr if pr else float("nan"):8.3f}  {unit2}')
    if observe:
        _log_estimates(got, values, log, _estimate_cutoff(end_ns, lag_ns))
    counters = _final_counters(got['diag'], end_ns, road_ns, observe)
    lossy = []
    for who, keys in counters.items():
        log(f'{who}: ' + ', '.join(f'{k} {kv}' for k, kv in keys.items()))
        lossy += [f'{who} {k} {kv}' for k, kv in keys.items() if k in loss_keys() and kv != '0']
    if stats.samples_lost or stats.samples_bridged:
        lossy.append(f'window: {stats.samples_lost} samples lost, {stats.samples_bridged} bridged')
    full = window_knots(duration, float(values['spectral.window']), float(values['model.integration_rate']))
    if stats.sample_count != full:          # (the spectral node took the stream late: its window is short)
        lossy.append(f'window: {stats.sample_count} samples, of the {full} the stream has in it')
    for name, proc in suite.procs.items():          # (the numbers stand; a node that does not stop is a bug)
        if name != RECORDER and proc.returncode != 0:
            log(f'warning: {name} did not stop cleanly on SIGINT (exit status {proc.returncode}; a hung one '
                f'was asked for its stacks, then killed): see {suite.log_path(name)}', file=sys.stderr)
    if record is not None:
        lossy += _check_recording(record, suite, got, end_ns, _estimate_cutoff(end_ns, lag_ns) if observe else None,
                                  log)
    if lossy:
        log('error: input was lost or bridged, the numbers above do not describe the full stream: '
            + '; '.join(lossy), file=sys.stderr)
        return 3
    return 0


def window_knots(duration_s: float, window_s: float, rate_hz: float) -> int:
    """Knots of a stream that starts at ``CLOCK_START_S`` with a knot every 1 / ``rate_hz`` stamped in the
    window (end - ``window_s``, end], end = start + ``duration_s`` (exact: fractions of the floats)."""
    from fractions import Fraction
    period = 1 / Fraction(rate_hz)
    n = math.floor(Fraction(duration_s) / period)                   # knots 0..n up to the end
    first = max(0, math.floor((Fraction(duration_s) - Fraction(window_s)) / period) + 1)
    return max(0, n - first + 1)


def _stamp(m) -> int:
    return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec


def _taken(got, allowance_ns: int) -> int:
    """The demo's lockstep progress: the last ride/state knot taken, and the last estimate plus what
    comes after it (the observer's lag and the sensors' latency); 0 before both."""
    if not (got['states'] and got['est']):
        return 0
    m = got['states'][-1]
    from .topics import block_last_ns
    knot = block_last_ns(_stamp(m), len(m.t_z), m.sample_period)
    return min(knot, _stamp(got['est'][-1]) + allowance_ns)


def _estimate_cutoff(end_ns: int, lag_ns: int) -> int:
    """The last instant the demo compares: the observer's last readings come some ms before the road's end
    (the sensors' filter delay) and its estimates ``lag`` after them; a fixed cut-off before both makes the
    compared run the same on every run, whenever the demo stops listening."""
    from .topics import SENSOR_LATENCY_NS
    return end_ns - SENSOR_LATENCY_NS - lag_ns


def _took_everything(got, end_ns: int, lag_ns: int) -> bool:
    """Whether the demo has taken ride/state up to the end and the estimates up to the cut-off."""
    if not got['states'] or not got['est']:
        return False
    m = got['states'][-1]
    from .topics import block_last_ns
    knot = block_last_ns(_stamp(m), len(m.t_z), m.sample_period)
    return knot >= end_ns and _stamp(got['est'][-1]) >= _estimate_cutoff(end_ns, lag_ns)


def _check_recording(path, suite, got, end_ns: int, cutoff_ns: int | None, log) -> list:
    """The bag the recorder closed: its topics, and what it lacks of what the demo took (ride/state to
    ``end_ns``, the estimates to ``cutoff_ns``); the losses as the demo reports them."""
    from .bag.errors import BagError
    from .bag.reader import BagReader, stamp_ns
    from .topics import ESTIMATE_TOPIC, STATE_TOPIC
    code = suite.procs[RECORDER].returncode
    if code != 0:
        log(f'--- {RECORDER} record (last lines)\n{suite.tail(RECORDER)}', file=sys.stderr)
        return [f'{RECORDER} record exited with status {code}']
    lossy = []
    try:
        with BagReader(path) as bag:
            counts = {t.name: t.count for t in bag.topics()}
            took = {STATE_TOPIC: (got['states'], end_ns), ESTIMATE_TOPIC: (got['est'], cutoff_ns)}
            for topic, (msgs, upto) in took.items():
                if upto is None:
                    continue
                name = '/' + topic                    # (the recorder in the root namespace resolves it so)
                have = {stamp_ns(m.header.stamp) for _, m in bag.read(name)} if name in counts else set()
                want = {_stamp(m) for m in msgs if _stamp(m) <= upto}
                missing = sorted(want - have)
                if missing:
                    lossy.append(f'bag: {name} has {len(want) - len(missing)} of the {len(want)} messages the '
                                 f'demo took (missing {len(missing)} stamped {missing[0] * 1e-9:.3f} to '
                                 f'{missing[-1] * 1e-9:.3f} s)')
    except BagError as exc:
        return [f'bag: {exc}']
    log(f'bag {path}: {sum(counts.values())} messages (' + ', '.join(f'{t} {n}' for t, n in counts.items())
        + f'); the estimates beside the truth: tire-ride plot estimate {path} --out estimate.png')
    return lossy


def _log_estimates(got, values, log, cutoff_ns: int):
    """The observer's estimates up to ``cutoff_ns`` against the hybrid node's truth (as ``tire-ride
    estimate`` prints them)."""
    import numpy as np

    from .model.observer import accuracy_text, compare_on_grid
    from .topics import truth_from_states
    est = [m for m in got['est'] if _stamp(m) <= cutoff_ns]
    if not est:
        log('ride_observer_node: no estimates')
        return
    rate = float(values['sensors.rate'])
    truth, note, _ = compare_on_grid([_stamp(m) for m in est], np.array([m.t_z_lp for m in est]),
                                     np.array([m.road_elevation for m in est]), [m.speed for m in est], rate,
                                     truth_from_states(got['states']))
    head = (f'ride_observer_node ({est[0].sensors}, lag {est[0].lag * 1e3:g} ms, {rate:g} Hz): {len(est)} '
            f'estimates to {_stamp(est[-1]) * 1e-9:.3f} s')
    log(f"{head}; against hybrid_model_node's truth: {accuracy_text(truth)}" if truth is not None
        else f'{head}; no comparison with the truth: {note}')


_COUNTS = ('messages', 'samples', 'received', 'received_body', 'received_hub', 'received_travel', 'estimates',
           'swaps', 'refused_speeds')


@functools.lru_cache(maxsize=1)
def loss_keys() -> tuple:
    """Diagnostics keys that mean lost, dropped, bridged or restarted input, in the order printed: the nodes'
    own loss counters (the LOSS of model/integrator.py, analyzer.py, estimator.py, which set their
    /diagnostics WARN) and the hybrid node's bridged knots."""
    from .model.analyzer import AnalyzerCounters
    from .model.estimator import ObserverStream
    from .model.integrator import IntegratorCounters
    return tuple(dict.fromkeys((*IntegratorCounters.LOSS, 'bridged', *AnalyzerCounters.LOSS, *ObserverStream.LOSS)))


def _final_counters(diag_msgs, end_ns: int, road_period_ns: int, observer: bool = False) -> dict | None:
    """The nodes' input counters once each has processed all of its input, else None: the hybrid node the
    road's last sample (the one at or before ``end_ns``, so within ``road_period_ns`` of it), the spectral
    node the hybrid node's last knot, the observer the last sensor reading the hybrid node published.  A
    snapshot one block earlier never passes (the counters printed are the same on every run)."""
    c = _counters(diag_msgs)
    hybrid = c.get(('hybrid_model_node', 'road input'), {})
    if int(hybrid.get('last_stamp_ns', -1)) <= end_ns - road_period_ns:
        return None
    need = {'hybrid_model_node': 'road input', 'spectral_analysis_node': 'ride/state input'}
    last = {'hybrid_model_node': end_ns - road_period_ns + 1,
            'spectral_analysis_node': int(hybrid['last_stamp_ns'])}
    if observer:
        if 'last_reading_ns' not in hybrid:
            return None
        need[OBSERVER] = 'sensor input'
        last[OBSERVER] = int(hybrid['last_reading_ns'])
    out = {}
    for node in need:
        kv = c.get((node, need[node]))
        if kv is None or int(kv.get('last_stamp_ns', -1)) < last[node]:
            return None
        out[f'{node} ({need[node]})'] = {k: kv[k] for k in _COUNTS + loss_keys()
                                         if k in kv and not (k.startswith('received_') and kv[k] == '0')}
    return out


def _set_speed(node, speed: float):
    """Ask the road publisher to take ``speed`` (the other nodes follow the messages): the future of the
    set, whose result the demo's loop reads as it spins."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(node, 'road_profile_publisher')
    client.wait_for_services(timeout_sec=5.0)
    return client.set_parameters([Parameter('speed', value=float(speed))])
