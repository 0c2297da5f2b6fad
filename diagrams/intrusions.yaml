# The paper's responsive cell (diagrams/responsive.yaml) with an operator
# who does what people do: reaches across the robot's path, toward the
# gripper, leans in over the table and rests a hand in the collaborative
# zone, at hand speeds up to the 2.0 m/s that ISO 13855 assumes. The
# safety layer runs in `paper` mode: the paper's controller alone, with S,
# S_p, the violations and the true contacts counted (the paper's own
# limitation, shown). `--set safety.mode=ssm` runs the same operator
# against speed and separation monitoring.
name: intrusions
description: paper cell, responsive, with intruding operator (paper mode)
collaboration: responsive
seed: 1
cycles: 1
model_directives: package://hrc_cell/cell.dmd.yaml

robot:
  time_step: 0.008            # CB3 servo period (the paper's UR3); 0.002 = e-Series
  speedj_acceleration: 3.0
  kp: [2000, 2000, 1000, 200, 200, 100]
  kd: [100, 100, 50, 10, 10, 5]

operator:
  stature: 1.75
  position: [0.82, 0.0]
  floor_z: -0.9
  durations:
    take_A: 2.0
    glue_A: 12.5
    take_B: 2.0
    prepare_AB: 31.0
    take_C: 2.0
    assemble: 30.0
    check_deliver: 32.5
  peak_hand_speed: 1.3
  work_right: [0.6, 0.12, 0.1]
  work_left: [0.6, -0.12, 0.1]
  start_delay: 0.5
  duration_jitter: 0.02
  hand_speed_jitter: 0.1
  target_jitter: 0.01
  # Planned intrusions, timed against the robot's first cycle: toward the
  # gripper while it carries cube a to A (13 s), across the path while it
  # crosses p_B (17.5 s), a hand resting in the zone (35 s), leaning in
  # (48 s), and one more reach for the gripper while it places c at C
  # (75 s). All at 2.0 m/s peak.
  intrusions:
  - {kind: reach_gripper, time: 13.0, peak_hand_speed: 2.0, hold: 0.3}
  - {kind: reach_across, time: 17.5, peak_hand_speed: 2.0, hold: 0.2,
     hand: left}
  - {kind: hand_rest, time: 35.0, peak_hand_speed: 1.5, hold: 3.0}
  - {kind: lean_in, time: 48.0, peak_hand_speed: 1.5, hold: 1.0}
  - {kind: reach_gripper, time: 75.0, peak_hand_speed: 2.0, hold: 0.3}
  # And, on top, two a minute at random (seeded).
  random_intrusions:
    rate_per_minute: 2.0
    peak_hand_speed: [1.0, 2.0]
    hold: [0.2, 1.5]

kinects:
- name: master
  position: [-0.25, 0.9, 0.8]
  look_at: [0.55, 0.0, 0.2]
  sync: free_running          # no sync input; phase drawn from the seed
  latency_frames: 2
  drop_probability: 0.02
- name: slave
  position: [-0.25, -0.9, 0.8]
  look_at: [0.55, 0.0, 0.2]
  sync: free_running          # hands over its newest frame on request
  clock_drift_ppm: 100        # its clock against the master's
  trigger_delay: 0.001        # the master's request over Ethernet
  latency_frames: 2
  drop_probability: 0.02

fusion:
  max_age: 0.2
  bone_weight: 4.0
  processing_delay: 0.004

avoidance:
  v_max: 0.3
  rho: 0.4
  alpha: 5.0
  gain_position: 4.0
  gain_orientation: 4.0
  rho_min: 0.15
  resume_hysteresis: 0.03
  max_skeleton_age: 0.25

task:
  path_height: 0.3
  home: [0.0, -0.22]
  gate: [0.12, -0.2]
  pick_zone_speed: 0.15
  collaborative_zone_speed: 0.05
  acceleration: 0.3
  grasp_dwell: 1.0
  release_dwell: 1.0

safety:
  mode: paper
  speed_policy: iso
