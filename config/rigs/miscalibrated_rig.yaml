# A simulated rig whose lab believes the wrong lever: the case for issue 14's force-curve
# sensitivity calibration and thermal tune (nbvs demo --rig-file FILE).  Schema and ranges:
# config/rigs/README.md.  Sections left out keep the paper's rig.
name: miscalibrated lever (true 0.08 N/m, 70 nm/V; believed 0.065 N/m, 85 nm/V)

# The cantilever as it really is (sim_plant).
cantilever:
  spring_constant_N_per_m: 0.08   # true K_t
  sensitivity_m_per_V: 70.0e-9    # true C_t (deflection per photodiode volt)
  resonance_Hz: 30.0e3            # first flexural resonance f0
  quality_factor: 20.0            # Q of the first mode

environment:
  temperature_K: 298.15

# The tip starts 1 um above the surface at 0 V (stage z 0): the session approaches first.
approach:
  start_gap_m: 1.0e-6

# What the lab believes (deflection_sensor): the paper's values, wrong for this lever.
calibration:
  spring_constant_N_per_m: 0.065
  sensitivity_m_per_V: 85.0e-9

# The sample (sim_plant): the paper's Table II average, written out so the file holds the
# truth a test compares with.
sample:
  prony:
    J0_per_Pa: 9.11e-6
    J_per_Pa: [-2.37e-6, -1.51e-6, -1.53e-6, -2.08e-6]
    tau_s: [5.08e-5, 4.65e-4, 2.90e-3, 2.53e-2]
