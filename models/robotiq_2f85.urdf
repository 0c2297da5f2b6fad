<?xml version="1.0"?>
<!-- Robotiq 2F-85 approximation: 0.9 kg (the PickNik/Menagerie models sum to
     0.90-0.92 kg), a coupling + body capsule and two finger capsules. The
     fingers are drawn open; their opening is state of the cell's Gripper
     system, not joints of the plant. Frame "tcp" is the centre between the
     finger pads, 0.142 m along the flange z axis (coupling 7 mm + body;
     pads span 0.123-0.160 m from the mounting face in the Menagerie model). -->
<robot name="robotiq_2f85">
  <link name="gripper_base">
    <inertial>
      <origin xyz="0 0 0.06"/>
      <mass value="0.9"/>
      <inertia ixx="0.0014" ixy="0" ixz="0" iyy="0.0014" iyz="0" izz="0.0007"/>
    </inertial>
    <visual name="body_visual">
      <origin xyz="0 0 0.06"/>
      <geometry><capsule radius="0.035" length="0.06"/></geometry>
      <material><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <collision name="body_collision">
      <origin xyz="0 0 0.06"/>
      <geometry><capsule radius="0.035" length="0.06"/></geometry>
    </collision>
    <visual name="finger_left_visual">
      <origin xyz="0 0.03 0.135"/>
      <geometry><capsule radius="0.011" length="0.03"/></geometry>
      <material><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
    <collision name="finger_left_collision">
      <origin xyz="0 0.03 0.135"/>
      <geometry><capsule radius="0.011" length="0.03"/></geometry>
    </collision>
    <visual name="finger_right_visual">
      <origin xyz="0 -0.03 0.135"/>
      <geometry><capsule radius="0.011" length="0.03"/></geometry>
      <material><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
    <collision name="finger_right_collision">
      <origin xyz="0 -0.03 0.135"/>
      <geometry><capsule radius="0.011" length="0.03"/></geometry>
    </collision>
  </link>
  <frame name="tcp" link="gripper_base" xyz="0 0 0.142" rpy="0 0 0"/>
</robot>
