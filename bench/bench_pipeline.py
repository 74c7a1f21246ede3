"""The node suite in real time: CPU share, latency and losses (issue 4).

    python -m bench.bench_pipeline [--seconds S] [--rate 1000]

Not a test.  Starts road_profile_publisher, hybrid_model_node and
spectral_analysis_node as separate processes (``.venv/bin`` executables,
``--ros-args --params-file config/ride.yaml``, real time, no simulated clock,
``road.sample_rate`` = ``--rate``), each in its own process group, and runs a
probe node in this process that subscribes ``road/profile``,
``ride/contact_force``, ``ride/state`` and ``/diagnostics``.  Start order:
probe, hybrid and spectral nodes, and once the probe sees the hybrid node's
subscription and publishers, the road publisher; after ``--warmup`` seconds of
road the measurement window of ``--seconds`` starts.  At the end the road
publisher is stopped, the pipeline drains, the hybrid node's final counters
are read from ``/diagnostics``, and every child is stopped (SIGINT, then
SIGKILL) in ``finally``.

What is printed
* CPU share of each process over the window, % of one core
  (utime + stime from /proc/<pid>/stat; the machine has 2 cores).
* Latency over the contact-force messages stamped in the window.  The
  WrenchStamped stamp is the road-grid time of the output: the hybrid node
  computes the output at t when the road sample stamped t (the first at or
  after t) arrives, and publishes it at once.
  - ``probe(force) - stamp``: probe receive wall time minus the stamp.  In
    real-time mode the road sample stamped t is due at wall time t; the
    publisher sends the samples due 1 ms before each multiple of 5 ms (its
    ``TICK_S``) in one batch and the sample at the multiple, the stamp of an
    output (the node's outputs are on the absolute 5 ms grid), alone as soon
    as it is due.  With another ``--publisher-tick`` than 1 / publish_rate
    this and the next include up to one tick of batching delay.
  - ``pub(force) - stamp``: the same from the force's DDS source timestamp
    (rmw MessageInfo, taken by the hybrid node's writer): road-stamp to
    force-publish, literally.
  - ``probe(force) - probe(road)``: receive time of the force minus receive
    time of the road sample whose stamp brackets the force stamp (the sample
    that produced it), both in the probe: the road -> hybrid node -> probe
    path without the publisher's batching.  The goal is judged on this one.
  - ``pub(force) - pub(road)``: the two DDS source timestamps: transport to
    the hybrid node plus its callback, without the probe's own scheduling.
  - ``pub(road) - stamp``: the publisher's batching delay alone;
    ``rmw recv(force) - pub(force)``: transport to the probe alone.
  All clocks are the machine's realtime clock (no simulated time).
* Losses.  Each road sample carries ``distance`` = k v / rate, so the probe
  knows the publisher's sample index k: road samples published (k_last + 1),
  received by the probe (and which indices are missing), received by the
  hybrid node (its ``samples`` counter, diagnostic_msgs KeyValue on
  /diagnostics) against those published since the node's first sample (its
  ``run_start_ns`` KeyValue: the stamp of the sample that started its run).
  Samples published before the subscribers matched the new publisher (DDS
  discovery, volatile durability) are reported separately, not as losses.
  ride/state outputs: expected from the stamps (200 Hz grid) and from the
  node's ``outputs`` counter, against received by the probe.

Goals (issue 4): lossless at 1 kHz for 10 minutes, p99 latency < 2 ms,
hybrid node < 30 % of one core.  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and
a ROS_DOMAIN_ID no other run on the machine holds (unless one is set) are set
before any child starts.
"""
from __future__ import annotations

import argparse
import os
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ros2_tire_ride.domains import claimed_environment

GOAL_P99_S = 2e-3
GOAL_HYBRID_CPU = 30.0
REPO = Path(__file__).resolve().parents[1]
NODES = ('road_profile_publisher', 'hybrid_model_node', 'spectral_analysis_node')
CLK_TCK = os.sysconf('SC_CLK_TCK')


