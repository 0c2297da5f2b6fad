# The paper's responsive cell (paper safety mode) over the avoidance
# parameters of equation (1): the reference distance rho against the
# largest repulsive speed V_MAX, with the operators of studies/paper.yaml.
# Its Pareto figure is cycle time against safety margin across the grid:
# `hrc-cell study studies/avoidance-grid.yaml` (README, "Studies").
scenario: ../diagrams/responsive.yaml
trials: 80
seed: 2022
cycles: 1
# A large rho may hold the arm back for long: end a trial after 180 s.
duration: 180.0
randomize:
- field: operator.stature                 # ISO 7250: about 5th-95th %
  distribution: uniform
  low: 1.55
  high: 1.95
- field: operator.duration_jitter         # each phase +/- 15 %
  distribution: choice
  values: ["0.15"]
- field: operator.peak_hand_speed         # [m/s]
  distribution: uniform
  low: 0.8
  high: 2.0
- field: operator.target_jitter           # [m] per axis
  distribution: uniform
  low: 0.0
  high: 0.03
- field: operator.random_intrusions.rate_per_minute
  distribution: uniform
  low: 0.0
  high: 6.0
grid:
- field: avoidance.rho                    # [m], the paper: 0.4
  values: ["0.3", "0.4", "0.5", "0.6"]
- field: avoidance.v_max                  # [m/s], the paper: 0.3
  values: ["0.3", "0.6"]
