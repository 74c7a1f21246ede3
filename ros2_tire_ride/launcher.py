"""The node demo (README's main job): three processes over DDS, measured vs predicted mean squares.

A small Python launcher, since ``ros2 launch`` is not available from PyPI
(``launch/ride.launch.py`` starts the same executables with the same
parameter file on a real ROS 2 install).  It starts road_profile_publisher
(driving ``/clock`` at ``clock_rate`` x real time), hybrid_model_node and
spectral_analysis_node with ``--ros-args --params-file config/ride.yaml``,
``use_sim_time`` for the latter two, drives ``duration`` simulated seconds,
listens to ``ride/statistics`` and prints each signal's measured mean square
beside the prediction and their ratio.

DDS stays on loopback: the launcher sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
and, unless one is set, a random ``ROS_DOMAIN_ID`` for itself and its children.
"""
from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

EXECUTABLES = ('road_profile_publisher', 'hybrid_model_node', 'spectral_analysis_node')


def ros_environment(env=None) -> dict:
    """Environment for ROS processes here: loopback-only discovery, an own domain id."""
    env = dict(os.environ if env is None else env)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 101)))
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


def executable(name: str) -> str:
    """Path of a console script of this package (the venv's bin, else PATH)."""
    cand = Path(sys.executable).parent / name
    return str(cand) if cand.exists() else name


def node_commands(params_file, clock_rate: float, extra: dict | None = None) -> dict:
    """Command lines of the three nodes (name -> argv)."""
    extra = extra or {}
    base = ['--ros-args', '--params-file', str(params_file)]
    cmds = {
        'road_profile_publisher': [executable('road_profile_publisher'), *base,
                                   '-p', 'publish_clock:=true', '-p', f'clock_rate:={clock_rate}'],
        'hybrid_model_node': [executable('hybrid_model_node'), *base, '-p', 'use_sim_time:=true'],
        'spectral_analysis_node': [executable('spectral_analysis_node'), *base, '-p', 'use_sim_time:=true'],
    }
    for name, overrides in extra.items():
        for k, v in overrides.items():
            cmds[name] += ['-p', f'{k}:={v}']
    return cmds


