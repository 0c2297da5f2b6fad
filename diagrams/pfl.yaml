# The paper's responsive cell (diagrams/responsive.yaml) under the shield,
# with two settings of the robot and the Kinects changed for it (below): speed and separation monitoring far from the operator, power
# and force limiting near them (ISO/TS 15066 5.5.4 and 5.5.5, Annex A).
# The paper's potential field is scaled down so that every pair of a body
# capsule and a robot capsule either keeps S >= S_p or moves no faster
# toward the body part than its permissible contact speed (twice the
# quasi-static limit where it is free to recoil, the quasi-static limit
# where it could be pinned against the table or a station; the head never
# contact), with the TS robot mass M/2 + m_L.
name: pfl
description: Scimmi et al. 2021 cell, responsive, with the PFL/SSM shield
collaboration: responsive
seed: 1
cycles: 3
model_directives: package://hrc_cell/cell.dmd.yaml

robot:
  time_step: 0.008            # CB3 servo period (the paper's UR3); 0.002 = e-Series
  # rad/s^2 of the leading axis: four times the paper cell's, so the arm
  # brakes in a quarter of the time (T_s) and the head's S_p shrinks with
  # it. UR allows up to 40; the UR3's own category-0 stop brakes its base
  # and shoulder at about 20 (183 deg/s in 154-159 ms, user manual
  # Appendix A). The PD servo lags such a ramp by more than the paper
  # cell's 20 ms, hence safety.stop_delay below: `hrc-cell stopping
  # diagrams/pfl.yaml --sweep` shows the model bounding every simulated
  # stop from 0.05 to 1.0 rad/s.
  speedj_acceleration: 12.0
  # The safety configuration's force limit at its lowest, 50 N (UR's
  # default is 150 N): a hand pinned under the gripper (140 N at 75 N/mm)
  # is then sensed at 0.7 mm and may take 1.2 mm more while the arm
  # stops, so the shield lets the arm close on a surface a hand could be
  # pinned against at about 30 mm/s (under 150 N no pinned contact is
  # permitted at all).
  force_limit: 50.0
  kp: [2000, 2000, 1000, 200, 200, 100]
  kd: [100, 100, 50, 10, 10, 5]

operator:
  stature: 1.75               # m, a median adult
  position: [0.82, 0.0]       # pelvis, 0.17 m beyond the table edge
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
  work_right: [0.6, 0.12, 0.1]   # hands on the table, out of the robot's
  work_left: [0.6, -0.12, 0.1]   # workspace (paper §2)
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
# Their gaze is 0.2 m higher than the paper cell's (26 deg down to 18):
# the shield holds the arm while the head is unseen, and at 26 deg the
# head of an operator of 1.90 m and more is above the view.
kinects:
- name: master
  position: [-0.25, 0.9, 0.8]
  look_at: [0.55, 0.0, 0.4]
  sync: free_running          # no sync input; phase drawn from the seed
  latency_frames: 2           # 67 ms, within the 50-100 ms measured
  drop_probability: 0.02
- name: slave
  position: [-0.25, -0.9, 0.8]
  look_at: [0.55, 0.0, 0.4]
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
  mode: pfl
  # The servo's and PD's lag before the ramp bites, in T_s = stop_delay +
  # speed / speedj_acceleration: at 12 rad/s^2 the paper cell's 20 ms is
  # short of the simulated stop (32 ms from 0.1 rad/s against 28.3);
  # 28 ms bounds every stop of `hrc-cell stopping diagrams/pfl.yaml
  # --sweep`, by 0.5 ms at the least (the shoulder from 0.15 rad/s).
  stop_delay: 0.028
  # S >= S_p one control period ahead, the least that keeps it at every
  # update: T_r already holds the period in which the next decision takes
  # effect, and stop_delay the measured lag of the stop. The default's
  # second period asks 0.026 m more of the head (16 ms at 1.6 m/s).
  lookahead_periods: 1.0
  # The head keeps S_p (contact with it is never permitted) and limits the
  # arm more than any other pair: its S_h from its measured speed toward
  # the robot plus two sigmas, growing at max_acceleration up to ISO's
  # 1.6 m/s, instead of 1.6 m/s from the start (docs/safety.md).
  speed_policy: measured
