# One-sided Welch power spectral density of one ride signal.
std_msgs/Header header
string signal            # signal name, e.g. T_z
string unit              # unit of the signal
float64[] frequency      # frequency axis, Hz
float64[] psd            # one-sided PSD, unit^2/Hz
uint32 segment_length    # Welch segment length, samples
uint32 averages          # number of averaged segments
float64 sample_rate      # sample rate of the analysed signal, Hz
