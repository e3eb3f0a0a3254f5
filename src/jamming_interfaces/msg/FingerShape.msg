# Simulation ground truth for one finger (namespace sim/): its planar shape and curvature.

std_msgs/Header header
string finger
float64[] arc_length_m        # sample positions along the finger, m from the base
float64[] curvature_1_m       # curvature at each sample, 1/m
geometry_msgs/Point[] points  # planar shape in the finger base frame (x along the finger), m
geometry_msgs/Pose tip        # fingertip pose in the finger base frame
float64 end_moment_nm         # end moment applied by the cable, N m
float64 discreteness          # max curvature / mean curvature (1 = uniform bending)