# ---------------------------------------------------------------- processes
def cpu_seconds(pid: int) -> float:
    """utime + stime of process ``pid`` (all its threads), s."""
    with open(f'/proc/{pid}/stat') as f:
        data = f.read()
    fields = data[data.rfind(')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def thread_cpu(pid: int) -> dict:
    """{(tid, name): utime + stime s} of the threads of ``pid``."""
    out = {}
    for task in Path(f'/proc/{pid}/task').iterdir():
        try:
            data = (task / 'stat').read_text()
        except OSError:
            continue
        name = data[data.find('(') + 1:data.rfind(')')]
        fields = data[data.rfind(')') + 2:].split()
        out[(int(task.name), name)] = (int(fields[11]) + int(fields[12])) / CLK_TCK
    return out


def machine_busy() -> tuple[float, float]:
    """(busy, total) jiffies of the whole machine from /proc/stat."""
    with open('/proc/stat') as f:
        vals = [int(x) for x in f.readline().split()[1:]]
    idle = vals[3] + vals[4]
    return sum(vals) - idle, sum(vals)


class Children:
    """Child processes, each in its own process group; stop() is idempotent."""

    def __init__(self, logdir: Path):
        self.procs: dict[str, subprocess.Popen] = {}
        self.logdir = logdir

    def start(self, name: str, argv: list[str], rt_priority: int | None = None):
        log = open(self.logdir / f'{name}.log', 'wb')
        self.procs[name] = p = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                                                stdin=subprocess.DEVNULL, cwd=REPO, start_new_session=True)
        log.close()
        if rt_priority:
            # at once, before the node creates its DDS threads: they inherit the policy
            os.sched_setscheduler(p.pid, os.SCHED_FIFO, os.sched_param(rt_priority))
        return p

    def dead(self):
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def stop(self, name: str, timeout: float = 5.0):
        p = self.procs.get(name)
        if p is None or p.poll() is not None:
            return
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGKILL, 2.0)):
            try:
                os.killpg(p.pid, sig)          # p.pid is its group leader (start_new_session)
            except ProcessLookupError:
                return
            try:
                p.wait(wait)
                return
            except subprocess.TimeoutExpired:
                continue

    def interrupt(self, name: str):
        """SIGINT to ``name``'s process group without waiting (stop() later makes sure)."""
        p = self.procs.get(name)
        if p is not None and p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass

    def stop_all(self):
        for name in list(self.procs):
            self.stop(name)

    def tail(self, name: str, n: int = 15) -> str:
        try:
            return '\n'.join((self.logdir / f'{name}.log').read_text(errors='replace').splitlines()[-n:])
        except OSError:
            return ''


# ---------------------------------------------------------------- probe
def _stamp(buf) -> float:
    """header.stamp of a serialized (CDR, little endian) message whose first field is a Header."""
    sec, nsec = struct.unpack_from('<iI', buf, 4)
    return sec + 1e-9 * nsec


def _road_fields(buf):
    """(first stamp s, sample period s, sequence, samples, speed) of a serialized RoadProfile block."""
    sec, nsec, n = struct.unpack_from('<iII', buf, 4)
    off = 12 + n                              # CDR offsets count from after the 4-byte encapsulation
    off += (-off) % 8
    period, seq, speed, count = struct.unpack_from('<dQdI', buf, 4 + off)
    return sec + 1e-9 * nsec, period, seq, count, speed


def _state_fields(buf):
    """(first stamp s, sequence, samples) of a serialized RideState block (Header, period, sequence, ...,
    then float64[] road_elevation)."""
    sec, nsec, n = struct.unpack_from('<iII', buf, 4)
    off = 12 + n
    off += (-off) % 8
    _period, seq = struct.unpack_from('<dQ', buf, 4 + off)
    off += 16 + 24 + 4                        # speed, omega_bar, road_speed; bridged
    count, = struct.unpack_from('<I', buf, 4 + off)
    return sec + 1e-9 * nsec, seq, count


