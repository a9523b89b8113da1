# sim_plant parameters, SI units; defaults are the paper's rig.
sim_plant:
  ros__parameters:
    sample_rate_hz: 50000.0  # DAC/ADC sample rate; [1, 1e+08] Hz
    oversampling: 8  # internal substeps M per sample (>= 8 advised); [1, 1024]
    noise_v_rms: 0.0005  # photodiode noise; [0, 1] V
    seed: 0  # noise seed; [0, 2.14748e+09]
    spring_constant_n_per_m: 0.065  # cantilever stiffness K_t of the simulated rig; [0.0001, 1000] N/m
    sensitivity_m_per_v: 8.5e-08  # photodiode sensitivity C_t of the simulated rig; [1e-12, 0.001] m/V
    indenter: paraboloid  # contact geometry: paraboloid (spherical tip, h^3/2), cone (h^2), flat punch (h); one of 'paraboloid', 'cone', 'flat'
    tip_radius_m: 5.7e-08  # paraboloid tip radius R (Eq. 9); [1e-10, 0.001] m
    half_angle_deg: 70.0  # cone half-angle (axis to flank), indenter cone; [0.1, 89.9] deg
    punch_radius_m: 1e-07  # flat punch radius a, indenter flat; [1e-10, 0.001] m
    poisson_ratio: 0.5  # sample Poisson ratio nu (Eq. 9); [-0.99, 0.5]
    prony_j0_per_pa: 9.11e-06  # sample's relaxed compliance J0; [1e-15, 1] 1/Pa
    prony_j_per_pa: [-2.37e-06, -1.51e-06, -1.53e-06, -2.08e-06]  # sample's Prony J_i; a list in 1/Pa
    prony_tau_s: [5.08e-05, 0.000465, 0.0029, 0.0253]  # sample's retardation times; a list in s
    surface_position_m: 0.0  # piezo travel at first contact; [-0.001, 0.001] m
    z_dc_gain_m_per_v: 1e-08  # z-axis DC gain G_dc (piezo travel per hysteresis-output volt); [1e-12, 0.001] m/V
    z_mode_frequency_hz: [1115.0, 1400.0, 2900.0]  # natural frequency f_i of each z mode (one entry per mode); a list of values in [0.001, 1e+09] Hz
    z_mode_damping_ratio: [0.6, 0.03, 0.03]  # damping ratio zeta_i of each z mode (same length as z_mode_frequency_hz); a list of values in [1e-06, 9.99]
    z_mode_weight: [0.94, 0.03, 0.03]  # relative weight g_i of each z mode, normalised to sum 1 (same length); a list of values in [0, 1e+06]
    hysteresis_thresholds_v: [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]  # Prandtl-Ishlinskii play thresholds r_j (strictly increasing); a list of values in [0, 10000] V
    hysteresis_weights: [0.67, 0.055, 0.055, 0.055, 0.055, 0.055, 0.055]  # Prandtl-Ishlinskii weights w_j, one per threshold (sum = branch slope); a list of values in [0, 1000]
    hard_reference_stiffness_n_per_m: 0.0  # contact stiffness k_h of the hard reference, in series with the lever; 0 = rigid; [0, 1e+12] N/m
    hard_reference_x_m: 0.0025  # stage x from which the hard reference is under the tip (below it: the soft sample); [-1, 1] m
    sample_map_file: ""  # heterogeneous sample: YAML file of materials by stage position (config/samples/); empty = a uniform sample of the prony_* parameters; a string
    initial_surface: soft  # surface under the tip until the stage's position arrives; one of 'soft', 'hard'
    cantilever_resonance_hz: 30000.0  # first flexural resonance f0 of the simulated lever (thermal motion of an acquire); [1, 1e+08] Hz
    cantilever_quality_factor: 20.0  # quality factor Q of the lever's first mode (in the medium); [0.01, 1e+06]
    temperature_k: 298.15  # temperature of the lever (thermal motion); [0.001, 10000] K
    hamaker_constant_j: 0.0  # Hamaker constant of tip and surface: static vdW pull of a free tip; 0 = none; [0, 1e-17] J
    watchdog_s: 3.0  # ramp to 0 V when a run's commands stop this long; [0.05, 600] s
    max_acquire_rate_hz: 2000000.0  # highest sample rate of /nbvs/rig/acquire (the photodiode ADC: a DAQ's AI single-channel rate); [1, 1e+08] Hz
    max_acquire_samples: 2000000  # largest n_samples of /nbvs/rig/acquire (a simulated rig: also the most plant samples it simulates for one record); [1, 1e+08]
    realtime: false  # pace output at the sample rate instead of as fast as possible; true or false
