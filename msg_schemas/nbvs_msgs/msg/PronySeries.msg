# Identified creep compliance J(t) = J0 + sum_i J_i exp(-t/tau_i) (paper Eq. 10).
std_msgs/Header header
string session_id
string method                 # "joint" or "paper" (real/imag separately, averaged)
uint32 order
float64 j0_per_pa             # fully relaxed compliance J(inf) (1/Pa)
float64[] j_per_pa            # J_i (1/Pa)
float64[] tau_s               # retardation times tau_i (s), ascending
float64 j0_stderr_per_pa
float64[] j_stderr_per_pa
float64[] tau_stderr_s
float64 instantaneous_modulus_pa   # 1 / J(0)
float64 relaxed_modulus_pa         # 1 / J(inf)
float64 residual_rms_per_pa
