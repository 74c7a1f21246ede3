"""Helpers of the bag tests (no tests here): processes, bag construction, comparison.

Every process started here inherits ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
and the session's ROS_DOMAIN_ID from conftest.py, runs in its own process
group and is killed in ``stop`` (SIGKILL after a timeout).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from support import kill_with_stacks

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config' / 'ride.yaml'
BIN = Path(sys.executable).parent
PY = sys.executable


def ride_bag_cmd(*args) -> list[str]:
    """``ride_bag ARGS`` (the console script once installed; the module until then)."""
    exe = BIN / 'ride_bag'
    return [str(exe), *args] if exe.exists() else [PY, '-m', 'ros2_tire_ride.bag.cli', *args]


def run_cli(*args, tire_ride=False, timeout=60):
    """Run ``ride_bag ARGS`` (or ``tire-ride bag ARGS``); returns CompletedProcess (text)."""
    cmd = [str(BIN / 'tire-ride'), 'bag', *args] if tire_ride else ride_bag_cmd(*args)
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def run_main(*args, tire_ride=False):
    """``ride_bag ARGS`` / ``tire-ride bag ARGS`` in this process: (exit code, stdout, stderr).

    The same entry points as the console scripts; an exception escaping them
    (what would be a traceback) fails the test.
    """
    import contextlib
    import io
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        if tire_ride:
            from ros2_tire_ride.cli import main
            rc = main(['bag', *args])
        else:
            from ros2_tire_ride.bag.cli import ride_bag_main
            rc = ride_bag_main(list(args))
    return subprocess.CompletedProcess(args, rc, out.getvalue(), err.getvalue())


class Proc:
    """A child process in its own process group, output to a log file."""

    def __init__(self, cmd, log_path, env=None):
        self.cmd = [str(c) for c in cmd]
        self.log_path = Path(log_path)
        self.log = open(self.log_path, 'w')
        e = dict(os.environ if env is None else env)
        e['PYTHONUNBUFFERED'] = '1'
        self.proc = subprocess.Popen(self.cmd, stdout=self.log, stderr=subprocess.STDOUT, env=e,
                                     start_new_session=True, cwd=ROOT)

    def output(self) -> str:
        if not self.log.closed:
            self.log.flush()
        return self.log_path.read_text()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait_for(self, text: str, timeout: float = 30.0) -> bool:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if text in self.output():
                return True
            if not self.alive():
                return text in self.output()
            time.sleep(0.02)
        return False

    def send(self, sig):
        if self.alive():
            os.killpg(self.proc.pid, sig)

    def wait(self, timeout: float = 15.0) -> int:
        """The exit status; after ``timeout`` the stacks of every thread go to the log (SIGUSR1, see
        :func:`kill_with_stacks`) and the process is killed: -9."""
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            kill_with_stacks(self.proc)
            return -9

    def stop(self, sig=signal.SIGINT, timeout: float = 10.0) -> int:
        self.send(sig)
        rc = self.wait(timeout)
        if not self.log.closed:
            self.log.close()
        return rc


def node_cmd(name, *ros_args, params=CONFIG):
    return [str(BIN / name), '--ros-args', '--params-file', str(params), *ros_args]


def write_road_bag(path, seconds=4.0, fs=1000.0, speed=19.2, t0_ns=1_000_000_000, storage='mcap', distro='kilted',
                   speeds=None, values=None, block=5, mangle=None):
    """A RoadProfile bag of the suite's road (synthesized as the road publisher does), in blocks of
    ``block`` samples, rosbags-serialized; ``speeds(t)`` gives each block's speed; ``mangle(k0, msg)``
    may spoil the block of first sample ``k0`` (bad-input tests)."""
    from ros2_tire_ride.bag.typestore import ROAD_TYPE, suite_typestore
    from ros2_tire_ride.bag.writer import BagWriter, default_qos
    from ros2_tire_ride.model.parameters import load_parameter_file
    from ros2_tire_ride.model.road_events import road_from_values

    v = values or load_parameter_file(CONFIG)
    road = road_from_values(v)
    ts = suite_typestore()
    T = ts.types
    n = int(round(seconds * fs))
    x = 0.0
    with BagWriter(path, storage=storage, distro=distro, typestore=ts) as w:
        c = w.add_connection('/road/profile', ROAD_TYPE, [default_qos()])
        for k0 in range(0, n, block):
            k = np.arange(k0, min(k0 + block, n))
            ns = t0_ns + int(round(k0 * 1e9 / fs))
            vk = speed if speeds is None else speeds(k0 / fs)
            xs = x + vk * (k - k0) / fs
            z, slope = road.evaluate(xs)
            m = T[ROAD_TYPE](header=T['std_msgs/msg/Header'](
                stamp=T['builtin_interfaces/msg/Time'](sec=ns // 10 ** 9, nanosec=ns % 10 ** 9), frame_id='road'),
                sample_period=1.0 / fs, sequence=k0, speed=float(vk), distance=xs,
                elevation=np.asarray(z, float), elevation_rate=vk * np.asarray(slope, float))
            if mangle is not None:
                mangle(k0, m)
            w.write(c, ns, bytes(ts.serialize_cdr(m, ROAD_TYPE)))
            x += vk * k.size / fs
    return Path(path)


def states_by_stamp(bag_path, topic='/ride/state') -> dict:
    """{stamp ns of each knot: (T_z, T_x, Z_u, X_u, Z_s, a_s, hub, Z_s rate, speed, omega_bar, frame_id)}."""
    from ros2_tire_ride.bag.reader import BagReader, stamp_ns
    out = {}
    with BagReader(bag_path) as b:
        for _, m in b.read(topic):
            t0 = stamp_ns(m.header.stamp)
            cols = [m.t_z, m.t_x, m.tire_deflection, m.x_u, m.z_s, m.a_s, m.hub_height, m.z_s_rate]
            for i in range(len(m.t_z)):
                out[t0 + int(round(i * m.sample_period * 1e9))] = tuple(float(c[i]) for c in cols) + (
                    m.speed, m.omega_bar, m.header.frame_id)
    return out


def max_abs_diff(a: dict, b: dict, keys) -> np.ndarray:
    """Largest |a - b| per numeric field over ``keys``."""
    A = np.array([a[k][:10] for k in keys])
    B = np.array([b[k][:10] for k in keys])
    return np.abs(A - B).max(axis=0)
