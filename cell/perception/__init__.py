"""Movement acquisition (Figure 8, upper part): the two Kinect v2 sensors, the
skeleton fusion on the master PC, the human-motion filter, the extrinsic
calibration, and body frames over the network from sensors on other PCs."""
