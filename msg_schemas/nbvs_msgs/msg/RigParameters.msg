# Calibration constants and rig parameters of a session (everything needed to re-analyse).
std_msgs/Header header
string session_id
float64 spring_constant_n_per_m    # K_t (Eq. 6)
float64 sensitivity_m_per_v        # C_t (Eq. 6-7)
float64 tip_radius_m               # R (Eq. 9)
float64 poisson_ratio              # nu (Eq. 9)
float64 sample_rate_hz
float64 cutoff_hz
string backend                     # "sim" or a DAQ backend name
string parameters_json             # full node parameters as JSON
