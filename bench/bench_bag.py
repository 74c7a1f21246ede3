"""Benchmark of the bag tools (not a test): recording throughput and ``bag simulate`` speed.

Recording: one publisher process sends every suite topic (road/profile
blocks of 5 samples, ride/state blocks of 10 knots, ride/contact_force,
ride/body_acceleration, ride/statistics, ride/spectrum with 4097-bin spectra)
at ``--rate`` Hz each (200: the suite's block rate at 1 kHz road) for
``--seconds`` wall seconds; ``ride_bag record`` (a separate process) records them.  The
publisher reports how many messages it sent per topic; the bag is read back
and counted: messages lost = sent - in the bag (must be 0).  Figures: the
recorder's message and byte rates, its CPU time, the bag's write rate.

Simulate: ``tire-ride bag simulate`` over a synthesized road bag of
``--sim-seconds`` at the road rate of config/ride.yaml, in the road
publisher's blocks of 5 ms; speed as a multiple of real time (the simulation
loop alone, and the whole command including start-up) against issue 10's
goal of 200x.

    .venv/bin/python -m bench.bench_bag                  # 180 s recording, 60 s simulated
    .venv/bin/python -m bench.bench_bag --seconds 30     # a short run
    .venv/bin/python -m bench.bench_bag --storage sqlite3 --no-spectrum

Every process runs with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and its own
ROS_DOMAIN_ID (one no other run on the machine holds, ros2_tire_ride.domains).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ros2_tire_ride.domains import claimed_environment

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable

PUBLISHER = r'''
import json, math, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from geometry_msgs.msg import AccelStamped, WrenchStamped
from ros2_tire_ride_msgs.msg import RideState, RideStatistics, RoadProfile, Spectrum
rate, seconds, spectrum, need = float(sys.argv[1]), float(sys.argv[2]), sys.argv[3] == '1', int(sys.argv[4])
rclpy.init()
node = rclpy.create_node('bench_bag_publisher')
qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
topics = {'road/profile': RoadProfile, 'ride/contact_force': WrenchStamped, 'ride/body_acceleration': AccelStamped,
          'ride/state': RideState, 'ride/statistics': RideStatistics}
if spectrum:
    topics['ride/spectrum'] = Spectrum
pubs = {t: node.create_publisher(c, t, qos) for t, c in topics.items()}
t_end = time.monotonic() + 30
while any(p.get_subscription_count() < need for p in pubs.values()) and time.monotonic() < t_end:
    time.sleep(0.02)
time.sleep(0.3)
msgs = {t: c() for t, c in topics.items()}
msgs['road/profile'].sample_period = 1e-3
for f in ('distance', 'elevation', 'elevation_rate'):
    setattr(msgs['road/profile'], f, [0.001 * i for i in range(5)])
msgs['ride/state'].sample_period = 5e-4
for f in ('road_elevation', 'z_s', 'z_s_rate', 'hub_height', 'tire_deflection', 'x_u', 't_z', 't_x', 'a_s'):
    setattr(msgs['ride/state'], f, [0.001 * i for i in range(10)])
msgs['ride/statistics'].signal_names = ['T_z', 'T_x', 'Z_u', 'X_u', 'Z_s', 'a_s']
msgs['ride/statistics'].units = ['N', 'N', 'm', 'm', 'm', 'm/s^2']
msgs['ride/statistics'].mean_squares = [1.0] * 6
msgs['ride/statistics'].rms = [1.0] * 6
msgs['ride/statistics'].predicted_mean_squares = [1.0] * 6
if spectrum:
    msgs['ride/spectrum'].frequency = [0.25 * i for i in range(4097)]
    msgs['ride/spectrum'].psd = [1e-3] * 4097
sent = {t: 0 for t in topics}
print('START', flush=True)
t0 = time.monotonic()
k = 0
while True:
    due = t0 + k / rate
    if due - t0 >= seconds:
        break
    time.sleep(max(0.0, due - time.monotonic()))
    ns = 1_000_000_000 + int(k * 1e9 / rate)
    for t, m in msgs.items():
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        pubs[t].publish(m)
        sent[t] += 1
    k += 1
wall = time.monotonic() - t0
for p in pubs.values():
    p.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
print('SENT ' + json.dumps({'sent': sent, 'wall': wall}), flush=True)
node.destroy_node()
rclpy.try_shutdown()
'''


def ros_env():
    env = claimed_environment()
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _stop(proc, sig=signal.SIGINT, timeout=20.0):
    if proc.poll() is None:
        os.killpg(proc.pid, sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _cpu_seconds(pid) -> float:
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return float('nan')


def _peak_rss_mb(pid) -> float:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmHWM:'):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float('nan')


def bench_record(seconds: float, rate: float, storage: str, spectrum: bool, workdir: Path) -> dict:
    from ros2_tire_ride.bag.reader import BagReader
    env = ros_env()
    bag = workdir / f'record_{storage}'
    rec_log = open(workdir / 'recorder.log', 'w')
    topics = ['road/profile', 'ride/contact_force', 'ride/body_acceleration', 'ride/state', 'ride/statistics']
    if spectrum:
        topics.append('ride/spectrum')
    rec = subprocess.Popen([PY, '-m', 'ros2_tire_ride.bag.cli', 'record', '-o', str(bag), '-s', storage, *topics],
                           env=env, stdout=rec_log, stderr=subprocess.STDOUT, start_new_session=True, cwd=ROOT)
    pub = None
    try:
        t_wait = time.monotonic() + 30
        while 'recording to' not in (workdir / 'recorder.log').read_text():
            if rec.poll() is not None or time.monotonic() > t_wait:
                raise RuntimeError('recorder did not start:\n' + (workdir / 'recorder.log').read_text())
            time.sleep(0.05)
        pub = subprocess.Popen([PY, '-c', PUBLISHER, str(rate), str(seconds), '1' if spectrum else '0', '1'],
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               start_new_session=True)
        out_lines = []
        cpu0 = None
        t_start = None
        for line in pub.stdout:
            out_lines.append(line)
            if line.startswith('START'):
                cpu0, t_start = _cpu_seconds(rec.pid), time.monotonic()
            if line.startswith('SENT'):
                break
        pub.wait(60)
        cpu1, t_stop = _cpu_seconds(rec.pid), time.monotonic()
        sent_line = next((x for x in out_lines if x.startswith('SENT')), None)
        if sent_line is None:
            raise RuntimeError('publisher failed:\n' + ''.join(out_lines))
        report = json.loads(sent_line[5:])
        time.sleep(0.5)
        rss = _peak_rss_mb(rec.pid)
        _stop(rec)
    finally:
        if pub is not None:
            _stop(pub, signal.SIGKILL)
        _stop(rec)
        rec_log.close()
    with BagReader(bag) as b:
        counts = {t.name.lstrip('/'): t.count for t in b.topics()}
        t_read = time.perf_counter()
        n_read = sum(1 for _ in b.messages())
        t_read = time.perf_counter() - t_read
        size = sum(f.stat().st_size for f in b.files)
    sent = report['sent']
    lost = {t: sent[t] - counts.get(t, 0) for t in sent}
    total = sum(sent.values())
    wall = report['wall']
    return {'storage': storage, 'rate_per_topic_hz': rate, 'topics': len(sent), 'seconds': wall,
            'sent': total, 'in_bag': sum(counts.get(t, 0) for t in sent), 'lost': lost,
            'lost_total': sum(lost.values()), 'msg_per_s': total / wall, 'bag_bytes': size,
            'write_mb_per_s': size / wall / 1e6, 'recorder_cpu_s': cpu1 - cpu0,
            'recorder_cpu_fraction': (cpu1 - cpu0) / (t_stop - t_start), 'read_back_msg_per_s': n_read / t_read,
            'recorder_peak_rss_mb': rss}


def _integrate_only(road_bag, values) -> float:
    """Wall s of the baseline: the same road's samples through a RideIntegrator alone, in bag simulate's
    batches (model built, bag read and no output written outside the timing)."""
    import numpy as np

    from ros2_tire_ride.bag.reader import BagReader
    from ros2_tire_ride.bag.simulate import BATCH_SAMPLES
    from ros2_tire_ride.model.hybrid import HybridModel
    from ros2_tire_ride.model.integrator import RideIntegrator
    with BagReader(road_bag) as bag:
        msgs = [m for _, m in bag.read('/road/profile')]
    z = np.concatenate([m.elevation for m in msgs])
    zd = np.concatenate([m.elevation_rate for m in msgs])
    t_ns = np.concatenate([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                           + np.round(np.arange(len(m.elevation)) * m.sample_period * 1e9).astype(np.int64)
                           for m in msgs])
    speed, period = float(msgs[0].speed), float(msgs[0].sample_period)
    integ = RideIntegrator(HybridModel.from_values(values, speed), values['model.integration_rate'],
                           values['model.publish_rate'], values['model.max_gap'])
    t0 = time.perf_counter()
    for i in range(0, z.size, BATCH_SAMPLES):
        integ.push(t_ns[i:i + BATCH_SAMPLES], z[i:i + BATCH_SAMPLES], zd[i:i + BATCH_SAMPLES], speed,
                   period=period, sequence=i)
    return time.perf_counter() - t0


def bench_simulate(sim_seconds: float, workdir: Path, long_factor: int = 4, repeat: int = 3) -> dict:
    """``bag simulate`` over a road of ``sim_seconds`` and one ``long_factor`` times longer, in this process.

    The first call is what the command does after its imports (the model's build, the decimation filter's
    design and the bags' set-up included); the others, best of ``repeat``, are the same calls once this
    process has run one.  The two lengths separate the cost per simulated second (the throughput on a long
    road, the goal's measure) from the cost per run; the whole command adds Python's start-up and imports.
    """
    sys.path.insert(0, str(ROOT / 'test'))
    from ros2_tire_ride.bag.simulate import simulate_bag
    from ros2_tire_ride.model.parameters import load_parameter_file

    from bag_support import write_road_bag  # the road publisher's road, in its 5 ms blocks

    values = load_parameter_file(ROOT / 'config' / 'ride.yaml')
    road_bag = write_road_bag(workdir / 'road', seconds=sim_seconds, values=values)
    first = simulate_bag(road_bag, values, workdir / 'sim_first')
    short = min((simulate_bag(road_bag, values, workdir / f'sim_short_{i}') for i in range(repeat)),
                key=lambda r: r.wall_s)
    long_bag = write_road_bag(workdir / 'road_long', seconds=long_factor * sim_seconds, values=values)
    long = min((simulate_bag(long_bag, values, workdir / f'sim_long_{i}') for i in range(repeat)),
               key=lambda r: r.wall_s)
    per_s = (long.wall_s - short.wall_s) / (long.simulated_s - short.simulated_s)      # wall s per simulated s
    floor = min(_integrate_only(long_bag, values) for _ in range(repeat))
    t0 = time.perf_counter()
    cmd = subprocess.run([str(Path(PY).parent / 'tire-ride'), 'bag', 'simulate', str(road_bag), '--params',
                          str(ROOT / 'config' / 'ride.yaml'), '--out', str(workdir / 'sim_out_cli')],
                         capture_output=True, text=True)
    t_cmd = time.perf_counter() - t0
    if cmd.returncode:
        raise RuntimeError(cmd.stderr)
    return {'simulated_s': first.simulated_s, 'road_samples': first.samples, 'blocks': first.blocks,
            'outputs': first.outputs, 'loop_wall_s': first.wall_s, 'real_time_factor_loop': first.real_time_factor,
            'again_wall_s': short.wall_s, 'real_time_factor_again': short.real_time_factor,
            'long_simulated_s': long.simulated_s, 'long_wall_s': long.wall_s,
            'real_time_factor_long': long.real_time_factor, 'wall_s_per_simulated_s': per_s,
            'real_time_factor_throughput': 1.0 / per_s if per_s > 0 else math.inf,
            'per_run_s': short.wall_s - per_s * short.simulated_s, 'integrator_only_wall_s': floor,
            'long_over_integrator_only': long.wall_s / floor,
            'command_wall_s': t_cmd, 'real_time_factor_command': first.simulated_s / t_cmd}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=180.0, help='recording time, wall s')
    ap.add_argument('--rate', type=float, default=200.0, help='messages per second on each topic')
    ap.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    ap.add_argument('--no-spectrum', action='store_true', help='leave out ride/spectrum (8 kB messages)')
    ap.add_argument('--sim-seconds', type=float, default=60.0, help='simulated seconds for bag simulate')
    ap.add_argument('--skip-record', action='store_true')
    ap.add_argument('--skip-simulate', action='store_true')
    ap.add_argument('--json', action='store_true')
    args = ap.parse_args(argv)
    out = {}
    with tempfile.TemporaryDirectory(prefix='bench_bag_') as tmp:
        tmp = Path(tmp)
        if not args.skip_record:
            r = out['record'] = bench_record(args.seconds, args.rate, args.storage, not args.no_spectrum, tmp)
            if not args.json:
                print(f"record ({r['storage']}): {r['topics']} topics x {r['rate_per_topic_hz']:g} Hz for "
                      f"{r['seconds']:.1f} s: {r['sent']} sent, {r['in_bag']} in the bag, lost {r['lost_total']} "
                      f"{r['lost']}")
                print(f"  {r['msg_per_s']:.0f} msg/s, bag {r['bag_bytes'] / 1e6:.1f} MB written at "
                      f"{r['write_mb_per_s']:.2f} MB/s; recorder CPU {r['recorder_cpu_fraction'] * 100:.0f} % of "
                      f"one core, peak RSS {r['recorder_peak_rss_mb']:.0f} MB; read back at "
                      f"{r['read_back_msg_per_s']:.0f} msg/s")
        if not args.skip_simulate:
            s = out['simulate'] = bench_simulate(args.sim_seconds, tmp)
            if not args.json:
                print(f"simulate: {s['simulated_s']:.1f} s simulated ({s['road_samples']} road samples, "
                      f"{s['blocks']} ride/state blocks, {s['outputs']} force and acceleration samples)")
                print(f"  first call in the process {s['loop_wall_s']:.3f} s = {s['real_time_factor_loop']:.1f}x "
                      f"real time; again (best of 3) {s['again_wall_s']:.3f} s = {s['real_time_factor_again']:.1f}x; "
                      f"{s['long_simulated_s']:.0f}-s road (best of 3) {s['long_wall_s']:.3f} s = "
                      f"{s['real_time_factor_long']:.1f}x")
                print(f"  throughput {s['wall_s_per_simulated_s'] * 1e3:.2f} ms per simulated s = "
                      f"{s['real_time_factor_throughput']:.0f}x real time, plus {s['per_run_s']:.3f} s per run; "
                      f"whole command {s['command_wall_s']:.2f} s = {s['real_time_factor_command']:.1f}x "
                      f"(Python's start-up and imports included)")
                print(f"  baseline of this run: the integrator alone over the {s['long_simulated_s']:.0f}-s road "
                      f"{s['integrator_only_wall_s']:.3f} s; bag simulate takes {s['long_over_integrator_only']:.2f}x "
                      f"that (reading, the outputs' encoding and writing, the sensors)")
                for what, key in (('throughput (long roads)', 'real_time_factor_throughput'),
                                  (f"first call, {s['simulated_s']:.0f}-s road", 'real_time_factor_loop')):
                    print(f"  goal (issue 10) >= 200x real time, {what}: {s[key]:.1f}x -> "
                          f"{'met' if s[key] >= 200 else 'MISSED'}")
    if args.json:
        print(json.dumps(out))
    lost = out.get('record', {}).get('lost_total', 0)
    return 1 if lost else 0


if __name__ == '__main__':
    raise SystemExit(main())
