name: pfl-layout-0036
description: 'layout layout-0036 of layout-pfl.yaml: station_A.x = 0.239 m, station_A.y
  = 0.184 m, station_B.x = 0.276 m, station_B.y = -0.040 m, station_C.x = 0.222 m,
  station_C.y = -0.183 m, operator.x = 0.935 m, operator.y = 0.045 m, robot.x = 0.077
  m, robot.y = 0.025 m, kinect.master.y = 1.051 m, kinect.slave.y = -0.991 m'
collaboration: responsive
seed: 1
cycles: 3
max_cycle_time: 400.0
model_directives: layout-0036.dmd.yaml
robot:
  time_step: 0.008
  kp: [2000.0, 2000.0, 1000.0, 200.0, 200.0, 100.0]
  kd: [100.0, 100.0, 50.0, 10.0, 10.0, 5.0]
  speedj_acceleration: 12.0
  max_tracking_lead: 0.05
  command_timeout: 0.05
  force_limit: 50.0
  gripper_speed: 0.1
  gripper_open_width: 0.085
  interface: sim
  host: 127.0.0.1
  rtde_watchdog_frequency: 10.0
operator:
  stature: 1.75
  position: [0.8583722888593354, 0.02046515565896853]
  heading_deg: 0.0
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
  work_right: [0.6383722888593354, 0.14046515565896853, 0.1]
  work_left: [0.6383722888593354, -0.09953484434103146, 0.1]
  start_delay: 0.5
  stature_jitter: 0.0
  duration_jitter: 0.02
  hand_speed_jitter: 0.1
  target_jitter: 0.01
  intrusions: []
  random_intrusions:
    rate_per_minute: 0.0
    kinds: [reach_across, reach_gripper, lean_in, hand_rest]
    peak_hand_speed: [1.0, 2.0]
    hold: [0.2, 1.5]
kinects:
- name: master
  position: [-0.326661218241162, 1.0258310190052806, 0.8]
  look_at: [0.5883722888593355, 0.02046515565896853, 0.4]
  horizontal_fov_deg: 70.6
  vertical_fov_deg: 60.0
  min_range: 0.5
  max_range: 4.5
  sync: free_running
  phase: -1.0
  clock_drift_ppm: 0.0
  stamp_jitter: 0.001
  noise_torso: 0.008
  noise_limbs: 0.015
  noise_hands: 0.03
  noise_reference_depth: 1.5
  noise_depth_exponent: 2.0
  jitter_correlation_time: 0.1
  bias_torso: 0.015
  bias_limbs: 0.02
  bias_hands: 0.025
  bias_view_gain: 1.0
  noise_inferred: 0.08
  inferred_guesses: [0.4, 0.3, 0.2, 0.1]
  confusion_rate: 0.05
  confusion_duration: 0.3
  reacquire_rate: 0.005
  reacquire_time: 0.3
  latency_frames: 2
  drop_probability: 0.02
  trigger_delay: 0.0
  min_tracked_joints: 4
  blackouts: []
- name: slave
  position: [-0.326661218241162, -1.0153954362244162, 0.8]
  look_at: [0.5883722888593355, 0.02046515565896853, 0.4]
  horizontal_fov_deg: 70.6
  vertical_fov_deg: 60.0
  min_range: 0.5
  max_range: 4.5
  sync: free_running
  phase: -1.0
  clock_drift_ppm: 100.0
  stamp_jitter: 0.001
  noise_torso: 0.008
  noise_limbs: 0.015
  noise_hands: 0.03
  noise_reference_depth: 1.5
  noise_depth_exponent: 2.0
  jitter_correlation_time: 0.1
  bias_torso: 0.015
  bias_limbs: 0.02
  bias_hands: 0.025
  bias_view_gain: 1.0
  noise_inferred: 0.08
  inferred_guesses: [0.4, 0.3, 0.2, 0.1]
  confusion_rate: 0.05
  confusion_duration: 0.3
  reacquire_rate: 0.005
  reacquire_time: 0.3
  latency_frames: 2
  drop_probability: 0.02
  trigger_delay: 0.001
  min_tracked_joints: 4
  blackouts: []
fusion:
  max_age: 0.2
  weight_tracked: 1.0
  weight_inferred: 0.1
  min_view_weight: 0.2
  bone_weight: 4.0
  iterations: 10
  tolerance: 0.0001
  alignment_speed_sigma: 0.5
  velocity_smoothing: 0.5
  unseen_speed: 2.0
  sigma_torso: 0.008
  sigma_limbs: 0.015
  sigma_hands: 0.03
  sigma_inferred: 0.08
  outlier_gate: 0.3
  bone_gate: 0.25
  clock_tolerance: 0.005
  swap_ratio: 0.5
  swap_distance: 0.08
  disagreement_smoothing: 0.1
  processing_delay: 0.004
  extrinsics_file: ''
avoidance:
  v_max: 0.3
  rho: 0.4
  alpha: 5.0
  gain_position: 4.0
  gain_orientation: 4.0
  rho_min: 0.15
  resume_hysteresis: 0.03
  damping: 0.04
  singular_threshold: 0.04
  max_skeleton_age: 0.25
  wrist_singularity_angle: 10.0
  control_points:
  - cluster: 1
    body: upper_arm_link
    offset: [-0.07, 0.0, 0.1198]
  - cluster: 1
    body: upper_arm_link
    offset: [-0.155, 0.0, 0.1198]
  - cluster: 1
    body: upper_arm_link
    offset: [-0.24, 0.0, 0.1198]
  - cluster: 2
    body: forearm_link
    offset: [-0.03, 0.0, 0.0273]
  - cluster: 2
    body: forearm_link
    offset: [-0.107, 0.0, 0.0273]
  - cluster: 2
    body: forearm_link
    offset: [-0.184, 0.0, 0.0273]
  - cluster: 3
    body: wrist_1_link
    offset: [0.0, 0.0, 0.11235]
  - cluster: 4
    body: wrist_3_link
    offset: [0.0, 0.0, 0.0]
  - cluster: 5
    body: tcp
    offset: [0.0, 0.0, 0.0]
task:
  path_height: 0.3
  home: [0.0, -0.22]
  gate: [0.12, -0.2]
  pick_zone_speed: 0.15
  collaborative_zone_speed: 0.05
  acceleration: 0.3
  grasp_dwell: 1.0
  release_dwell: 1.0
  lag_start: 0.01
  lag_stop: 0.03
  zone_margin: 0.1
  zone_height: 0.6
  hand_margin: 0.05
  stock: 20
safety:
  mode: pfl
  speed_policy: measured
  hand_speed: 2.0
  body_speed: 1.6
  max_acceleration: 10.0
  trunk_acceleration: 10.0
  velocity_sigmas: 2.0
  intrusion_distance: 0.02
  uncertainty_sigmas: 3.4
  max_stature: 2.0
  robot_uncertainty: 0.005
  stop_delay: 0.028
  resume_hysteresis: 0.02
  min_speed_scale: 0.05
  lookahead_periods: 1.0
  kalman_acceleration_noise: 10.0
  robot_mass_model: ts
  part_mass: 0.1
  joint_armature: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
faults: []
source: ''
