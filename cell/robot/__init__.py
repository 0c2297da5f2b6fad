"""The UR3 side (Figure 8, lower part): the cell's models and layout, the arm's
kinematics and control points, the simulated UR3 station with its speedj
servo, the measured stopping behaviour, and the real robot's path: the RTDE
station (ur_rtde), UR's RTDE protocol and the UR3 emulator that speaks it."""
