# trajectory_server parameters, SI units; defaults are the paper's rig.
trajectory_server:
  ros__parameters:
    max_samples: 10000000  # longest trajectory served (duration x sample rate; 8 bytes each); [64, 2e+08]
    max_stored_bytes: 268435456  # sample bytes of the trajectories kept for get_trajectory (oldest dropped first; the current one is always kept); [1.04858e+06, 1.71799e+10] B
