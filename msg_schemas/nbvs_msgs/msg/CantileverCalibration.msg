# The cantilever calibration of a session: InvOLS from a force curve, K from a thermal tune.
std_msgs/Header header
string session_id
string method                 # e.g. "force_curve+thermal_sho"
float64 sensitivity_m_per_v   # C_t (InvOLS); 0 = not calibrated
float64 sensitivity_stderr_m_per_v
float64 sensitivity_r_squared
uint32 sensitivity_points
float64 spring_constant_n_per_m   # K_t; 0 = not calibrated
float64 spring_constant_stderr_n_per_m
float64 f0_hz                 # first flexural resonance
float64 f0_stderr_hz
float64 q                     # quality factor
float64 q_stderr
float64 temperature_k
float64 optical_lever_factor  # K = factor k_B T / <z*^2>, z* from the static sensitivity
float64 fit_reduced_chi2      # of the SHO + white-floor fit of the PSD
string thermal_record_id      # run id of the noise record on /nbvs/calibration/thermal
string curve_id               # the ForceCurve it came from
string details_json           # everything else (fit band, floor, nominal values replaced)
