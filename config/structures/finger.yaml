# The paper's variable-kinematics finger (Figure 5). SI units.
# jamming-design finger --structure config/structures/finger.yaml --out /tmp/finger
kind: finger
length: 0.15               # [m]
width: 0.02                # [m]
substrate_thickness: 0.005 # [m], the paper's geometric-mean sizing gives 5.0 mm
substrate_modulus: 19.1e6  # PDMS (Sylgard 184) [Pa]
substrate_poisson: 0.49
cable_arm: 0.0025          # [m], ASSUMED: the paper does not give the channel position
plane_strain: false        # the paper sized the substrate with plain E I
stacks:
  count: 3
  gap: 0.001               # [m]
  layers: 20
  layer_thickness: 1.0e-4  # [m]
  modulus: 6.0e9           # copy paper [Pa]
  poisson: 0.156
  friction: 0.65
vacuum: 71100.0            # vacuum-on level [Pa]
moment: 0.05               # end moment [N m]
