# Rig description for the simulator (nbvs demo --rig-file FILE, nbvs launch --sim --rig-file FILE).
#
# An example of "another rig": NONE of these values are the paper's.  Every section is
# optional; a section left out keeps the values of the params files (config/*.yaml, the
# paper's rig).  SI units, named in every key.  A key the simulator does not know is
# refused (with the keys known there), so a typo never silently runs the paper's rig.
# Numbers such as 1e-8 (which YAML 1.1 reads as text) are accepted.  Schema and ranges:
# config/rigs/README.md.
name: example stiff-lever rig (500 nm sphere on a 0.33 MPa gel)

# z axis of the piezo scanner: G(s) = G_dc sum_i g_i w_i^2 / (s^2 + 2 zeta_i w_i s + w_i^2)
z_dynamics:
  dc_gain_m_per_V: 14.0e-9        # piezo travel per volt after the hysteresis (m/V)
  modes:                          # weights are normalised to sum 1
    - {frequency_Hz: 1650.0, damping_ratio: 0.55, weight: 0.92}   # main, well damped
    - {frequency_Hz: 3600.0, damping_ratio: 0.05, weight: 0.04}   # in-band resonance
    - {frequency_Hz: 8200.0, damping_ratio: 0.04, weight: 0.04}   # above the 4.5 kHz band

# Prandtl-Ishlinskii piezo hysteresis: thresholds r_j (V, increasing) and weights w_j
# (sum w_j = slope of a branch; 1 keeps the DC gain).  A moderate loop.
hysteresis:
  thresholds_V: [0.0, 0.4, 0.8, 1.2, 1.6]
  weights: [0.80, 0.05, 0.05, 0.05, 0.05]

# Hard reference: contact stiffness k_h in series with the lever (0 = ideally rigid).
hard_reference:
  stiffness_N_per_m: 1000.0

# The cantilever as it really is (the simulated lab calibrates it exactly, unless the
# calibration section below says otherwise).
cantilever:
  spring_constant_N_per_m: 0.2    # K_t
  sensitivity_m_per_V: 60.0e-9    # C_t, deflection per photodiode volt

# A stiffer lever deflects less per newton (3 nN is 15 nm here, 46 nm on the paper's rig):
# this rig pairs it with a low-noise photodiode (9 pm rms of deflection per sample).
noise:
  photodiode_V_rms: 0.15e-3

# The soft sample: creep compliance J(t) = J0 + sum J_i exp(-t / tau_i) and Poisson ratio.
sample:
  prony:
    J0_per_Pa: 3.0e-6
    J_per_Pa: [-0.55e-6, -0.45e-6, -0.40e-6, -0.50e-6]
    tau_s: [8.0e-5, 7.0e-4, 4.0e-3, 2.0e-2]
  poisson_ratio: 0.45

# The tip: kind paraboloid (tip_radius_m), cone (half_angle_deg) or flat (punch_radius_m).
# At the default 3 nN preload this tip indents ~39 nm = 0.08 R: inside Hertz (h/R < 0.1).
indenter:
  kind: paraboloid
  tip_radius_m: 500.0e-9

# Drive limits for this rig: the preload needs ~4 V here (20 V on the paper's rig), so the
# static hold staircase stops at 10 V to have steps near the preload.
drive:
  hold_max_V: 10.0

# What the lab *believes*, when it differs from the truth above (simulated miscalibration):
# calibration:
#   spring_constant_N_per_m: 0.21
#   sensitivity_m_per_V: 62.0e-9
#   tip_radius_m: 480.0e-9
