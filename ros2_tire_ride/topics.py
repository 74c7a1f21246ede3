"""Topic names of the suite (relative, so namespaces and remapping work).

Kept free of rclpy so the offline bag tools share them with the nodes.
"""
ROAD_TOPIC = 'road/profile'
FORCE_TOPIC = 'ride/contact_force'
ACCEL_TOPIC = 'ride/body_acceleration'
STATE_TOPIC = 'ride/state'
STATS_TOPIC = 'ride/statistics'
SPECTRUM_TOPIC = 'ride/spectrum'
COMFORT_TOPIC = 'ride/comfort'
