# trajectory_server parameters, SI units; defaults are the paper's rig.
trajectory_server:
  ros__parameters:
    kind: white_noise  # trajectory kind of a request with kind ''; one of 'white_noise', 'multisine', 'log_chirp'
    rms_n: 5e-10  # rms of the fluctuating force (request rms_n 0); [1e-15, 0.001] N
    preload_n: 3e-09  # static preload, mean force (request preload_n 0); >= 5 x rms; [1e-15, 0.001] N
    duration_s: 6.0  # record length (request duration_s 0); [0.001, 100000] s
    cutoff_hz: 4500.0  # band limit (request cutoff_hz 0); [0.001, 5e+07] Hz
    sample_rate_hz: 50000.0  # sample rate (request sample_rate_hz 0); must be the rig's; [1, 1e+08] Hz
    f_min_hz: 10.0  # multisine / chirp lower frequency (request f_start_hz 0); unused by white noise; [0.001, 5e+07] Hz
    allow_low_preload: false  # accept preload < 5 x rms (the force must still stay > 0); true or false
    max_samples: 10000000  # longest trajectory served (duration x sample rate; 8 bytes each); [64, 2e+08]
    max_stored_bytes: 268435456  # sample bytes of the trajectories kept for get_trajectory (oldest dropped first; the current one is always kept); [1.04858e+06, 1.71799e+10] B
