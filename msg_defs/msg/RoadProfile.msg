# One sample of the road under the tire contact point (REP 103: z up).
std_msgs/Header header
float64 distance        # distance travelled along the road, m
float64 elevation       # road elevation Z_r at that distance, m
float64 elevation_rate  # dZ_r/dt at the current speed, m/s
float64 speed           # forward speed v, m/s (omega_bar = v / a)
