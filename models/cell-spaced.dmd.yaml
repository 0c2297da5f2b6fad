# The paper's cell (cell.dmd.yaml, unchanged) with the table 0.3 m deeper on
# the operator's side, for an operator who works 0.2 m farther from the
# robot (diagrams/ssm-spaced.yaml). The robot, the stations and the cubes
# are where they are in the paper's cell.
directives:
- add_directives:
    file: package://hrc_cell/cell.dmd.yaml
- add_model:
    name: bench_extension
    file: package://hrc_cell/bench_extension.urdf
- add_weld:
    parent: world
    child: bench_extension::top
    X_PC: {translation: [0.65, 0.0, 0.0]}
