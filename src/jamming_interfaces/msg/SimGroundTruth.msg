# Simulation ground truth (namespace sim/): what the physical model says, not what sensors say.

std_msgs/Header header
string[] line_names
float64[] chamber_pressures_pa      # ABSOLUTE chamber pressure per line, Pa
float64 ambient_pressure_pa         # absolute ambient pressure, Pa
FingerShape[] fingers
uint8[] slip_regimes                # FingerState.REGIME_* per finger
float64[] predicted_bending_stiffness_nm2  # per finger, N m^2
float64[] contact_forces_n          # normal contact force per finger on the object, N
bool grasp_held                     # the object holds against the configured perturbation
float64 holding_force_n             # largest perturbation force the grasp resists, N
geometry_msgs/Point object_position # object centre in the grasper frame, m
float64 object_diameter_m
float64 actuator_bend_angle_rad     # shape-lock actuator bending angle, rad
float64 shape_retention_r2          # R^2 between the pressurized arc and the present arc
float64 real_time_factor            # simulated seconds per wall-clock second
