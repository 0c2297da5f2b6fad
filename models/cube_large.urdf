<?xml version="1.0"?>
<!-- The large cube of the tower: edge 0.05 m. Visual only (the cube inventory is
     state of the task sequencer, not contact physics). Frames "bottom" and "top"
     are the centres of its bottom and top faces. -->
<robot name="cube_large">
  <link name="body">
    <visual name="body_visual">
      <origin xyz="0 0 0.025"/>
      <geometry><box size="0.05 0.05 0.05"/></geometry>
      <material><color rgba="0.85 0.2 0.2 1"/></material>
    </visual>
  </link>
  <frame name="bottom" link="body" xyz="0 0 0" rpy="0 0 0"/>
  <frame name="top" link="body" xyz="0 0 0.05" rpy="0 0 0"/>
</robot>
