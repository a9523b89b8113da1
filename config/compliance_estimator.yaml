# compliance_estimator parameters, SI units; defaults are the paper's rig.
compliance_estimator:
  ros__parameters:
    indenter: paraboloid  # contact geometry: paraboloid (spherical tip, h^3/2), cone (h^2), flat punch (h); one of 'paraboloid', 'cone', 'flat'
    tip_radius_m: 5.7e-08  # paraboloid tip radius R (Eq. 9); [1e-10, 0.001] m
    half_angle_deg: 70.0  # cone half-angle (axis to flank), indenter cone; [0.1, 89.9] deg
    punch_radius_m: 1e-07  # flat punch radius a, indenter flat; [1e-10, 0.001] m
    poisson_ratio: 0.5  # sample Poisson ratio nu (Eq. 9); [-0.99, 0.5]
    spring_constant_n_per_m: 0.065  # cantilever stiffness K_t (thermal-noise calibration) the deflection sensor uses (for the uncertainty budget); [0.0001, 1000] N/m
    sensitivity_m_per_v: 8.5e-08  # deflection sensitivity C_t (from a force curve on the hard reference) the deflection sensor uses (for the uncertainty budget); [1e-12, 0.001] m/V
    spring_constant_stderr_n_per_m: 0.0  # standard error of K_t for the uncertainty budget (0 = unknown); [0, 1000] N/m
    sensitivity_stderr_m_per_v: 0.0  # standard error of C_t for the uncertainty budget (0 = unknown); [0, 0.001] m/V
    tip_radius_stderr_m: 0.0  # standard error of the tip radius for the uncertainty budget (0 = unknown); [0, 0.001] m
    poisson_ratio_stderr: 0.0  # standard error of nu for the uncertainty budget (0 = unknown); [0, 1]
    cutoff_hz: 4500.0  # upper end of the fitted band; [1, 1e+07] Hz
    bins_per_decade: 20.0  # log bins of the spectrum; [1, 1000]
    max_order: 6  # largest Prony order tried by BIC; [1, 12]
    static_indentation: given  # absolute indentation ('given') or solve the static offset from the DC identity; one of 'given', 'self_consistent'
    keep_runs: 24  # runs kept in memory; [2, 1000]
