# The robot's base turned on the paper's table under the shield
# (diagrams/pfl.yaml), nothing else moved: what the yaw alone buys in cycle
# time, and what it costs the two Kinects' view of the hands.
# Run: hrc-cell layout studies/layout-yaw.yaml; then --validate 50
# (docs/layout.md). The yaw turns the table, the operator and the Kinects
# the other way about the base in the robot's frame; the stations' plates
# stay square to the robot.
scenario: ../diagrams/pfl.yaml
candidates: 12
sampler: nsga2
seed: 1
variables:
- {name: robot.yaw, low: -30.0, high: 30.0}
objectives:
- metric: mean_cycle_time
- metric: hands_tracked_share
# The operators of studies/paper.yaml and studies/layout-pfl.yaml, 6 per
# candidate (the same six for every candidate).
operators:
  trials: 6
  seed: 2021
  cycles: 1
  duration: 150.0
  randomize:
  - {field: operator.stature, distribution: uniform, low: 1.55, high: 1.95}
  - {field: operator.duration_jitter, distribution: choice, values: ["0.15"]}
  - {field: operator.peak_hand_speed, distribution: uniform, low: 0.8, high: 2.0}
  - {field: operator.target_jitter, distribution: uniform, low: 0.0, high: 0.03}
  - {field: operator.random_intrusions.rate_per_minute, distribution: uniform, low: 0.0, high: 6.0}
