# How to generate a desired force trajectory (defaults: the paper's 4.5 kHz, 6 s record).
string kind "band_limited_white_noise"   # or "multisine", "log_chirp"
float64 cutoff_hz 4500.0
float64 duration_s 6.0
float64 sample_rate_hz 50000.0
float64 rms_n 0.5e-9          # rms of the fluctuating force (N)
float64 preload_n 3.0e-9      # static preload (N); must be >= 5 x rms so the force stays > 0
uint32 seed 0
float64 f_start_hz 0.0        # chirp/multisine lower frequency (Hz); 0 = default
