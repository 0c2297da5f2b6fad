<?xml version="1.0"?>
<!-- A station: a thin plate on the table where a cube is stored. Frame
     "slot" is the centre of the plate's top face: a cube placed here has its
     bottom face on it. Visual only: the gripper reaches down to it, and a
     collision shape would only add contact work. -->
<robot name="station">
  <link name="plate">
    <visual name="plate_visual">
      <origin xyz="0 0 0.0025"/>
      <geometry><box size="0.08 0.08 0.005"/></geometry>
      <material><color rgba="0.3 0.55 0.3 1"/></material>
    </visual>
  </link>
  <frame name="slot" link="plate" xyz="0 0 0.005" rpy="0 0 0"/>
</robot>
