directives:
- add_model: {file: 'package://hrc_cell/table.urdf', name: table}
- add_weld:
    X_PC:
      translation: [-0.07666121824116198, -0.02473444141112177, 0.0]
    child: table::top
    parent: world
- add_model: {file: 'package://hrc_cell/ur3.urdf', name: ur3}
- add_weld: {child: 'ur3::base_link', parent: world}
- add_model: {file: 'package://hrc_cell/robotiq_2f85.urdf', name: gripper}
- add_weld: {child: 'gripper::gripper_base', parent: 'ur3::tool0'}
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_a}
- add_weld:
    X_PC:
      translation: [-0.05666121824116198, -0.2947344414111218, 0.0]
    child: station_a::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_b}
- add_weld:
    X_PC:
      translation: [-0.176661218241162, -0.2747344414111218, 0.0]
    child: station_b::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_c}
- add_weld:
    X_PC:
      translation: [-0.27666121824116197, -0.19473444141112178, 0.0]
    child: station_c::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_A}
- add_weld:
    X_PC:
      translation: [0.16283747037394422, 0.1588140433157977, 0.0]
    child: station_A::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_B}
- add_weld:
    X_PC:
      translation: [0.1990135389368127, -0.06489193775708983, 0.0]
    child: station_B::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_C}
- add_weld:
    X_PC:
      translation: [0.1452920019754216, -0.2072365076316945, 0.0]
    child: station_C::plate
    parent: world
- add_model: {file: 'package://hrc_cell/cube_large.urdf', name: cube_A}
- add_weld: {child: 'cube_A::body', parent: 'station_A::slot'}
- add_model: {file: 'package://hrc_cell/cube_medium.urdf', name: cube_B}
- add_weld: {child: 'cube_B::body', parent: 'station_B::slot'}
- add_model: {file: 'package://hrc_cell/cube_small.urdf', name: cube_C}
- add_weld: {child: 'cube_C::body', parent: 'station_C::slot'}
