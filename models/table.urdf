<?xml version="1.0"?>
<!-- The assembly table. Its top is the plane z = 0 of the world frame (the
     robot mounting surface); the robot base stands on it. 1.0 m along x
     (robot toward operator) by 1.2 m along y; the operator stands beyond
     its far edge at x = 0.65 m. -->
<robot name="table">
  <link name="top">
    <visual name="top_visual">
      <origin xyz="0.15 0 -0.02"/>
      <geometry><box size="1.0 1.2 0.04"/></geometry>
      <material><color rgba="0.76 0.64 0.48 1"/></material>
    </visual>
    <collision name="top_collision">
      <origin xyz="0.15 0 -0.02"/>
      <geometry><box size="1.0 1.2 0.04"/></geometry>
    </collision>
  </link>
</robot>
