"""Test-wide settings: DDS stays on loopback, each session in its own ROS domain."""
import os

from ros2_tire_ride.domains import claim_domain, claimed_environment

# ROS_LOCALHOST_ONLY is ignored by Kilted; this keeps Fast DDS off the network
# interface.  Set before any rclpy import so that child processes inherit it.
os.environ.update(claimed_environment())
os.environ.setdefault('MPLBACKEND', 'Agg')


import pytest  # noqa: E402


@pytest.fixture(scope='module', autouse=True)
def own_ros_domain():
    """Each test module gets its own ROS_DOMAIN_ID, claimed on the machine (ros2_tire_ride.domains): nodes
    a previous module started, or another run beside this one (a second session, the demo, a benchmark), can
    never talk to this module's nodes.  A random id alone once let another session's hybrid node into the
    demo's ride/state."""
    old = os.environ['ROS_DOMAIN_ID']
    claim = claim_domain()
    os.environ['ROS_DOMAIN_ID'] = str(claim.domain_id)
    yield
    os.environ['ROS_DOMAIN_ID'] = old
    claim.release()


@pytest.fixture(scope='module')
def ros(own_ros_domain):
    """rclpy initialised for the test module (imports rclpy only where a test asks for it)."""
    import rclpy
    rclpy.init()
    yield
    rclpy.try_shutdown()
