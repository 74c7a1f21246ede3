"""ros2_tire_ride/domains.py: domain ids claimed across processes (real child processes, no ROS needed)."""
import os
import subprocess
import sys

import pytest

from ros2_tire_ride.domains import DOMAIN_MAX, LOCK_DIR, claim_domain, claimed_environment

CHILD = '''
import sys
from ros2_tire_ride.domains import claim_domain
try:
    print(claim_domain(int(sys.argv[1]), int(sys.argv[2]), lock_dir=sys.argv[3]).domain_id)
except RuntimeError as exc:
    print(exc)
'''


def _child_claims(lo, hi, lock_dir) -> str:
    return subprocess.run([sys.executable, '-c', CHILD, str(lo), str(hi), str(lock_dir)], capture_output=True,
                          text=True, check=True, timeout=60).stdout.strip()


def test_an_id_claimed_is_nobody_elses_until_released(tmp_path):
    held = claim_domain(5, 7, lock_dir=tmp_path)
    other = claim_domain(5, 7, lock_dir=tmp_path)
    assert {held.domain_id, other.domain_id} <= {5, 6, 7} and held.domain_id != other.domain_id
    third = claim_domain(5, 7, lock_dir=tmp_path)
    ids = {held.domain_id, other.domain_id, third.domain_id}
    assert ids == {5, 6, 7}
    # another process finds the three taken, and says which range and where
    assert _child_claims(5, 7, tmp_path) == f'every ROS domain id 5-7 is claimed on this machine (locks in {tmp_path})'
    other.release()
    assert _child_claims(5, 7, tmp_path) == str(other.domain_id)      # (the child's claim ends with it)
    assert _child_claims(5, 7, tmp_path) == str(other.domain_id)
    held.release()
    third.release()
    with pytest.raises(ValueError, match=f'domain ids 0-{DOMAIN_MAX + 1}: wanted 0 <= lo <= hi <= {DOMAIN_MAX}'):
        claim_domain(0, DOMAIN_MAX + 1, lock_dir=tmp_path)


def test_the_environment_keeps_a_domain_set_and_claims_one_otherwise():
    env = claimed_environment({'ROS_DOMAIN_ID': '17', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})
    assert env == {'ROS_DOMAIN_ID': '17', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    env = claimed_environment({'PATH': os.environ['PATH']})
    mine = int(env['ROS_DOMAIN_ID'])
    assert 1 <= mine <= DOMAIN_MAX and env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    # held for this process's life, as this module's own id (conftest): another id, and no other process's
    module = int(os.environ['ROS_DOMAIN_ID'])
    assert mine != module
    for i in (mine, module):
        assert _child_claims(i, i, LOCK_DIR) == f'every ROS domain id {i}-{i} is claimed on this machine ' \
                                                f'(locks in {LOCK_DIR})'
