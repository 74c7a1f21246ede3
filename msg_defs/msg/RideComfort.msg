# Ride comfort of the body acceleration a_s per ISO 2631-1 (seated, vertical: Wk).
std_msgs/Header header
string weighting                 # frequency weighting applied, e.g. Wk
float64 a_w                      # weighted RMS over the analysis window, m/s^2
float64 a_w_predicted            # frequency-domain prediction for the speed and parameters in force, m/s^2
float64 running_rms              # current running RMS, integration time tau = 1 s, m/s^2
float64 mtvv                     # maximum transient vibration value (max running RMS) since start, m/s^2
float64 vdv                      # fourth-power vibration dose value since start, m/s^1.75
float64 crest_factor             # peak |a_w| / a_w since start
float64 duration                 # s of data behind mtvv, vdv and crest factor
bool crest_factor_exceeded       # crest factor > 9: the basic method may underestimate
bool mtvv_ratio_exceeded         # MTVV / a_w > 1.5
bool vdv_ratio_exceeded          # VDV / (a_w T^0.25) > 1.75
string[] comfort_reactions       # ISO 2631-1 Annex C reactions that apply to a_w
