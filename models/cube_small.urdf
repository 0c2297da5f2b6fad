<?xml version="1.0"?>
<!-- The small cube of the tower: edge 0.03 m. Visual only (the cube inventory is
     state of the task sequencer, not contact physics). Frames "bottom" and "top"
     are the centres of its bottom and top faces. -->
<robot name="cube_small">
  <link name="body">
    <visual name="body_visual">
      <origin xyz="0 0 0.015"/>
      <geometry><box size="0.03 0.03 0.03"/></geometry>
      <material><color rgba="0.95 0.8 0.2 1"/></material>
    </visual>
  </link>
  <frame name="bottom" link="body" xyz="0 0 0" rpy="0 0 0"/>
  <frame name="top" link="body" xyz="0 0 0.03" rpy="0 0 0"/>
</robot>
