# A heterogeneous simulated sample for `nbvs map --sample` (sim_plant's sample_map_file).
# Coordinates are in the stage frame (m); the soft sample sits around stage x = 0 (the hard
# reference from x = 2.5 mm on). A material is a Prony creep series J(t) = J0 + sum J_i
# exp(-t/tau_i) (1/Pa, s). Regions are painted over the background in order: later ones win;
# a point on a shape's edge is inside it. Keys: background {name?, prony}; regions: a list of
# {shape: circle, center_m: [x, y], radius_m, name?, prony} or
# {shape: rectangle, min_m: [x, y], max_m: [x, y], name?, prony}. Unknown keys are refused.
background:
  name: matrix  # the paper's Table II average: 1/J(0) = 617 kPa, 1/J0 = 110 kPa
  prony: {j0_per_pa: 9.11e-6, j_per_pa: [-2.37e-6, -1.51e-6, -1.53e-6, -2.08e-6], tau_s: [5.08e-5, 4.65e-4, 2.9e-3, 2.53e-2]}
regions:
  - shape: circle  # a stiffer inclusion, 1.2 um across, at the sample origin
    name: inclusion  # 1/J(0) = 1.79 MPa, 1/J0 = 385 kPa
    center_m: [0.0, 0.0]
    radius_m: 6.0e-7
    prony: {j0_per_pa: 2.6e-6, j_per_pa: [-0.68e-6, -0.43e-6, -0.44e-6, -0.49e-6], tau_s: [5.08e-5, 4.65e-4, 2.9e-3, 2.53e-2]}
