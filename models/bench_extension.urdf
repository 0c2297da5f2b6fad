<?xml version="1.0"?>
<!-- A 0.3 m extension of the assembly table on the operator's side
     (x = 0.65 to 0.95 m, top at z = 0), for layouts where the operator works
     farther from the robot (models/cell-spaced.dmd.yaml). Visual only: the
     UR3's 0.5 m reach ends short of it, so a collision shape would only add
     contact work. -->
<robot name="bench_extension">
  <link name="top">
    <visual name="top_visual">
      <origin xyz="0.15 0 -0.02"/>
      <geometry><box size="0.3 1.2 0.04"/></geometry>
      <material><color rgba="0.70 0.58 0.43 1"/></material>
    </visual>
  </link>
</robot>
