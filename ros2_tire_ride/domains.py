"""ROS domain ids claimed on this machine, so that no two runs of this package's nodes share one.

A random ``ROS_DOMAIN_ID`` alone lets two runs at once (a test session beside
the demo or a benchmark, two CI jobs on one host) meet by chance, about 1 in
200 per pair of test modules, and then each takes the other's messages: a
test module's hybrid node once put its start block into the demo's ride/state
in another session.  A claim holds an exclusive ``flock`` on one file per id
under the machine's temporary directory for as long as the claiming process
lives (or until released); the ids are tried in random order.  The lock's
descriptor is not inherited, so a claim ends with its process.  Ids 1-232:
Fast DDS's default port mapping reaches 232.
"""
from __future__ import annotations

import fcntl
import os
import random
import tempfile
from pathlib import Path

__all__ = ['DOMAIN_MAX', 'LOCK_DIR', 'DomainClaim', 'claim_domain', 'claimed_environment']

DOMAIN_MAX = 232
LOCK_DIR = Path(tempfile.gettempdir()) / 'ros2_tire_ride_domains'
_HELD = []                      # the claims of claimed_environment: for the process's life


class DomainClaim:
    """One domain id held on this machine (``domain_id``) until :meth:`release` or the process's end."""

    def __init__(self, domain_id: int, fd: int):
        self.domain_id = domain_id
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)             # (closing the descriptor drops its flock)
            self._fd = None


def claim_domain(lo: int = 1, hi: int = DOMAIN_MAX, rng: random.Random | None = None,
                 lock_dir: Path = LOCK_DIR) -> DomainClaim:
    """A domain id in ``lo .. hi`` that no other claim on this machine (in ``lock_dir``) holds."""
    if not 0 <= lo <= hi <= DOMAIN_MAX:
        raise ValueError(f'domain ids {lo}-{hi}: wanted 0 <= lo <= hi <= {DOMAIN_MAX}')
    lock_dir = Path(lock_dir)
    lock_dir.mkdir(exist_ok=True)
    ids = list(range(lo, hi + 1))
    (rng or random.SystemRandom()).shuffle(ids)
    for i in ids:
        fd = os.open(lock_dir / f'{i}.lock', os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        return DomainClaim(i, fd)
    raise RuntimeError(f'every ROS domain id {lo}-{hi} is claimed on this machine (locks in {lock_dir})')


def claimed_environment(env=None) -> dict:
    """``env`` (default: this process's) for ROS processes: loopback-only discovery, and a domain id claimed
    for this process's life unless ``ROS_DOMAIN_ID`` is set (then it is the caller's to choose)."""
    env = dict(os.environ if env is None else env)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if not env.get('ROS_DOMAIN_ID'):
        claim = claim_domain()
        _HELD.append(claim)
        env['ROS_DOMAIN_ID'] = str(claim.domain_id)
    return env
