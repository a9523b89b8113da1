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
# Uncertainty budget of the moduli (Pa): statistical (fit covariance), calibration (K_t, C_t,
# indenter size, nu propagated; a lower bound when sources are unknown) and both in
# quadrature.  0 = not computed.
float64 instantaneous_modulus_stderr_pa
float64 relaxed_modulus_stderr_pa
float64 instantaneous_modulus_calibration_stderr_pa
float64 relaxed_modulus_calibration_stderr_pa
float64 instantaneous_modulus_total_stderr_pa
float64 relaxed_modulus_total_stderr_pa
float64 calibration_relative_stderr        # common relative error of every J from calibration
string[] unknown_calibration_sources       # calibration inputs given without an uncertainty
float64 j0_dc_per_pa                       # J0 from the DC identity mean(h^m) = C J0 mean(P)
float64 j0_dc_stderr_per_pa
string indenter                            # "paraboloid", "cone" or "flat"
# Validity warnings of the result (stable codes, e.g. hertz_large_indentation) and messages.
string[] warning_codes
string[] warning_messages
