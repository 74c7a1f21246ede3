"""Helpers for tests with real node processes over real DDS (loopback only, see conftest.py)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.node import Node

from support import kill_with_stacks

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config' / 'ride.yaml'
BIN = Path(sys.executable).parent


def _node_scoped(name: str, ros_args: list) -> list:
    """``-p k:=v`` as ``-p node:k:=v``: a plain ``-p`` lands in the ``/**`` section, which the
    parameter file's own section for the node (config/ride.yaml's ``road_profile_publisher``) overrides;
    the node name is the executable's unless ``-r __node:=NAME`` renames it.  rcl's ``-p node:k:=v``
    takes no namespace, so a node moved by ``-r __ns:=`` gets the plain ``-p`` (config/ride.yaml's
    node sections then keep only frame ids, which no such test overrides)."""
    node = name
    for i, a in enumerate(ros_args[:-1]):
        if a == '-r' and ros_args[i + 1].startswith('__node:='):
            node = ros_args[i + 1].split(':=', 1)[1]
        if a == '-r' and ros_args[i + 1].startswith('__ns:='):
            return list(ros_args)
    out = list(ros_args)
    for i, a in enumerate(out[:-1]):
        key = out[i + 1].split(':=', 1)[0]
        if a == '-p' and ':' not in key:
            out[i + 1] = f'{node}:{out[i + 1]}'
    return out


class NodeProcess:
    """A node executable in its own process group; output captured to a file."""

    def __init__(self, name: str, *ros_args: str, params_file=CONFIG, log_dir=None):
        self.name = name
        args = [str(BIN / name), '--ros-args']
        if params_file is not None:
            args += ['--params-file', str(params_file)]
        args += _node_scoped(name, list(ros_args))
        self.log_path = Path(log_dir or '/tmp') / f'{name}-{os.getpid()}-{time.monotonic_ns()}.log'
        self.log = open(self.log_path, 'w')
        self.proc = subprocess.Popen(args, stdout=self.log, stderr=subprocess.STDOUT, env=dict(os.environ),
                                     start_new_session=True)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> str:
        if not self.log.closed:
            self.log.flush()
        return self.log_path.read_text()

    def stopped_cleanly(self, sig=signal.SIGINT) -> bool:
        """Stop with ``sig``: exit status 0 and nothing a shutdown must not print (a traceback, rcl's
        [FATAL] of a publisher whose context went first)."""
        rc = self.stop(sig)
        out = self.output()
        return rc == 0 and 'Traceback' not in out and '[FATAL]' not in out

    def stop(self, sig=signal.SIGINT, timeout=20.0) -> int:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                kill_with_stacks(self.proc)
        self.log.close()
        return self.proc.returncode


class Probe:
    """A test-side rclpy node with its own executor; spin for a while or until a condition holds."""

    def __init__(self, name='probe', use_sim_time=False):
        from ros2_tire_ride.nodes.common import make_executor
        self.node = Node(name, parameter_overrides=[] if not use_sim_time else
                         [rclpy.parameter.Parameter('use_sim_time', value=True)])
        self.executor = make_executor()
        self.executor.add_node(self.node)

        self.reporter = None

    def join_lockstep(self, subscriptions, progress=None):
        """Take part in the lockstep as a consumer (under simulated time): join once ``subscriptions`` are
        matched, report ``progress()`` (ns: the stamp up to which the probe has taken its streams) while
        spinning; so the clock's source never runs further ahead of this probe than its lead, and the probe
        loses nothing however slow it is.  Without ``progress``, the simulated clock: only for low-rate
        subscriptions (the clock's own subscription keeps just its newest message, so it runs ahead of
        whatever waits in the other queues)."""
        from ros2_tire_ride.nodes.lockstep import LockstepReporter
        self.reporter = LockstepReporter(self.node, subscriptions)
        self._progress = progress or (lambda: self.node.get_clock().now().nanoseconds)

    def _step(self, timeout):
        self.executor.spin_once(timeout_sec=timeout)
        if self.reporter is not None:
            now = self._progress()
            if now:
                self.reporter.progress(now)

    def spin_for(self, seconds: float):
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            self._step(0.02)

    def spin_until(self, cond, timeout: float, step=0.02) -> bool:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if cond():
                return True
            self._step(step)
        return cond()

    def call(self, send, timeout=120.0, resend_s=10.0):
        """The answer to a service call ``send()`` (which returns its future), sent again every ``resend_s``
        until one is answered: a node's parameter services are up before it spins, and a request sent as
        the server matches the client can go unanswered (its reply writer may not know the client's reader
        yet): Jazzy's CI run once waited 60 s for a first get.  ``timeout`` only bounds a hang; the calls
        here are idempotent (gets, and sets of one value)."""
        futs = [send()]
        t_end = time.monotonic() + timeout
        while not any(f.done() for f in futs):
            left = t_end - time.monotonic()
            assert left > 0, f'service call timed out ({len(futs)} requests in {timeout:g} s)'
            if not self.spin_until(lambda: any(f.done() for f in futs), min(resend_s, left)):
                futs.append(send())
        return next(f for f in futs if f.done()).result()

    def destroy(self):
        if self.reporter is not None:
            self.reporter.leave()
        self.executor.shutdown()        # (as run_node: remove_node would leave the node's entities alive)
        self.node.destroy_node()


def parameter_client(probe: Probe, node_name: str):
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(probe.node, node_name)
    assert probe.spin_until(lambda: client.services_are_ready(), 60.0), f'{node_name}: no parameter services'
    return client


def set_parameter(probe: Probe, client, name, value):
    """Set one parameter; return the SetParametersResult."""
    from rclpy.parameter import Parameter
    return probe.call(lambda: client.set_parameters([Parameter(name, value=value)])).results[0]


def get_parameter(probe: Probe, client, name):
    from rclpy.parameter import parameter_value_to_python
    return parameter_value_to_python(probe.call(lambda: client.get_parameters([name])).values[0])
