# The paper's two-layer case study (Figure 2, SI Figure S2). SI units throughout.
# jamming-design predict --structure config/structures/paper_case_study.yaml
kind: two_layer
width: 0.05          # b [m]
thickness: 1.0e-4    # h of one layer [m]
length: 0.25         # L [m]
modulus: 6.0e12      # E [Pa], deliberately unrealistic so slip shows at moderate deflection
poisson: 0.156
friction: 0.65
vacuum: 101000.0     # P [Pa]
plane_strain: true   # use E / (1 - nu^2), as the paper does (b >> h)
loads:
  max: 7.0           # [N/m]
  increments: 100
