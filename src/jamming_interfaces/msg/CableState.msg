# One finger's tendon drive: a motorized turnbuckle (ODrive axis) tensioning the finger's cable.

uint8 AXIS_UNDEFINED=0
uint8 AXIS_IDLE=1
uint8 AXIS_CLOSED_LOOP_CONTROL=8

std_msgs/Header header
string finger                  # finger name, e.g. "left"
uint8 node_id                  # ODrive CAN node id
float64 motor_position_rad     # turnbuckle (motor) angle, rad
float64 motor_velocity_rad_s   # turnbuckle angular velocity, rad/s
float64 motor_torque_nm        # estimated motor torque, N m
float64 motor_current_a        # measured Iq, A
float64 cable_travel_m         # cable travel from the home position, m (positive = tensioning)
float64 cable_tension_n        # cable tension estimated from motor torque, N
float64 target_travel_m        # active travel target, m (NaN-free: equals travel when idle)
float64 target_tension_n       # active tension target, N (0 when travel-controlled)
uint8 axis_state               # ODrive axis state (AXIS_* or the raw value)
uint32 axis_error              # ODrive active error bits (0 = none)
string[] errors                # names of the set error bits, e.g. ["CURRENT_LIMIT_VIOLATION"]
bool contact                   # the drive detected contact (torque rise or travel stall)
Connection connection          # CAN connection / heartbeat state of this axis
