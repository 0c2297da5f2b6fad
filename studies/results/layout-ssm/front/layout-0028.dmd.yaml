directives:
- add_model: {file: 'package://hrc_cell/table.urdf', name: table}
- add_weld:
    X_PC:
      translation: [-0.033846578690636925, -0.02473444141112177, 0.0]
    child: table::top
    parent: world
- add_model: {file: 'package://hrc_cell/ur3.urdf', name: ur3}
- add_weld:
    X_PC:
      translation: [0.0, 0.0, 0.0]
    child: ur3::base_link
    parent: world
- add_model: {file: 'package://hrc_cell/robotiq_2f85.urdf', name: gripper}
- add_weld:
    X_PC:
      translation: [0.0, 0.0, 0.0]
    child: gripper::gripper_base
    parent: ur3::tool0
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_a}
- add_weld:
    X_PC:
      translation: [-0.013846578690636924, -0.2947344414111218, 0.0]
    child: station_a::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_b}
- add_weld:
    X_PC:
      translation: [-0.13384657869063693, -0.2747344414111218, 0.0]
    child: station_b::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_c}
- add_weld:
    X_PC:
      translation: [-0.23384657869063694, -0.19473444141112178, 0.0]
    child: station_c::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_A}
- add_weld:
    X_PC:
      translation: [0.20565210992446928, 0.16444816478240204, 0.0]
    child: station_A::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_B}
- add_weld:
    X_PC:
      translation: [0.24182817848733776, 0.03389949711837209, 0.0]
    child: station_B::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_C}
- add_weld:
    X_PC:
      translation: [0.2673177520037746, -0.11711223277775112, 0.0]
    child: station_C::plate
    parent: world
- add_model: {file: 'package://hrc_cell/cube_large.urdf', name: cube_A}
- add_weld:
    X_PC:
      translation: [0.0, 0.0, 0.0]
    child: cube_A::body
    parent: station_A::slot
- add_model: {file: 'package://hrc_cell/cube_medium.urdf', name: cube_B}
- add_weld:
    X_PC:
      translation: [0.0, 0.0, 0.0]
    child: cube_B::body
    parent: station_B::slot
- add_model: {file: 'package://hrc_cell/cube_small.urdf', name: cube_C}
- add_weld:
    X_PC:
      translation: [0.0, 0.0, 0.0]
    child: cube_C::body
    parent: station_C::slot
