"""Paths and helpers shared by the tests (no ROS import here: the model tests use it too)."""
import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config' / 'ride.yaml'

#: the speed (m/s) and integration rate (Hz) of config/ride.yaml
RIDE_SPEED = 19.2
RIDE_RATE = 2000.0


def ride_model(harmonics: int = 10):
    """config/ride.yaml's hybrid model at 19.2 m/s (tire.eta = 1.2e-4 s, c = 1600 N s/m)."""
    from ros2_tire_ride.model.hybrid import HybridModel
    from ros2_tire_ride.model.parameters import HybridParameters, TireParameters, VehicleParameters
    return HybridModel(HybridParameters(TireParameters(eta=1.2e-4), VehicleParameters(c=1600.0), RIDE_SPEED / 0.32),
                       harmonics)


def kill_with_stacks(proc: subprocess.Popen) -> None:
    """A child that did not stop: SIGUSR1 first (the suite's processes dump every thread's stack to
    their log on it, where the hang is), then SIGKILL to its process group."""
    with contextlib.suppress(ProcessLookupError):
        os.kill(proc.pid, signal.SIGUSR1)
        time.sleep(1.0)
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
