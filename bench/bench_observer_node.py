"""ride_observer_node's CPU in the running suite against its filter alone (issue 15: at most 10 % of a core).

    python -m bench.bench_observer_node [--duration S] [--params FILE]

Not a test.  Runs ``tire-ride demo --duration S`` (the four nodes in lockstep,
the demo taking the estimates, so the node publishes them) and samples the
observer process's CPU time (/proc/<pid>/stat, all its threads) beside the
simulated clock (``/clock``, subscribed here): the share of one core per
simulated second over the second half of the drive (the first seconds are
the filter's time-varying start, the bias prior settling).  Baseline of the
same run: the same filter (:class:`~ros2_tire_ride.model.estimator.ObserverStream`,
the node's own logic) fed the same number of body-IMU readings in this
process, no DDS: what the node adds around the filter is the ratio.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from .bench_pipeline import cpu_seconds

ROOT = Path(__file__).resolve().parent.parent


def child_pid(parent: int, name: str) -> int | None:
    """The pid of ``parent``'s child whose command line holds ``name``."""
    for d in Path('/proc').iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / 'stat').read_text()
            ppid = int(stat[stat.rfind(')') + 2:].split()[1])
            if ppid == parent and name in (d / 'cmdline').read_bytes().decode(errors='replace'):
                return int(d.name)
        except (OSError, ValueError):
            continue
    return None


def node_share(duration: float, params: str) -> tuple:
    """(CPU s, simulated s, demo stdout) of ride_observer_node over the second half of a demo run."""
    import rclpy
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    demo = subprocess.Popen([str(Path(sys.executable).parent / 'tire-ride'), 'demo', '--duration', str(duration),
                             '--params', params], stdout=subprocess.PIPE, text=True)
    rclpy.init()
    node = Node('bench_observer_node_clock')
    now = [0.0]
    node.create_subscription(Clock, '/clock', lambda m: now.__setitem__(0, m.clock.sec + m.clock.nanosec * 1e-9), 10)
    pid, samples = None, []
    try:
        while demo.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.1)
            if pid is None:
                pid = child_pid(demo.pid, 'ride_observer_node')
                continue
            try:
                samples.append((now[0], cpu_seconds(pid)))
            except OSError:
                break
    finally:
        out = demo.communicate()[0]
        node.destroy_node()
        rclpy.try_shutdown()
    if demo.returncode != 0:
        raise SystemExit(f'tire-ride demo exited with {demo.returncode}:\n{out}')
    half, end = 1.0 + duration / 2, 1.0 + duration - 0.5
    a = next(s for s in samples if s[0] >= half)
    b = next(s for s in samples if s[0] >= end)
    return b[1] - a[1], b[0] - a[0], out


def filter_share(values: dict, seconds: float) -> float:
    """CPU s per simulated s of ObserverStream on body-IMU readings (the node's logic without rclpy)."""
    from ros2_tire_ride.model.estimator import ObserverStream
    from ros2_tire_ride.model.sensors import noise_from_values, simulate_ride
    speed = float(values['speed'])
    sim = simulate_ride(values, speed, seconds + 5.0, sensors=('body',), noise=noise_from_values(values), seed=1)
    y = sim.measurements.values[:, 0]
    P = int(round(1e9 / float(values['sensors.rate'])))
    st = ObserverStream(values, hold_for_design=True, auto_build=True)
    st.push_speed(0, speed)
    st.push_reading('body', 0, float(y[0]))                   # the design is built here, outside the timing
    W = int(5.0 * float(values['sensors.rate']))              # warm-up: the time-varying start, as above
    for k in range(1, W):
        st.push_reading('body', k * P, float(y[k]))
    c0 = time.process_time()
    for k in range(W, y.size):
        st.push_reading('body', k * P, float(y[k]))
    return (time.process_time() - c0) / ((y.size - W) / float(values['sensors.rate']))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m bench.bench_observer_node', description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=120.0, help='simulated s of the demo (default: %(default)s)')
    ap.add_argument('--params', default=str(ROOT / 'config' / 'ride.yaml'))
    a = ap.parse_args(argv)
    from ros2_tire_ride.domains import claimed_environment
    os.environ.update(claimed_environment())        # loopback, a domain id no other run here holds
    from ros2_tire_ride.model.parameters import load_parameter_file
    values = load_parameter_file(a.params)
    print(f'# bench_observer_node: tire-ride demo --duration {a.duration:g}, '
          f'ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]}; load average (1, 5, 15 min): '
          + ', '.join(f'{x:.2f}' for x in os.getloadavg()))
    cpu, sim, out = node_share(a.duration, a.params)
    wall = [ln for ln in out.splitlines() if 'simulated in' in ln]
    base = filter_share(values, a.duration / 2)
    node = cpu / sim
    print(f'ride_observer_node: {cpu:.2f} CPU s over {sim:.1f} simulated s (the second half): '
          f'{100 * node:.1f} % of one core per simulated second')
    print(f'baseline, same run: ObserverStream alone on {a.duration / 2:g} s of body-IMU readings: '
          f'{100 * base:.2f} % of one core; the node costs {node / base:.1f}x the filter')
    if wall:
        print(f'demo: {wall[0].split(";")[0]}')
    print(f'goal: the observer node at most 10 % of one core at {float(values["sensors.rate"]):g} Hz: '
          f'{100 * node:.1f} % -> {"met" if node <= 0.10 else "MISSED"}')
    print('# load average after: ' + ', '.join(f'{x:.2f}' for x in os.getloadavg()))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
