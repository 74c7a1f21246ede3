# Rolling statistics of the ride signals and the frequency-domain prediction
# for the parameters in force.  Arrays are parallel to signal_names.
std_msgs/Header header
float64 window_length            # averaging window (or exponential time constant), s
uint64 sample_count              # samples inside the window
string averaging                 # "sliding" or "exponential"
string[] signal_names            # e.g. T_z, T_x, Z_u, X_u, Z_s, a_s
string[] units                   # unit of each signal, e.g. N, m, m/s^2
float64[] mean_squares           # measured mean square, unit^2
float64[] rms                    # measured RMS, unit
float64[] predicted_mean_squares # FRF x road PSD integral over the band below, unit^2
float64 band_min_hz              # lower band limit of the prediction, Hz
float64 band_max_hz              # upper band limit of the prediction (<= Nyquist), Hz
float64 speed                    # speed the prediction was made for, m/s
