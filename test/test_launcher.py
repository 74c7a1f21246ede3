"""ros2_tire_ride/launcher.py: how the demo's Suite stops its children (real processes, no ROS needed)."""
import subprocess
import sys
import time

from ros2_tire_ride.launcher import STACKS_S, Suite

CHILD = r'''
import faulthandler, signal, sys, time
faulthandler.register(signal.SIGUSR1, all_threads=True)      # as the nodes and ride_bag do
mode = sys.argv[1]
if mode == 'hang':
    signal.signal(signal.SIGINT, signal.SIG_IGN)               # a stop that never comes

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
    assert ok.returncode == 0 and hung.returncode == -9
    assert 0.5 + 0.9 * STACKS_S <= took
    text = (tmp_path / 'hang.log').read_text()
    assert 'wait_here_forever' in text and 'Current thread' in text, text
    assert 'Current thread' not in (tmp_path / 'stop.log').read_text()
