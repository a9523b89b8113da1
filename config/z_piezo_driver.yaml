# z_piezo_driver parameters, SI units; defaults are the paper's rig.
z_piezo_driver:
  ros__parameters:
    backend: sim  # hardware backend; one of 'sim'
    sample_rate_hz: 50000.0  # output sample rate; [1, 1e+08] Hz
    v_min: -10.0  # lowest drive voltage allowed; [-1000, 1000] V
    v_max: 150.0  # highest drive voltage allowed; [-1000, 1000] V
    max_slew_v_per_s: 5000000.0  # largest drive slew rate allowed; [1, 1e+12] V/s
    block_samples: 5000  # samples per command block; [16, 1e+06]
    window_blocks: 8  # blocks in flight before waiting for the rig; [1, 1000]
    ack_timeout_s: 5.0  # rig silence after which a run fails; [0.1, 600] s
    ramp_down_s: 0.05  # ramp to 0 V after each run and on abort; [0, 10] s
    max_run_s: 600.0  # longest run (ramp + pre-roll + record) a goal may ask; [0.001, 86400] s
