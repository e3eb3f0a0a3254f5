# Design inverse example: copy-paper strips in three-point bending, width free.
# jamming-design inverse --structure config/structures/inverse_example.yaml
fixed:
  modulus: 6.0e9
  poisson: 0.156
  friction: 0.65
  thickness: 1.0e-4     # one layer [m]
  span: 0.13            # [m]
  length: 0.25          # [m]
  support: three_point
  width_min: 0.01       # [m]
  width_max: 0.05       # [m]
targets:
  min_stiffness_ratio: 100     # jammed / unjammed
  min_slip_load: 5.0           # first-slip force [N]
  max_vacuum: 80000.0          # [Pa]
  max_thickness: 0.003         # [m]
