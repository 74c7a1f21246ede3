"""ros2_tire_ride/launcher.py: how the demo's Suite stops its children (real processes, no ROS needed), and
the demo's count of a full report window."""
import subprocess
import sys
import time

import pytest

from ros2_tire_ride.launcher import CLOCK_START_S, STACKS_S, Suite, window_knots

CHILD = r'''
import faulthandler, signal, sys, time
faulthandler.register(signal.SIGUSR1, all_threads=True)      # as the nodes and ride_bag do
mode = sys.argv[1]
# a stop that never comes; else Python's KeyboardInterrupt, set here as the nodes set their own handler (a
# child of a shell's background job, `cmd &`, starts with SIGINT ignored, and Python then leaves it so)
signal.signal(signal.SIGINT, signal.SIG_IGN if mode == 'hang' else signal.default_int_handler)

def wait_here_forever():
    while True:
        time.sleep(0.05)

print('ready', flush=True)
try:
    wait_here_forever()
except KeyboardInterrupt:
    sys.exit(0)
'''


def _child(tmp_path, mode):
    log = open(tmp_path / f'{mode}.log', 'w')
    p = subprocess.Popen([sys.executable, '-c', CHILD, mode], stdout=log, stderr=subprocess.STDOUT,
                         start_new_session=True)
    deadline = time.monotonic() + 30
    while 'ready' not in (tmp_path / f'{mode}.log').read_text() and time.monotonic() < deadline:
        time.sleep(0.02)
    return p, log


def test_a_child_that_does_not_stop_is_asked_for_its_stacks_then_killed(tmp_path):
    """SIGINT to both; the one that stops exits 0 and leaves no stacks; the hung one gets SIGUSR1 after the
    timeout, so its log says where it hung (the function it waits in), and SIGKILL STACKS_S s later."""
    (hung, log_h), (ok, log_o) = _child(tmp_path, 'hang'), _child(tmp_path, 'stop')
    t0 = time.monotonic()
    Suite._stop([hung, ok], timeout=0.5)
    took = time.monotonic() - t0
    log_h.close()
    log_o.close()
    assert ok.returncode == 0, (ok.returncode, (tmp_path / 'stop.log').read_text())
    assert hung.returncode == -9
    assert 0.5 + 0.9 * STACKS_S <= took
    text = (tmp_path / 'hang.log').read_text()
    assert 'wait_here_forever' in text and 'Current thread' in text, text
    assert 'Current thread' not in (tmp_path / 'stop.log').read_text()


@pytest.mark.parametrize('duration, window, rate', [
    (60.0, 60.0, 2000.0),      # the demo: (1, 61] holds every knot but the start knot
    (60.0, 100.0, 2000.0),     # a window longer than the run: the start knot too
    (10.0, 3.0, 2000.0), (60.0, 0.00075, 2000.0), (7.3, 2.1, 3000.0), (5.0, 1.0, 1500.0), (0.0, 1.0, 2000.0),
    (2.0, 0.3, 1000.0 / 3.0),   # a period of 3 ms: 1 / rate is no float
])
def test_window_knots_counts_the_stream_grid(duration, window, rate):
    """The demo's full-window count (a spectral node that took the stream late has fewer; the demo then
    exits 3): against the knots counted one by one on the grid, exactly, in integer multiples of the period."""
    from fractions import Fraction
    period = 1 / Fraction(rate)
    t = [Fraction(CLOCK_START_S) + k * period for k in range(int(Fraction(duration) / period) + 2)]
    end = Fraction(CLOCK_START_S) + Fraction(duration)
    brute = sum(1 for ti in t if end - Fraction(window) < ti <= end)
    assert window_knots(duration, window, rate) == brute
