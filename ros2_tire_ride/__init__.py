"""ros2_tire_ride: vehicle ride from Saeedi's (2012) hybrid quarter-car model.

Layers:
    ros2_tire_ride.model  pure numpy/scipy model of the thesis (no ROS imports)
    ros2_tire_ride.nodes  thin rclpy adapters, one module per executable
    ros2_tire_ride.bag    rosbag2 recording / replay / reading (rosbags)
    ros2_tire_ride.cli    the offline ``tire-ride`` command
"""
__version__ = '0.1.0'
