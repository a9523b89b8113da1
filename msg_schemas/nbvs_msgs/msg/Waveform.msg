# A whole uniformly sampled waveform: a desired force trajectory (N) or a piezo input (V).
string waveform_id
string kind                   # "band_limited_white_noise", "multisine", "log_chirp", "miic_input"
string unit                   # "N" for desired force, "V" for piezo input
float64 sample_rate_hz        # Hz
float64 cutoff_hz             # band limit of the waveform (Hz); 0 if not band-limited
string parameters_json        # generation parameters as JSON (seed, rms_n, preload_n, ...)
float64[] samples
