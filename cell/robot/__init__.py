"""The UR3 side (Figure 8, lower part): the cell's models and layout, the arm's
kinematics and control points, the simulated UR3 station with its speedj
servo, and the measured stopping behaviour."""