def make_probe():
    """The probe node.  It has no executor: :meth:`spin_once` waits on its own wait set and takes
    every queued message with its rmw MessageInfo (source and received timestamps).

    (rclpy 9.1's EventsExecutor cannot deliver MessageInfo -- a callback taking (msg, info) fails
    with ``SystemError: null argument to internal routine`` -- and the SingleThreadedExecutor costs
    several times more CPU per message; this loop is cheaper than either.)
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rclpy.node import Node

    from ros2_tire_ride.nodes.common import FORCE_TOPIC, ROAD_TOPIC, STATE_TOPIC, STREAM_QOS
    from ros2_tire_ride_msgs.msg import RideState, RoadProfile

    class Probe(Node):
        """Records receive times (wall, and the rmw source/received timestamps) of the streams."""

        def __init__(self):
            super().__init__('bench_pipeline_probe')
            self.road, self.force, self.state = [], [], []
            self.diag = []                    # (receive wall s, {key: value}) of the hybrid node

            def unused(*_):
                raise AssertionError('the probe has no executor')
            self._subs = [
                (self.create_subscription(RoadProfile, ROAD_TOPIC, unused, STREAM_QOS, raw=True), self._on_road),
                (self.create_subscription(WrenchStamped, FORCE_TOPIC, unused, STREAM_QOS, raw=True), self._on_force),
                (self.create_subscription(RideState, STATE_TOPIC, unused, STREAM_QOS, raw=True), self._on_state),
                (self.create_subscription(DiagnosticArray, '/diagnostics', unused, 100), self._on_diag)]
            self._ws = _rclpy.WaitSet(len(self._subs), 0, 0, 0, 0, 0, self.context.handle)

        def spin_once(self, timeout_sec: float) -> int:
            """Wait up to ``timeout_sec`` for messages; take all that are queued; return how many."""
            ws = self._ws
            ws.clear_entities()
            for sub, _ in self._subs:
                ws.add_subscription(sub.handle)
            ws.wait(int(timeout_sec * 1e9))
            ready = ws.get_ready_entities('subscription')
            n = 0
            for sub, handler in self._subs:
                if sub.handle.pointer not in ready:
                    continue
                with sub.handle:
                    while True:
                        r = sub.handle.take_message(sub.msg_type, sub.raw)
                        if r is None:
                            break
                        handler(r[0], r[1])
                        n += 1
            return n

        # record, nothing else (raw CDR, stamps read with struct)
        def _on_road(self, buf, info):
            self.road.append((time.time_ns(), info['source_timestamp'], info['received_timestamp'], bytes(buf)))

        def _on_force(self, buf, info):
            self.force.append((time.time_ns(), info['source_timestamp'], info['received_timestamp'], _stamp(buf)))

        def _on_state(self, buf, info):
            self.state.append((time.time_ns(),) + _state_fields(buf))

        def _on_diag(self, msg, info):
            for st in msg.status:
                if 'hybrid_model_node' in st.name:
                    self.diag.append((time.time(), {kv.key: kv.value for kv in st.values}))

    return Probe()


# ---------------------------------------------------------------- statistics
def pct(a, q):
    import numpy as np
    return float(np.percentile(a, q)) if len(a) else float('nan')


def latency_rows(probe, t_lo, t_hi, delay):
    """Latency samples (s) by definition, for force stamps in [t_lo, t_hi].

    A force sample stamped t is the decimation filter's output for instant t:
    it needs the knots up to t + ``delay`` (the filter's group delay), so the
    road sample it depends on last is the one stamped t + delay, and the road
    block that brings it is the one whose samples span that stamp.
    """
    import numpy as np
    blocks = sorted((_road_fields(r[3]), r[0], r[1]) for r in probe.road)
    t_last = np.array([b[0][0] + (b[0][3] - 1) * b[0][1] for b in blocks])
    r_recv = np.array([b[1] for b in blocks]) * 1e-9
    r_src = np.array([b[2] for b in blocks]) * 1e-9
    f = np.array([(x[3], x[0] * 1e-9, x[1] * 1e-9, x[2] * 1e-9) for x in probe.force if t_lo <= x[3] <= t_hi])
    if not f.size:
        return {}
    dep = f[:, 0] + delay                               # stamp of the last road sample each output needs
    out = {'probe(force) - dependency stamp': f[:, 1] - dep,
           'pub(force) - dependency stamp': f[:, 2] - dep}
    if t_last.size:
        j = np.searchsorted(t_last, dep - 1e-6)          # the block whose last sample is at or after it
        ok = (j < t_last.size)
        j, fo = j[ok], f[ok]
        out['probe(force) - probe(road)'] = fo[:, 1] - r_recv[j]
        out['pub(force) - pub(road)'] = fo[:, 2] - r_src[j]
    sel = (t_last >= t_lo) & (t_last <= t_hi)
    out['pub(road) - last stamp (block wait)'] = r_src[sel] - t_last[sel]
    out['rmw recv(force) - pub(force) at probe'] = f[:, 3] - f[:, 2]
    return out


def loss_report(probe, final_diag):
    """Losses from the sequence numbers (samples sent before each block) and the hybrid node's counters."""
    import numpy as np
    lines = []
    if not probe.road:
        return ['no road block reached the probe'], False
    f = np.array(sorted((x[2], x[3]) for x in (_road_fields(r[3]) for r in probe.road)))
    seq, n = f[:, 0], f[:, 1]
    expected = int(seq[-1] + n[-1] - seq[0])
    missing = expected - int(n.sum())
    ok = missing == 0
    lines.append(f'road: {int(seq[-1] + n[-1])} samples published; the probe received {int(n.sum())} of the '
                 f'{expected} since its first block (sequence {int(seq[0])}; earlier ones went out before it '
                 f'matched): {missing} missing')
    if final_diag is None:
        lines.append('  hybrid node: no /diagnostics received')
        ok = False
    else:
        keys = ('samples', 'lost', 'dropped_nonfinite', 'dropped_backwards', 'gaps', 'bridged', 'resets')
        lines.append('  hybrid node counters: ' + ', '.join(f'{k} {final_diag.get(k)}' for k in keys))
        ok = ok and all(final_diag.get(k) == '0' for k in keys[1:])
    if probe.state:
        st = np.array(sorted((x[2], x[3]) for x in probe.state))
        exp = int(st[-1, 0] + st[-1, 1] - st[0, 0])
        got = int(st[:, 1].sum())
        lines.append(f'ride/state: {got} knots received of {exp} since the first block: {exp - got} missing')
        ok = ok and exp == got
        lines.append(f'ride/contact_force: received {len(probe.force)}')
    return lines, ok


# ---------------------------------------------------------------- simulated time
def offline_floor(values, seconds: float, block_s: float) -> dict:
    """Real-time factors of the offline paths on the suite's road, measured here: the integrator fed the
    road in the suite's blocks (what the node computes), and in 2000-sample batches (what bag simulate does)."""
    import numpy as np

    from ros2_tire_ride.model.hybrid import HybridModel
    from ros2_tire_ride.model.integrator import RideIntegrator
    from ros2_tire_ride.model.road_events import road_from_values
    road = road_from_values(values)
    rate, v = float(values['road.sample_rate']), float(values['speed'])
    n = int(seconds * rate)
    z, slope = road.evaluate(v * np.arange(n) / rate)
    zd = v * slope
    model = HybridModel.from_values(values, v)
    out = {}
    for label, size in (('integrator, suite blocks', int(round(block_s * rate))), ('integrator, batches', 2000)):
        integ = RideIntegrator(model, values['model.integration_rate'], values['model.publish_rate'])
        integ.push_block(1_000_000_000, 1 / rate, z[:size], zd[:size], v, 0)       # caches warm
        t0 = time.perf_counter()
        for k0 in range(size, n, size):
            integ.push_block(1_000_000_000 + round(k0 * 1e9 / rate), 1 / rate, z[k0:k0 + size], zd[k0:k0 + size],
                             v, k0)
        out[label] = (n - size) / rate / (time.perf_counter() - t0)
    return out


def run_sim(a, params, values) -> int:
    """The three nodes under the road publisher's clock, in lockstep: what the suite holds losslessly."""
    from ros2_tire_ride.launcher import SIM_STEP_S, Suite
    step = SIM_STEP_S if a.step is None else a.step
    logdir = Path(a.logdir) if a.logdir else Path(tempfile.mkdtemp(prefix='bench_pipeline_sim_'))
    logdir.mkdir(parents=True, exist_ok=True)
    end = 1.0 + a.sim_seconds
    print(f'# bench_pipeline --sim: {a.sim_seconds:g} s simulated, clock_rate {a.clock_rate:g} (0: no bound), '
          f'road blocks of {step * 1e3:g} ms, ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]}, logs in {logdir}')
    print('# load average before start (1, 5, 15 min): ' + ', '.join(f'{x:.2f}' for x in os.getloadavg()))
    road_log = logdir / 'road_profile_publisher.log'
    suite = Suite(params, a.clock_rate, extra={'road_profile_publisher': {'publish_period': step}},
                  log_dir=logdir, end_time=end)
    with suite:
        pids = {n: p.pid for n, p in suite.procs.items()}
        cpu0 = None
        deadline = time.monotonic() + 120.0 + 20.0 * a.sim_seconds
        while time.monotonic() < deadline:
            time.sleep(0.01)
            suite.check()
            text = road_log.read_text(errors='replace')
            if cpu0 is None and 'joined (2 of 2' in text:
                cpu0 = {n: cpu_seconds(pid) for n, pid in pids.items()}
            if 'drive ended' in text:
                break
        else:
            print('error: the drive did not end', file=sys.stderr)
            return 1
        cpu1 = {n: cpu_seconds(pid) for n, pid in pids.items()}
        time.sleep(1.2)                                 # the nodes' last diagnostics (1 Hz, steady clock)
    logs = {n: suite.tail(n, 400) for n in pids}
    line = [x for x in road_log.read_text().splitlines() if 'drive ended' in x][-1]
    rtf = float(line.split('(')[1].split('x real time')[0])
    print(f'\nsuite: {line.split(": ", 2)[-1]}')
    print('CPU s per simulated s (from the lockstep start to the end of the drive, start-up excluded):')
    for n in cpu1:
        print(f'  {n:26s} {(cpu1[n] - cpu0[n]) / a.sim_seconds:7.4f}')
    total = sum(cpu1[n] - cpu0[n] for n in cpu1) / a.sim_seconds
    print(f'  {"all three":26s} {total:7.4f}   (2 cores hold at most {2 / total:.1f}x real time)')
    # the nodes log a warning whenever one of their loss counters moves (nodes.common.InputDiagnostics)
    lost = [f'{n}: {w[-1]}' for n, text in logs.items()
            for w in [[x for x in text.splitlines() if 'input:' in x and 'WARN' in x]] if w]
    floor = offline_floor(values, min(a.sim_seconds, 60.0), step)
    print('\noffline floor, same road, this run (one process, no DDS):')
    for label, x in floor.items():
        print(f'  {label:30s} {x:8.1f}x real time')
    hyb = (cpu1['hybrid_model_node'] - cpu0['hybrid_model_node']) / a.sim_seconds
    print('\ngoals (issue 10):')
    print(f'  lossless: {"met" if not lost else "MISSED: " + "; ".join(lost)}')
    print(f'  >= 10x real time with all three nodes: {rtf:.1f}x -> {"met" if rtf >= 10 else "MISSED"}')
    print(f'  hybrid node <= 0.05 CPU s per simulated s: {hyb:.4f} -> {"met" if hyb <= 0.05 else "MISSED"}')
    print('# load average after (1, 5, 15 min): ' + ', '.join(f'{x:.2f}' for x in os.getloadavg()))
    return 0


# ---------------------------------------------------------------- main
def parse_args(argv=None):
    p = argparse.ArgumentParser(prog='python -m bench.bench_pipeline', description=__doc__.split('\n\n')[0])
    p.add_argument('--seconds', type=float, default=60.0, help='measurement window, s (default: %(default)s)')
    p.add_argument('--rate', type=float, default=1000.0, help='road.sample_rate, Hz (default: %(default)s)')
    p.add_argument('--warmup', type=float, default=3.0, help='road seconds before the window (default: %(default)s)')
    p.add_argument('--params', default='config/ride.yaml', help='params file (default: %(default)s)')
    p.add_argument('--no-spectral', action='store_true', help='do not start spectral_analysis_node')
    p.add_argument('--profile-hybrid', metavar='FILE',
                   help='run hybrid_model_node under cProfile and write its stats to FILE (inflates its CPU)')
    p.add_argument('--publisher-tick', type=float, metavar='S',
                   help='experiment: the road publisher\'s publish_period (block length) S (default 5 ms)')
    p.add_argument('--sim', action='store_true',
                   help='simulated time: the three nodes in lockstep under the road publisher\'s clock, '
                        'as fast as they go (or --clock-rate); real-time factor, CPU per simulated second, '
                        'losses, beside the offline floor of the same run')
    p.add_argument('--sim-seconds', type=float, default=120.0, help='with --sim: simulated s (default: %(default)s)')
    p.add_argument('--clock-rate', type=float, default=0.0, help='with --sim: upper bound (default 0: none)')
    p.add_argument('--step', type=float, default=None,
                   help='with --sim: road block length s (default: the launcher\'s simulation step)')
    p.add_argument('--rt-priority', type=int, metavar='N',
                   help='experiment: run the road publisher and the hybrid node with SCHED_FIFO priority N '
                        '(1..99, needs root; set at start, inherited by their threads)')
    p.add_argument('--dump', metavar='FILE.npz', help='save the raw probe records (numpy .npz) for analysis')
    p.add_argument('--logdir', help='directory for the children\'s logs (default: a new temporary one)')
    a = p.parse_args(argv)
    if not a.seconds > 0 or not a.warmup >= 0:
        p.error('--seconds must be > 0 and --warmup >= 0')
    if a.publisher_tick is not None and not 0 < a.publisher_tick <= 1.0:
        p.error('--publisher-tick must be in (0, 1] s')
    if a.rt_priority is not None and not 1 <= a.rt_priority <= 99:
        p.error('--rt-priority must be in 1..99')
    if not 0 < a.rate <= 10000:
        p.error('--rate must be in (0, 10000] Hz')
    return a


def main(argv=None) -> int:
    a = parse_args(argv)
    params = Path(a.params)
    if not params.is_absolute():
        params = (Path.cwd() / params).resolve()
    if not params.is_file():
        print(f'error: --params {a.params}: no such file', file=sys.stderr)
        return 2
    sys.path.insert(0, str(REPO))
    from ros2_tire_ride.model.parameters import load_parameter_file
    try:
        values = load_parameter_file(str(params))
    except Exception as exc:           # ParameterError, YAML errors: a message, not a traceback
        print(f'error: --params {a.params}: {exc}', file=sys.stderr)
        return 2
    publish_rate = float(values['model.publish_rate'])

    # loopback; a ROS_DOMAIN_ID already set is kept (as the launcher and bench_bag do), else one no other run
    # on this machine holds
    os.environ.update(claimed_environment())
    if a.sim:
        return run_sim(a, params, values)
    bindir = Path(sys.executable).parent
    logdir = Path(a.logdir) if a.logdir else Path(tempfile.mkdtemp(prefix='bench_pipeline_'))
    logdir.mkdir(parents=True, exist_ok=True)
    ros_args = ['--ros-args', '--params-file', str(params), '-p', f'road.sample_rate:={float(a.rate)!r}']

    import rclpy

    from ros2_tire_ride.nodes.common import FORCE_TOPIC, ROAD_TOPIC, STATE_TOPIC

    print(f'# bench_pipeline: {a.seconds:g} s window after {a.warmup:g} s warm-up, road {a.rate:g} Hz, '
          f'ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]}, logs in {logdir}')
    print('# load average before start (1, 5, 15 min): ' + ', '.join(f'{x:.2f}' for x in os.getloadavg()))
    children = Children(logdir)
    probe = None
    rclpy.init(args=[])
    try:
        probe = make_probe()

        def spin_for(seconds, until=None):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                probe.spin_once(0.05)
                if until is not None and until():
                    return True
                dead = children.dead()
                if dead:
                    raise RuntimeError(f'child exited early: {dead}\n' +
                                       '\n'.join(f'--- {n}\n{children.tail(n)}' for n in dead))
            return until is None

        hybrid_argv = [str(bindir / 'hybrid_model_node')]
        if a.profile_hybrid:
            hybrid_argv = [sys.executable, '-m', 'cProfile', '-o', str(Path(a.profile_hybrid).resolve()),
                           '-m', 'ros2_tire_ride.nodes.hybrid_model']
        children.start('hybrid_model_node', hybrid_argv + ros_args, a.rt_priority)
        if not a.no_spectral:
            children.start('spectral_analysis_node', [str(bindir / 'spectral_analysis_node')] + ros_args)
        # the counts include the probe's own subscriptions
        ready = spin_for(30.0, lambda: probe.count_subscribers(ROAD_TOPIC) >= 2 and
                         probe.count_publishers(STATE_TOPIC) >= 1 and probe.count_publishers(FORCE_TOPIC) >= 1
                         and (a.no_spectral or probe.count_subscribers(STATE_TOPIC) >= 2))
        if not ready:
            raise RuntimeError('the hybrid (and spectral) node did not come up within 30 s')
        spin_for(1.0)                                        # let the reliable endpoints match
        t_start = time.time()
        road_argv = [str(bindir / 'road_profile_publisher')] + ros_args
        if a.publisher_tick:
            road_argv += ['-p', f'publish_period:={float(a.publisher_tick)!r}']
        children.start('road_profile_publisher', road_argv, a.rt_priority)
        spin_for(30.0, lambda: probe.count_publishers(ROAD_TOPIC) >= 1)
        t_disc = time.time()
        if not spin_for(30.0, lambda: len(probe.road) > 0):
            raise RuntimeError('no road sample within 30 s of starting the publisher')
        print(f'# road publisher started; seen by the probe {t_disc - t_start:.2f} s later, '
              f'first sample {time.time() - t_start:.2f} s later')
        spin_for(a.warmup)
        # ---- measurement window
        pids = {n: p.pid for n, p in children.procs.items()}
        cpu0 = {n: cpu_seconds(pid) for n, pid in pids.items()}
        cpu0['probe (this process)'] = cpu_seconds(os.getpid())
        mb0 = machine_busy()
        th0 = thread_cpu(pids['hybrid_model_node'])
        w0, t_lo = time.monotonic(), time.time()
        spin_for(a.seconds)
        w1, t_hi = time.monotonic(), time.time()
        cpu1 = {n: cpu_seconds(pid) for n, pid in pids.items()}
        cpu1['probe (this process)'] = cpu_seconds(os.getpid())
        mb1 = machine_busy()
        th1 = thread_cpu(pids['hybrid_model_node'])
        # ---- stop the road, drain, read the hybrid node's final counters
        children.interrupt('road_profile_publisher')       # keep spinning the probe while it exits
        n_road = len(probe.road)
        quiet_since = time.monotonic()
        final = None
        end = time.monotonic() + 15.0
        while time.monotonic() < end:
            probe.spin_once(0.05)
            if len(probe.road) != n_road:
                n_road, quiet_since = len(probe.road), time.monotonic()
            recent = [d for t, d in probe.diag if t > time.time() - 3.0]
            if time.monotonic() - quiet_since > 0.5 and len(recent) >= 2 and \
                    recent[-1]['samples'] == recent[-2]['samples'] and \
                    recent[-1]['outputs'] == recent[-2]['outputs']:
                final = recent[-1]
                break
        if final is None and probe.diag:
            final = probe.diag[-1][1]
        children.stop_all()
        if a.profile_hybrid:
            print(f'# cProfile stats of hybrid_model_node: {a.profile_hybrid}')
    except (RuntimeError, PermissionError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    finally:
        children.stop_all()
        if probe is not None:
            probe.destroy_node()
        rclpy.try_shutdown()

    # ---- report
    wall = w1 - w0
    print(f'\nCPU over the {wall:.1f} s window (% of one core; 2 cores = 200 %):')
    for n in cpu1:
        print(f'  {n:28s} {100 * (cpu1[n] - cpu0[n]) / wall:6.1f} %')
    busy = 100 * (mb1[0] - mb0[0]) / max(mb1[1] - mb0[1], 1) * (os.cpu_count() or 1)
    ours = sum(100 * (cpu1[n] - cpu0[n]) / wall for n in cpu1)
    print(f'  {"whole machine":28s} {busy:6.1f} %  (of {100 * (os.cpu_count() or 1)} %; '
          f'{max(busy - ours, 0.0):.1f} % not from this benchmark: other load disturbs the latency tail)')
    hyb_cpu = 100 * (cpu1['hybrid_model_node'] - cpu0['hybrid_model_node']) / wall
    by_thread = sorted(((100 * (v - th0.get(k, 0.0)) / wall, k) for k, v in th1.items()), reverse=True)
    print('  hybrid_model_node by thread: ' + ', '.join(
        f'{name}{" (main)" if tid == pids["hybrid_model_node"] else ""} {share:.1f} %'
        for share, (tid, name) in by_thread if share >= 0.1))

    from ros2_tire_ride.model.decimation import design
    delay = design(float(values['model.integration_rate']),
                   int(round(values['model.integration_rate'] / publish_rate))).delay_s
    lat = latency_rows(probe, t_lo, t_hi, delay)
    if a.dump:
        import numpy as np
        road = np.array([(r[0], r[1], r[2]) + _road_fields(r[3]) for r in probe.road])  # noqa: F841
        np.savez(a.dump, road=road, force=np.array(probe.force), state=np.array(probe.state),
                 window=np.array([t_lo, t_hi]),
                 columns_road='probe_ns src_ns rcv_ns first_stamp period sequence samples speed',
                 columns_force='probe_ns src_ns rcv_ns stamp')
        print(f'# raw records saved to {a.dump}')
    print('\nlatency, force messages stamped in the window (ms):')
    print(f'  {"definition":40s} {"n":>6s} {"p50":>7s} {"p90":>7s} {"p99":>7s} {"max":>7s}')
    for name, v in lat.items():
        v = v * 1e3
        print(f'  {name:40s} {len(v):6d} {pct(v, 50):7.3f} {pct(v, 90):7.3f} {pct(v, 99):7.3f} '
              f'{(v.max() if len(v) else float("nan")):7.3f}')
    p99 = pct(lat.get('probe(force) - probe(road)', []), 99) * 1e3
    p99_node = pct(lat.get('pub(force) - pub(road)', []), 99) * 1e3
    p99_stamp = pct(lat.get('pub(force) - dependency stamp', []), 99) * 1e3

    lines, lossless = loss_report(probe, final)
    print('\nlosses over the whole run:')
    for line in lines:
        print('  ' + line)

    print('\ngoals (issue 4; lossless is meant over 10 minutes, this run covered '
          f'{a.warmup + a.seconds:g} s of road):')
    print(f'  lossless: {"met" if lossless else "MISSED"}')
    g = GOAL_P99_S * 1e3
    for label, v in (('probe(force) - probe(road)', p99), ('pub(force) - pub(road)', p99_node),
                     ('pub(force) - dependency stamp', p99_stamp)):
        print(f'  p99 latency < {g:g} ms, {label + ":":27s} {v:.3f} ms -> {"met" if v < g else "MISSED"}')
    print(f'  hybrid node < {GOAL_HYBRID_CPU:g} % of one core: {hyb_cpu:.1f} % -> '
          f'{"met" if hyb_cpu < GOAL_HYBRID_CPU else "MISSED"}')
    print('# load average after (1, 5, 15 min): ' + ', '.join(f'{x:.2f}' for x in os.getloadavg()))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
