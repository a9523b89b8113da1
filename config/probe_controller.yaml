# probe_controller parameters, SI units; defaults are the paper's rig.
probe_controller:
  ros__parameters:
    sample_rate_hz: 50000.0  # rate of the short photodiode records of approach and force curves; [1, 1e+08] Hz
    record_samples: 200  # samples of each deflection reading (approach, ramp); [10, 1e+06]
    rig_timeout_s: 20.0  # longest wait for one stage move or record; [0.1, 600] s
    approach_setpoint_n: 3e-09  # force at which an approach stops (the preload); [1e-13, 1e-05] N
    approach_speed_m_per_s: 2e-06  # fastest z speed of an approach; [1e-09, 0.001] m/s
    approach_max_step_m: 1e-08  # largest z step of an approach; [1e-11, 1e-06] m
    approach_overshoot_fraction: 0.2  # largest allowed force overshoot, as a fraction of the setpoint; [0.01, 1]
    approach_max_travel_m: 3e-06  # z travel after which an approach without contact fails; [1e-09, 0.001] m
    force_limit_n: 5e-08  # an approach or ramp asking for more force is refused; [1e-12, 0.0001] N
    ramp_max_force_n: 1.5e-08  # highest force of a sensitivity ramp; [1e-12, 1e-05] N
    ramp_points: 40  # points of a sensitivity ramp; [8, 10000]
    ramp_start_above_m: 4e-08  # a ramp starts this far off the contact point (its free part); [1e-09, 1e-05] m
    thermal_sample_rate_hz: 250000.0  # rate of the thermal noise record; [1000, 1e+08] Hz
    thermal_duration_s: 2.0  # length of the thermal noise record; [0.01, 600] s
    thermal_block_samples: 50000  # samples per published block; [100, 1e+07]
    temperature_k: 298.15  # temperature of the cantilever; [1, 1000] K
    temperature_stderr_k: 0.5  # standard error of that temperature; [0, 100] K
    withdraw_distance_m: 2e-06  # z distance of a withdraw; [1e-09, 0.001] m
