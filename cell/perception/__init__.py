"""Movement acquisition (Figure 8, upper part): the two Kinect v2 sensors, the
skeleton fusion on the master PC, the human-motion filter, and the extrinsic
calibration."""
