# trajectory_server parameters, SI units; defaults are the paper's rig.
trajectory_server:
  ros__parameters:
    max_stored: 16  # trajectories kept for get_trajectory; [1, 1000]