class Suite:
    """The three nodes as child processes (own process group each); a context manager."""

    def __init__(self, params_file, clock_rate=3.0, extra=None, env=None, log_dir=None,
                 graph_node=None, wait_for=(('road/profile', 1), ('ride/state', 1)), timeout=60.0):
        n_road = dict(wait_for).get('road/profile', 0)
        extra = {**(extra or {})}
        extra['road_profile_publisher'] = {'wait_for_subscribers': n_road, **extra.get('road_profile_publisher', {})}
        self.cmds = node_commands(params_file, clock_rate, extra)
        self.graph_node, self.wait_for, self.timeout = graph_node, tuple(wait_for), timeout
        self.env = ros_environment(env)
        self.log_dir = Path(log_dir) if log_dir else None
        self.procs: dict[str, subprocess.Popen] = {}

    def __enter__(self):
        os.environ.update({k: self.env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID')})
        for name in ('hybrid_model_node', 'spectral_analysis_node', 'road_profile_publisher'):
            if name == 'road_profile_publisher' and self.graph_node is not None:
                self._wait_for_subscribers()     # the clock starts only when everyone listens
            out = open(self.log_dir / f'{name}.log', 'w') if self.log_dir else subprocess.DEVNULL
            self.procs[name] = subprocess.Popen(self.cmds[name], env=self.env, stdout=out,
                                                stderr=subprocess.STDOUT, start_new_session=True)
        return self

    def _wait_for_subscribers(self):
        deadline = time.monotonic() + self.timeout
        node = self.graph_node
        ns = node.get_namespace().rstrip('/')
        while time.monotonic() < deadline:
            if all(node.count_subscribers(f'{ns}/{topic}') >= n for topic, n in self.wait_for):
                # our graph view has the subscriptions; give the publishers' side of the
                # discovery the same chance before the clock starts
                time.sleep(1.0)
                return
            if not all(self.alive().values()):
                raise RuntimeError(f'a node exited during start-up: {self.alive()}')
            time.sleep(0.05)
        raise RuntimeError(f'nodes not subscribed after {self.timeout:g} s: {self.wait_for}')

    def alive(self) -> dict:
        return {n: p.poll() is None for n, p in self.procs.items()}

    def __exit__(self, *exc):
        self.stop()

    def stop(self, timeout=5.0):
        for p in self.procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        deadline = time.monotonic() + timeout
        for p in self.procs.values():
            try:
                p.wait(max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        return {n: p.returncode for n, p in self.procs.items()}


def run_demo(params_file, duration=60.0, clock_rate=3.0, speed_change=None) -> int:
    """Run the suite for ``duration`` simulated seconds and print measured vs predicted."""
    from .model.parameters import load_parameter_file
    values = load_parameter_file(params_file)       # fail early, with the parameter's name
    env = ros_environment()
    os.environ.update({k: env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID')})
    import rclpy
    from rclpy.node import Node
    from ros2_tire_ride_msgs.msg import RideStatistics

    from .nodes.common import REPORT_QOS, STATS_TOPIC, make_executor
    print(f'ros2_tire_ride demo: 3 nodes, {duration:g} s simulated at {clock_rate:g}x, '
          f'speed {values["speed"]:g} m/s, road {values["road.model"]}, ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]} (loopback only)')
    rclpy.init(args=['--ros-args', '-p', 'use_sim_time:=true'])
    node = Node('ride_demo')
    last = {}
    node.create_subscription(RideStatistics, STATS_TOPIC, lambda m: last.__setitem__('stats', m), REPORT_QOS)
    ex = make_executor()
    ex.add_node(node)
    t_wall0 = time.monotonic()
    with Suite(params_file, clock_rate, env=env, graph_node=node) as suite:
        changed = False
        while True:
            ex.spin_once(timeout_sec=0.1)
            now = node.get_clock().now().nanoseconds * 1e-9
            alive = suite.alive()
            if not all(alive.values()):
                print(f'error: a node exited early: {alive}', file=sys.stderr)
                return 1
            if time.monotonic() - t_wall0 > 30 + 3 * duration / clock_rate:
                print('error: the simulated clock did not advance in time', file=sys.stderr)
                return 1
            if speed_change is not None and not changed and now > 1.0 + duration / 2:
                _set_speed(node, speed_change)
                changed = True
            if now >= 1.0 + duration and 'stats' in last and \
                    stamp_sec(last['stats'].header.stamp) >= 1.0 + duration - 1.5:
                break
    stats = last['stats']
    wall = time.monotonic() - t_wall0
    print(f'{now - 1.0:.1f} s simulated in {wall:.1f} s wall ({(now - 1.0) / wall:.1f}x real time); '
          f'window {stats.window_length:g} s, {stats.sample_count} samples, band '
          f'{stats.band_min_hz:.3g}-{stats.band_max_hz:.3g} Hz at {stats.speed:g} m/s')
    print(f'{"signal":8s} {"measured E(y^2)":>16s} {"predicted":>14s} {"ratio":>8s}  unit')
    for name, unit, ms, pr in zip(stats.signal_names, stats.units, stats.mean_squares,
                                  stats.predicted_mean_squares):
        unit2 = f'({unit})^2' if '/' in unit else f'{unit}^2'
        print(f'{name:8s} {ms:16.5g} {pr:14.5g} {ms / pr if pr else float("nan"):8.3f}  {unit2}')
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def stamp_sec(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def _set_speed(node, speed: float):
    """Set the road publisher's speed parameter (the other nodes follow the messages)."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(node, 'road_profile_publisher')
    client.wait_for_services(timeout_sec=5.0)
    client.set_parameters([Parameter('speed', value=float(speed))])
    print(f'speed set to {speed:g} m/s')
