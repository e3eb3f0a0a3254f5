# Every line of one valve manifold, read back from the board in one sweep.

std_msgs/Header header
ValveState[] lines
Connection connection    # connection of the relay board
