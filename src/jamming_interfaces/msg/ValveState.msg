# One line of the valve manifold, read back from the relay board (never assumed).

std_msgs/Header header
string line            # line name, e.g. "actuator"
uint8 state            # LineState.VALVE_* constant derived from the two read-back channels
bool inlet_open        # inlet valve (source to chamber) energised
bool exhaust_open      # exhaust valve (chamber to atmosphere) energised
uint8 inlet_channel    # relay channel of the inlet valve on the board
uint8 exhaust_channel  # relay channel of the exhaust valve on the board
float64 chamber_pressure_pa   # gauge Pa from the line's own chamber sensor (negative = vacuum)
bool chamber_pressure_valid   # false: no sensor on this line, or its last reading failed
