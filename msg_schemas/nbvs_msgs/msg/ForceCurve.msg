# A quasi-static force-distance ramp: stage z steps, the photodiode mean at each step.
std_msgs/Header header
string session_id
string curve_id
string surface                # "hard" for a sensitivity calibration
float64[] z_m                 # stage z of each point (larger = closer to the tip)
float64[] photodiode_v        # mean photodiode volts of each point
float64[] photodiode_sem_v    # standard error of each mean (V)
uint32 samples_per_point
float64 sample_rate_hz
# the fit of the contact part (photodiode_v = slope (z - contact_z) on fitted points)
bool[] fitted                 # which points entered the fit
float64 contact_z_m
float64 slope_v_per_m
