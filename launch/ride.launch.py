"""Launch the ros2_tire_ride suite on a real ROS 2 install (`ros2 launch ros2_tire_ride ride.launch.py`).

Same executables and parameter file as the Python launcher behind `tire-ride demo`
(ros2_tire_ride/launcher.py): the road publisher drives /clock faster than real time,
the other two nodes follow it with use_sim_time.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    params = os.path.join(get_package_share_directory('ros2_tire_ride'), 'config', 'ride.yaml')
    clock_rate = LaunchConfiguration('clock_rate')
    return LaunchDescription([
        DeclareLaunchArgument('clock_rate', default_value='3.0',
                              description='simulated seconds per wall second'),
        Node(package='ros2_tire_ride', executable='road_profile_publisher', name='road_profile_publisher',
             parameters=[params, {'publish_clock': True, 'clock_rate': clock_rate}], output='screen'),
        Node(package='ros2_tire_ride', executable='hybrid_model_node', name='hybrid_model_node',
             parameters=[params, {'use_sim_time': True}], output='screen'),
        Node(package='ros2_tire_ride', executable='spectral_analysis_node', name='spectral_analysis_node',
             parameters=[params, {'use_sim_time': True}], output='screen'),
    ])
