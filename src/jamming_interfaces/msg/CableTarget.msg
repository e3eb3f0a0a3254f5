# A streaming target for one finger's turnbuckle (topic interface; the action MoveCable waits).

uint8 MODE_TRAVEL=0     # go to target_travel_m
uint8 MODE_TENSION=1    # regulate the cable tension to target_tension_n
uint8 MODE_STOP=2       # stop at once and hold the cable where it is (targets ignored)
uint8 MODE_IDLE=3       # disarm the axis: IDLE, no torque (targets ignored)

string finger
uint8 mode
float64 target_travel_m     # m from home, within the configured travel limits
float64 target_tension_n    # N, within [0, max tension]
float64 max_speed_m_s       # cable speed limit for this move, m/s (0 = configured default)

# Sender's clock when the command was sent (ROS time, UNIX epoch). The drivers refuse a command
# older than their command_max_age_s (a message DDS resent after a network outage); zero means
# unstamped (a hand-typed `ros2 ... call`), accepted unless the driver requires stamps.
builtin_interfaces/Time stamp
