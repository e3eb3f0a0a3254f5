# The paper's 20-layer copy-paper strip in three-point bending (Figure 3). SI units.
# jamming-design predict --structure config/structures/copy_paper_n20.yaml
kind: many_layer
layers: 20
width: 0.05            # [m]
thickness: 1.0e-4      # one layer [m]
span: 0.13             # support distance [m]
length: 0.25           # strip length [m]
support: three_point
modulus: 6.0e9         # [Pa]
poisson: 0.156
friction: 0.65
vacuum: 71100.0        # [Pa]
plane_strain: true
deflection_max: 0.008  # [m], for the idealized load at the end of the test
