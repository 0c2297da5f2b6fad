# The paper's responsive cell over randomized operators, in each safety
# mode, 500 trials each: `hrc-cell study studies/paper.yaml` (README,
# "Studies").
scenario: ../diagrams/responsive.yaml
trials: 1500
seed: 2021
cycles: 1
# SSM trials crawl (README, "Speed and separation monitoring"): each trial
# ends after 150 s of simulated time, with the cycle or without it.
duration: 150.0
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
- field: safety.mode
  values: [paper, ssm, pfl]
  # The shield as diagrams/pfl.yaml runs it (docs/safety.md): its
  # braking, speed policy, look-ahead, force limit and the Kinects' gaze.
  implies:
    pfl: [robot.speedj_acceleration=12, safety.stop_delay=0.028,
          safety.speed_policy=measured, safety.lookahead_periods=1,
          robot.force_limit=50, "kinects.0.look_at=[0.55, 0.0, 0.4]",
          "kinects.1.look_at=[0.55, 0.0, 0.4]"]
