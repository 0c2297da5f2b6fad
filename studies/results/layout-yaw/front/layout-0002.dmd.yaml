directives:
- add_model: {file: 'package://hrc_cell/table.urdf', name: table}
- add_weld:
    X_PC:
      rotation: !Rpy
        deg: [0.0, -0.0, -13.219469606529486]
      translation: [0.0, 0.0, 0.0]
    child: table::top
    parent: world
- add_model: {file: 'package://hrc_cell/ur3.urdf', name: ur3}
- add_weld: {child: 'ur3::base_link', parent: world}
- add_model: {file: 'package://hrc_cell/robotiq_2f85.urdf', name: gripper}
- add_weld: {child: 'gripper::gripper_base', parent: 'ur3::tool0'}
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_a}
- add_weld:
    X_PC:
      translation: [-0.04227403061459145, -0.2674189715326805, 0.0]
    child: station_a::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_b}
- add_weld:
    X_PC:
      translation: [-0.15452054698910664, -0.22050714400714388, 0.0]
    child: station_b::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_c}
- add_weld:
    X_PC:
      translation: [-0.23357613709041258, -0.11975887516973757, 0.0]
    child: station_c::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_A}
- add_weld:
    X_PC:
      translation: [0.3194921778178822, 0.048215643863654, 0.0]
    child: station_A::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_B}
- add_weld:
    X_PC:
      translation: [0.2920503753132274, -0.06860450626163697, 0.0]
    child: station_B::plate
    parent: world
- add_model: {file: 'package://hrc_cell/station.urdf', name: station_C}
- add_weld:
    X_PC:
      translation: [0.26460857280857264, -0.18542465638692796, 0.0]
    child: station_C::plate
    parent: world
- add_model: {file: 'package://hrc_cell/cube_large.urdf', name: cube_A}
- add_weld: {child: 'cube_A::body', parent: 'station_A::slot'}
- add_model: {file: 'package://hrc_cell/cube_medium.urdf', name: cube_B}
- add_weld: {child: 'cube_B::body', parent: 'station_B::slot'}
- add_model: {file: 'package://hrc_cell/cube_small.urdf', name: cube_C}
- add_weld: {child: 'cube_C::body', parent: 'station_C::slot'}
