<?xml version="1.0"?>
<!-- The medium cube of the tower: edge 0.04 m. Visual only (the cube inventory is
     state of the task sequencer, not contact physics). Frames "bottom" and "top"
     are the centres of its bottom and top faces. -->
<robot name="cube_medium">
  <link name="body">
    <visual name="body_visual">
      <origin xyz="0 0 0.02"/>
      <geometry><box size="0.04 0.04 0.04"/></geometry>
      <material><color rgba="0.2 0.6 0.85 1"/></material>
    </visual>
  </link>
  <frame name="bottom" link="body" xyz="0 0 0" rpy="0 0 0"/>
  <frame name="top" link="body" xyz="0 0 0.04" rpy="0 0 0"/>
</robot>
