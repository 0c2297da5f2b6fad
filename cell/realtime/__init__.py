"""The cell in wall-clock time: the body-tracker PC's Kinect node and the
real-time run against a UR3 over RTDE with its control-loop statistics."""
