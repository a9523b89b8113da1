# Tracking errors of one MIIC iteration (paper Eq. 1, Table I).
uint32 iteration              # 0 = initial input u_0 = alpha z_d
string run_id                 # the run whose measured force was evaluated
float64 e2_percent            # ||z - z_d||_2 / ||z_d||_2 * 100 over the whole record
float64 einf_percent          # ||z - z_d||_inf / ||z_d||_inf * 100
float64 e2_ac_percent         # same, relative to the fluctuating part z_d - mean(z_d)
float64 einf_ac_percent
uint32 guarded_noise_bins     # bins held because |z_{k-1}| was near the noise floor
uint32 guarded_clipped_bins   # bins whose ratio |z_d/z_{k-1}| was clipped
float64 max_abs_input_v       # peak |u| of the next input (V)
bool converged
