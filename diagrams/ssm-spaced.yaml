# The SSM cell with room to work: diagrams/ssm.yaml (the paper's cell under
# speed and separation monitoring, ISO's speeds) with the operator's work
# area 0.2 m farther from the robot (pelvis at x = 1.0 m, resting hands at
# x = 0.8 m, on a table 0.3 m deeper: models/cell-spaced.dmd.yaml), so
# that the resting hands are outside S_p (about 0.32 m around the whole
# robot with the Kinects' latency) and the robot works while the operator
# does; every take still reaches the stations of the paper's row. The
# layout in which the SSM layer's guarantees are tested with the robot
# moving (tests/test_ssm.py; README, "Speed and separation monitoring"):
# in ssm.yaml the operator's hands keep the robot stopped.
name: ssm-spaced
description: Scimmi et al. 2021 cell, responsive, speed and separation monitoring, operator 0.2 m back
collaboration: responsive
seed: 1
cycles: 3
model_directives: package://hrc_cell/cell-spaced.dmd.yaml

robot:
  time_step: 0.008            # CB3 servo period (the paper's UR3); 0.002 = e-Series
  speedj_acceleration: 3.0    # rad/s^2 of the leading axis
  kp: [2000, 2000, 1000, 200, 200, 100]
  kd: [100, 100, 50, 10, 10, 5]

operator:
  stature: 1.75               # m, a median adult
  position: [1.0, 0.0]        # pelvis, 0.05 m beyond the deeper table's edge
  floor_z: -0.9               # a 0.9 m assembly table
  # Phase durations [s]. The paper gives only the totals (112 s cycle,
  # waits of ~23 s and ~3 s in sequential mode); these are chosen so that
  # the human phases of Figure 11 add up to 112 s and take B happens while
  # the robot crosses p_B (Figure 9). "take" phases are reach, grasp
  # (about 1 s, as the paper says) and return.
  durations:
    take_A: 2.0
    glue_A: 12.5
    take_B: 2.0
    prepare_AB: 31.0
    take_C: 2.0
    assemble: 30.0
    check_deliver: 32.5
  peak_hand_speed: 1.3        # m/s: 1-1.6 m/s for deliberate reaches
  work_right: [0.8, 0.12, 0.1]   # hands on the table's extension, 0.2 m
  work_left: [0.8, -0.12, 0.1]   # farther from the robot than the paper's
  start_delay: 0.5
  # Cycle-to-cycle variation (seeded): +-2 % durations, +-10 % reach
  # speed, +-1 cm where the hand grasps.
  duration_jitter: 0.02
  hand_speed_jitter: 0.1
  target_jitter: 0.01

# Two Kinect v2, 1.5 m from the operator's chest (0.82, 0, 0.25) on either
# side of the robot, 40 deg off the operator's line of sight and 0.55 m
# above the chest, so that each sees the whole bench from its own angle
# (paper §2) and the robot hides the hands from one of them at a time.
kinects:
- name: master
  position: [-0.25, 0.9, 0.8]
  look_at: [0.55, 0.0, 0.2]
  sync: free_running          # no sync input; phase drawn from the seed
  latency_frames: 2           # 67 ms, within the 50-100 ms measured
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
  v_max: 0.3                  # paper
  rho: 0.4                    # paper
  alpha: 5.0                  # paper
  gain_position: 4.0          # K of eq. (3), see cell/control/controller.py
  gain_orientation: 4.0
  rho_min: 0.15               # not in the paper; see cell/control/controller.py
  resume_hysteresis: 0.03
  max_skeleton_age: 0.25

task:
  path_height: 0.3            # paper: planar paths at z = 0.3 m
  home: [0.0, -0.22]
  gate: [0.12, -0.2]
  # Slow in the collaborative zone, brisk in the pick zone where no one
  # is expected; these set the robot's share of the cycle (Figure 11).
  pick_zone_speed: 0.15
  collaborative_zone_speed: 0.05
  acceleration: 0.3
  grasp_dwell: 1.0
  release_dwell: 1.0

safety:
  mode: ssm
  speed_policy: iso
