"""The cell's clocks in one place: the Kinect frame rate, the control rate
and the UR controller's servo periods. Every periodic event of the cell is
declared with one of these (or a scenario field defaulting to one)."""

# Kinect v2 body frames: 30 Hz.
KINECT_PERIOD = 1.0 / 30.0
# The potential-field controller, the task, the operator model, the
# gripper and the monitor: 62.5 Hz, two CB3 servo cycles of 8 ms.
CONTROL_PERIOD = 0.016
# The UR controller's servo period, the simulated plant's time step: 8 ms
# on the CB3 (125 Hz, the paper's UR3), 2 ms on an e-Series (500 Hz).
CB3_SERVO_PERIOD = 0.008
E_SERIES_SERVO_PERIOD = 0.002
