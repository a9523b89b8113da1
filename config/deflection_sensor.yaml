# deflection_sensor parameters, SI units; defaults are the paper's rig.
deflection_sensor:
  ros__parameters:
    spring_constant_n_per_m: 0.065  # cantilever stiffness K_t (thermal-noise calibration); [0.0001, 1000] N/m
    sensitivity_m_per_v: 8.5e-08  # deflection sensitivity C_t (from a force curve on the hard reference); [1e-12, 0.001] m/V
    spring_constant_stderr_n_per_m: 0.0  # standard error of K_t for the uncertainty budget (0 = unknown); [0, 1000] N/m
    sensitivity_stderr_m_per_v: 0.0  # standard error of C_t for the uncertainty budget (0 = unknown); [0, 0.001] m/V
