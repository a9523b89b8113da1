# miic_learner parameters, SI units; defaults are the paper's rig.
miic_learner:
  ros__parameters:
    ratio_min: 0.2  # lower clip of |z_d/z_{k-1}| per bin; [0.001, 1]
    ratio_max: 5.0  # upper clip of |z_d/z_{k-1}| per bin; [1, 1000]
    noise_floor_factor: 3.0  # hold bins within this factor of the out-of-band noise floor; [0, 1000]
    max_noise_probes: 2  # clipped steps before a noise bin is held; [0, 100]
    min_relative_improvement: 0.05  # stalled when E2 improves by less than this fraction; [0, 1]
    preroll_s: 1.0  # cyclic pre-roll before each record; [0, 60] s
    ramp_s: 0.1  # ramp from 0 V to the first pre-roll sample; [0, 10] s
    hold_max_v: 40.0  # highest level of the static hold staircase; [0.1, 1000] V
    hold_levels: 21  # levels of the static hold staircase; [3, 1000]
    hold_step_s: 0.1  # duration of each hold level; [0.001, 10] s
    run_timeout_s: 60.0  # longest a single run may take end to end; [1, 3600] s
