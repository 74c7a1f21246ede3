# State and outputs of the hybrid quarter car (Saeedi 2012, ch. 6), SI units,
# REP 103 axes (x forward, z up).  Forces are the dynamic parts (static load removed).
std_msgs/Header header
float64 speed            # forward speed v, m/s
float64 omega_bar        # tire angular velocity v / a, rad/s
float64 z_s              # sprung-mass (body) displacement Z_s, m
float64 z_s_rate         # dZ_s/dt, m/s
float64 hub_height       # absolute hub displacement Z_u + Z_r, m
float64 tire_deflection  # radial ring displacement at the contact point U(pi), m
float64 x_u              # horizontal hub displacement X_u = V(pi), m
float64 t_z              # vertical contact force T_z, N
float64 t_x              # horizontal contact force T_x, N
float64 a_s              # body acceleration d2Z_s/dt2, m/s^2
