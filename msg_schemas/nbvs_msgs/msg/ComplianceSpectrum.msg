# Frequency-scaled complex compliance jw J(jw) (paper Eq. 8 times jw), log-binned H1 estimate.
# numpy e^{-jwt} convention: storage = real part, loss = -imaginary part.
std_msgs/Header header
string session_id
float64[] frequency_hz
float64[] real_per_pa
float64[] imag_per_pa
float64[] stderr_per_pa       # standard uncertainty of each point (1/Pa)
float64[] weight              # relative weight used by the fit (spikes down-weighted)
bool[] spike                  # true where a residual resonance was flagged
uint32[] bins_per_point       # number of rfft bins averaged into each point
