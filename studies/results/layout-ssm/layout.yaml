# A layout search of the paper's cell under pure ISO speed and separation monitoring (diagrams/ssm.yaml: speed_policy iso). The question (issue of the layout search): does any layout within these bounds finish its cycle in at most 124 s with no contact above the Annex A limits? A front that shows none does is an answer too.
# Run: hrc-cell layout studies/layout-ssm.yaml; then --validate 50
# (docs/layout.md). Coordinates are the table's frame (the paper's W, the
# robot's base at its origin) [m]; every bound holds the paper's layout,
# which the search evaluates first.
scenario: ../diagrams/ssm.yaml
candidates: 40
sampler: nsga2
seed: 1
variables:
# The collaborative stations: a row along y on the operator's side, as far
# out as the UR3 holds the gripper vertical (x about 0.36 m at most).
- {name: station_A.x, low: 0.22, high: 0.36}
- {name: station_A.y, low: 0.06, high: 0.22}
- {name: station_B.x, low: 0.22, high: 0.36}
- {name: station_B.y, low: -0.06, high: 0.06}
- {name: station_C.x, low: 0.22, high: 0.36}
- {name: station_C.y, low: -0.22, high: -0.06}
# The operator's pelvis: from the table edge to a long reach back.
- {name: operator.x, low: 0.75, high: 1.05}
- {name: operator.y, low: -0.1, high: 0.1}
# The robot's base on the table.
- {name: robot.x, low: -0.1, high: 0.1}
- {name: robot.y, low: -0.1, high: 0.1}
# Each Kinect along the bench.
- {name: kinect.master.y, low: 0.6, high: 1.2}
- {name: kinect.slave.y, low: -1.2, high: -0.6}
# Under SSM the arm stops rather than touch, so the contact rate is 0 for
# nearly every layout and a cycle unfinished counts as the duration: the
# share of the time the arm moved tells such layouts apart (else they
# would all tie on the front).
objectives:
- metric: mean_cycle_time
- metric: moving_share
- metric: contacts_above_limits_rate
# The operators of studies/paper.yaml, 6 per candidate (the same six for
# every candidate).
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
