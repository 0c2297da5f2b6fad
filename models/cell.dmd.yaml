# The paper's cell (Scimmi et al. 2021, Figures 2 and 5), as Drake model
# directives. World frame W = the UR3 base frame: origin on the table top at
# the robot's base axis, z up, +x from the robot toward the operator.
#
# Layout choices (the paper gives no coordinates): every station lies
# between 0.22 m and 0.33 m from the base axis, where the UR3 (reach 0.5 m
# from the shoulder) can hold the gripper vertical both at the z = 0.3 m
# path plane and at the grasp height. The collaborative stations A, B, C
# are one row along y at x = 0.30 m, the operator's side; C is the one
# nearest the pick zone, so the robot enters through p_C and runs
# p_C -> p_B -> p_A (Figure 5). The pick zone (a, b, c) is on the robot's
# -y side, away from the operator.
directives:
- add_model:
    name: table
    file: package://hrc_cell/table.urdf
- add_weld:
    parent: world
    child: table::top
- add_model:
    name: ur3
    file: package://hrc_cell/ur3.urdf
- add_weld:
    parent: world
    child: ur3::base_link
- add_model:
    name: gripper
    file: package://hrc_cell/robotiq_2f85.urdf
- add_weld:
    parent: ur3::tool0
    child: gripper::gripper_base
- add_model: {name: station_a, file: package://hrc_cell/station.urdf}
- add_weld:
    parent: world
    child: station_a::plate
    X_PC: {translation: [0.02, -0.27, 0.0]}
- add_model: {name: station_b, file: package://hrc_cell/station.urdf}
- add_weld:
    parent: world
    child: station_b::plate
    X_PC: {translation: [-0.1, -0.25, 0.0]}
- add_model: {name: station_c, file: package://hrc_cell/station.urdf}
- add_weld:
    parent: world
    child: station_c::plate
    X_PC: {translation: [-0.2, -0.17, 0.0]}
- add_model: {name: station_A, file: package://hrc_cell/station.urdf}
- add_weld:
    parent: world
    child: station_A::plate
    X_PC: {translation: [0.3, 0.12, 0.0]}
- add_model: {name: station_B, file: package://hrc_cell/station.urdf}
- add_weld:
    parent: world
    child: station_B::plate
    X_PC: {translation: [0.3, 0.0, 0.0]}
- add_model: {name: station_C, file: package://hrc_cell/station.urdf}
- add_weld:
    parent: world
    child: station_C::plate
    X_PC: {translation: [0.3, -0.12, 0.0]}
# The tower's cubes, largest at A. Drawn at their collaborative stations;
# the task sequencer keeps the inventory of which station holds a cube.
- add_model: {name: cube_A, file: package://hrc_cell/cube_large.urdf}
- add_weld:
    parent: station_A::slot
    child: cube_A::body
- add_model: {name: cube_B, file: package://hrc_cell/cube_medium.urdf}
- add_weld:
    parent: station_B::slot
    child: cube_B::body
- add_model: {name: cube_C, file: package://hrc_cell/cube_small.urdf}
- add_weld:
    parent: station_C::slot
    child: cube_C::body
