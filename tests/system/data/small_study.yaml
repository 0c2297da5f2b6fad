# A small study for the tests: 4 short trials over a 2-cell grid.
scenario: ../../../diagrams/responsive.yaml
trials: 4
seed: 5
cycles: 1
duration: 4.0
randomize:
- field: operator.stature
  distribution: normal
  mean: 1.75
  std: 0.1
  low: 1.6
  high: 1.9
- field: operator.peak_hand_speed
  distribution: uniform
  low: 1.0
  high: 2.0
grid:
- field: avoidance.rho
  values: ["0.4", "0.3"]
