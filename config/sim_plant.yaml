# sim_plant parameters, SI units; defaults are the paper's rig.
sim_plant:
  ros__parameters:
    sample_rate_hz: 50000.0  # DAC/ADC sample rate; [1, 1e+08] Hz
    oversampling: 8  # internal substeps M per sample (>= 8 advised); [1, 1024]
    noise_v_rms: 0.0005  # photodiode noise; [0, 1] V
    seed: 0  # noise seed; [0, 2.14748e+09]
    spring_constant_n_per_m: 0.065  # cantilever stiffness K_t of the simulated rig; [0.0001, 1000] N/m
    sensitivity_m_per_v: 8.5e-08  # photodiode sensitivity C_t of the simulated rig; [1e-12, 0.001] m/V
    tip_radius_m: 5.7e-08  # tip radius R; [1e-10, 0.001] m
    poisson_ratio: 0.5  # sample Poisson ratio; [-0.99, 0.5]
    prony_j0_per_pa: 9.11e-06  # sample's relaxed compliance J0; [1e-15, 1] 1/Pa
    prony_j_per_pa: [-2.37e-06, -1.51e-06, -1.53e-06, -2.08e-06]  # sample's Prony J_i; a list in 1/Pa
    prony_tau_s: [5.08e-05, 0.000465, 0.0029, 0.0253]  # sample's retardation times; a list in s
    surface_position_m: 0.0  # piezo travel at first contact; [-0.001, 0.001] m
    initial_surface: soft  # surface at start-up; one of 'soft', 'hard'
    realtime: false  # pace output at the sample rate instead of as fast as possible; true or false
    watchdog_s: 3.0  # ramp to 0 V when a run's commands stop this long; [0.05, 600] s
