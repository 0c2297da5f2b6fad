"""The skeleton fusion against the simulated ground truth: time alignment,
the optimization, fail-closed staleness, bad data, unseen joints."""

import dataclasses
import unittest

import numpy as np

from cell.assembly.scenario import load_scenario
from cell.core.rates import KINECT_PERIOD
from cell.core.skeleton import (
    UPPER_BODY,
    UPPER_BODY_INDICES,
    BodyFrame,
    Capsules,
    JointType,
    TrackingState,
    body_capsules,
)
from cell.perception.fusion import SkeletonFusion
from cell.perception.kinect import KinectSensor
from tests.unit.perception_rig import (
    SCENARIO,
    PerceptionRig,
    exact_tick_scenario,
    robot_capsules_at,
)

RIGHT_HAND = UPPER_BODY.index(JointType.HandRight)


def standing_joints():
    """The operator's 25 joints at rest (from the scenario's operator)."""
    rig = PerceptionRig()
    return rig.operator.skeleton_at([0, -1, 0.0, 0], 0.0)


# The fused joints by group, as the error model groups them.
_GROUPS = {"torso": [UPPER_BODY.index(j) for j in (
    JointType.SpineBase, JointType.SpineMid, JointType.SpineShoulder,
    JointType.Neck, JointType.Head, JointType.ShoulderLeft,
    JointType.ShoulderRight)],
    "elbows": [UPPER_BODY.index(j) for j in (JointType.ElbowLeft,
                                             JointType.ElbowRight)],
    "hands": [UPPER_BODY.index(j) for j in (
        JointType.WristLeft, JointType.HandLeft, JointType.HandTipLeft,
        JointType.WristRight, JointType.HandRight, JointType.HandTipRight)]}


class TestFusion(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        # A whole cycle under the full sensor model, the default
        # (free-running clocks, the published offsets, correlated
        # depth-dependent noise, the SDK's guesses),
        # with the robot frozen where its gripper hides the right hand
        # from the master while the operator takes B (70 % of the way
        # along that line of sight).
        scenario = load_scenario(SCENARIO)
        eye = np.array(scenario.kinects[0].position)
        hand_at_b = np.array([0.3, 0.0, 0.075])
        gripper_body = eye + 0.7 * (hand_at_b - eye)
        cls.rig = PerceptionRig(scenario, robot=robot_capsules_at(
            gripper_body - [0.0, 0.0, 0.11]))
        cls.errors = {"master": [], "slave": [], "fused": []}
        cls.states = {"master": [], "slave": []}
        # Per fusion step: whether both sensors' newest frames had both
        # hands Tracked, from the frames themselves.
        cls.hands_seen = []
        hands = [JointType.HandLeft, JointType.HandRight]

        def record(rig, t):
            fused = rig.fused()
            frames = [rig.frame(i) for i in range(2)]
            cls.hands_seen.append(all(
                f.body_tracked and t - f.sample_time <= scenario.fusion.max_age
                and all(f.tracking[hands] == TrackingState.Tracked)
                for f in frames))
            if not fused.valid or not all(f.body_tracked for f in frames):
                return
            cls.errors["fused"].append(np.linalg.norm(
                fused.positions - rig.upper_truth_at(fused.stamp), axis=1))
            for i, (name, frame) in enumerate(zip(("master", "slave"),
                                                  frames)):
                upper = rig.world(i, frame)[UPPER_BODY_INDICES]
                error = upper - rig.upper_truth_at(rig.sampled_at(i, frame))
                reported = frame.tracking[UPPER_BODY_INDICES] > 0
                cls.errors[name].append(np.where(
                    reported, np.linalg.norm(error, axis=1), np.nan))
                cls.states[name].append(frame.tracking[UPPER_BODY_INDICES])
        cls.rig.run(sum(cls.rig.scenario.operator.durations.as_array()),
                    record)
        cls.errors = {k: np.array(v) for k, v in cls.errors.items()}
        cls.states = {k: np.array(v) for k, v in cls.states.items()}

    def test_the_share_of_steps_both_sensors_track_the_hands(self):
        share = self.rig.fusion.hands_tracked_share(
            self.rig.fusion.GetMyContextFromRoot(self.rig.context))
        counted = np.mean(self.hands_seen)
        print(f"\n  both sensors track both hands in {share * 100:.1f} % of "
              f"the fusion's steps (counted from the frames: "
              f"{counted * 100:.1f} %)")
        # The gripper hides the right hand from the master at B (as in
        # the test below), in 30 steps at least; most steps see both.
        self.assertLessEqual(sum(self.hands_seen), len(self.hands_seen) - 30)
        self.assertGreater(counted, 0.5)
        # A step the fusion skips (no new frame) is the only difference.
        self.assertAlmostEqual(share, counted,
                               delta=2 / len(self.hands_seen))

    def rms(self, name, joints=slice(None), frames=slice(None)):
        errors = self.errors[name][frames][:, joints]
        return float(np.sqrt(np.nanmean(errors**2)))

    def test_fused_error_is_below_the_better_sensor(self):
        rows = []
        for group, joints in _GROUPS.items():
            rows.append(f"{group} " + " / ".join(
                f"{self.rms(n, joints) * 100:.1f}" for n in
                ("master", "slave", "fused")))
        fused, master, slave = (self.rms(n) for n in
                                ("fused", "master", "slave"))
        inferred = np.mean(self.states["master"] == TrackingState.Inferred)
        print(f"\n  joint RMS error over a cycle [cm], master / slave / "
              f"fused: all {master * 100:.1f} / {slave * 100:.1f} / "
              f"{fused * 100:.1f}; " + "; ".join(rows) +
              f" ({inferred * 100:.0f} % of the master's joints inferred)")
        self.assertGreater(inferred, 0.01)          # occlusions do happen
        self.assertLess(fused, min(master, slave))

    def test_fused_hands_beat_the_better_sensor_when_one_is_occluded(self):
        # Frames where the robot hides the right hand from one sensor
        # only: the fused right hand against each sensor's own.
        hand = UPPER_BODY.index(JointType.HandRight)
        tracked = [self.states[n][:, hand] == TrackingState.Tracked
                   for n in ("master", "slave")]
        one = np.flatnonzero(tracked[0] != tracked[1])
        self.assertGreater(len(one), 30)
        fused = self.rms("fused", [hand], one)
        singles = {n: self.rms(n, [hand], one) for n in ("master", "slave")}
        print(f"\n  right hand hidden from one sensor in {len(one)} "
              f"frames: RMS master {singles['master'] * 100:.1f} cm, slave "
              f"{singles['slave'] * 100:.1f} cm, fused {fused * 100:.1f} cm")
        self.assertLess(fused, min(singles.values()))


class TestFusionStep(unittest.TestCase):
    def setUp(self):
        scenario = load_scenario(SCENARIO)
        self.config = scenario.fusion
        for kinect in scenario.kinects:
            kinect.stamp_jitter = 0.0
        self.sensors = [KinectSensor(k, i, 0) for i, k in
                        enumerate(scenario.kinects)]
        self.fusion = SkeletonFusion(self.config,
                                     [s.X_WC for s in self.sensors])
        self.joints = standing_joints()
        self.body = body_capsules(self.joints)
        self.state = self.fusion.CreateDefaultContext() \
            .get_abstract_state(0).get_value()

    def frames(self, time):
        return [s.measure(self.joints, self.body, Capsules.none(),
                          np.random.default_rng([i, round(time * 1e3)]),
                          time, time)[0]
                for i, s in enumerate(self.sensors)]

    def test_frames_of_a_moving_body_are_aligned_in_time(self):
        # A body moving at 1 m/s along y, seen without noise or offsets:
        # the slave's frame 20 ms older than the master's is moved to the
        # master's instant with the fused velocity, so the fused joints
        # are where the body is at the newest sample.
        exact = [dataclasses.replace(
            k, noise_torso=0.0, noise_limbs=0.0, noise_hands=0.0,
            noise_inferred=0.0, bias_torso=0.0, bias_limbs=0.0,
            bias_hands=0.0, confusion_rate=0.0, reacquire_rate=0.0,
            stamp_jitter=0.0) for k in load_scenario(SCENARIO).kinects]
        sensors = [KinectSensor(k, i, 0) for i, k in enumerate(exact)]
        fusion = SkeletonFusion(dataclasses.replace(
            self.config, bone_weight=0.0), [s.X_WC for s in sensors])
        velocity = np.array([0.0, 1.0, 0.0])
        state = self.state
        errors = []
        for k in range(8):
            t = 0.1 + k * KINECT_PERIOD
            frames = [s.measure(self.joints + velocity * stamp, self.body,
                                Capsules.none(), np.random.default_rng(k),
                                stamp, stamp)[0]
                      for s, stamp in zip(sensors, (t, t - 0.02))]
            state = fusion.fuse(state, frames, t + 0.07)
            truth = (self.joints + velocity * t)[UPPER_BODY_INDICES]
            seen = state.fused.confidence > 0.5
            errors.append(np.abs(state.fused.positions - truth)[seen].max())
        # Without a velocity yet (first frame), the mean is 1 cm behind;
        # once the velocity is learnt the error vanishes.
        self.assertGreater(errors[0], 0.004)
        self.assertLess(errors[-1], 1e-3)
        np.testing.assert_allclose(state.velocities[seen], np.tile(
            velocity, (int(seen.sum()), 1)), atol=0.02)

    def test_a_joint_no_sensor_sees_grows_its_uncertainty(self):
        frames = self.frames(0.0)
        state = self.fusion.fuse(self.state, frames, 0.01)
        hand = UPPER_BODY.index(JointType.HandRight)
        before = state.fused.uncertainty[hand]
        blind = []
        for frame in self.frames(KINECT_PERIOD):
            tracking = frame.tracking.copy()
            tracking[JointType.HandRight] = TrackingState.NotTracked
            blind.append(dataclasses.replace(frame, tracking=tracking))
        later = self.fusion.fuse(state, blind, KINECT_PERIOD + 0.01).fused
        self.assertEqual(later.confidence[hand], 0.0)
        np.testing.assert_allclose(later.positions[hand],
                                   state.fused.positions[hand], atol=1e-4)
        grown = before + self.config.unseen_speed * (later.stamp -
                                                     state.fused.stamp)
        self.assertAlmostEqual(later.uncertainty[hand], grown, places=9)

    def test_a_joint_both_sensors_only_infer_is_not_tracked(self):
        # The guess is used (the fused hand follows it), but the fused
        # skeleton says no sensor tracked it; one sensor tracking it is
        # enough.
        hand = UPPER_BODY.index(JointType.HandRight)

        def inferred_by(roles):
            frames = []
            for frame, role in zip(self.frames(0.0), ("master", "slave")):
                tracking = frame.tracking.copy()
                tracking[JointType.HandRight] = TrackingState.Inferred \
                    if role in roles else TrackingState.Tracked
                frames.append(dataclasses.replace(frame, tracking=tracking))
            expected = np.any([f.tracking[UPPER_BODY_INDICES] ==
                               TrackingState.Tracked for f in frames], axis=0)
            return self.fusion.fuse(self.state, frames, 0.01).fused, expected

        both, expected = inferred_by(("master", "slave"))
        self.assertFalse(both.tracked[hand])
        self.assertGreater(both.confidence[hand], 0.0)
        np.testing.assert_array_equal(both.tracked, expected)
        one, expected = inferred_by(("master",))
        self.assertTrue(one.tracked[hand])
        np.testing.assert_array_equal(one.tracked, expected)

    def test_one_sensor_alone_has_lower_confidence(self):
        both = self.fusion.fuse(self.state, self.frames(0.0), 0.01).fused
        master = self.frames(0.0)[0]
        alone = self.fusion.fuse(self.state, [master, BodyFrame.empty("s")],
                                 0.01).fused
        self.assertTrue(alone.valid)
        self.assertEqual((both.sources, alone.sources), (2, 1))
        self.assertLess(alone.confidence.mean(), both.confidence.mean())

    def test_stale_or_lost_data_turns_invalid_within_max_age(self):
        frames = self.frames(0.0)
        fresh = self.fusion.fuse(self.state, frames, 0.1).fused
        stale = self.fusion.fuse(self.state, frames,
                                 self.config.max_age + 1e-3).fused
        self.assertTrue(fresh.valid)
        self.assertFalse(stale.valid)
        lost = [BodyFrame.empty("m"), BodyFrame.empty("s")]
        self.assertFalse(self.fusion.fuse(self.state, lost, 0.0).fused.valid)

    def test_both_sensors_blacked_out_in_the_rig(self):
        scenario = exact_tick_scenario(drop_probability=0.0,
                                       blackouts=[[1.0, 5.0]])
        rig = PerceptionRig(scenario)
        validity = []
        rig.run(2.0, lambda rig, t: validity.append((t, rig.fused().valid)))
        invalid_from = min(t for t, valid in validity
                           if not valid and t > 0.5)
        # The last good frame was sampled just before 1.0 s; the fusion
        # notices once it is older than max_age (plus one fusion period).
        self.assertLessEqual(invalid_from - 1.0,
                             scenario.fusion.max_age + 2 * KINECT_PERIOD)
        self.assertFalse(validity[-1][1])

    def test_non_finite_joints_are_dropped_and_counted(self):
        frames = self.frames(0.0)
        bad = frames[0].positions.copy()
        bad[JointType.HandRight] = [np.nan, 0.0, 0.0]
        bad[JointType.Head] = [np.inf, np.inf, 0.0]
        frames[0] = BodyFrame("master", bad, frames[0].tracking, 0.0, 0.0,
                              True)
        state = self.fusion.fuse(self.state, frames, 0.01)
        self.assertTrue(np.all(np.isfinite(state.fused.positions)))
        self.assertEqual(state.fused.rejected_nonfinite, 2)
        error = np.linalg.norm(state.fused.positions[RIGHT_HAND] -
                               self.joints[JointType.HandRight])
        self.assertLess(error, 0.15)   # the slave still sees the hand
        # The same frame seen again is not counted twice.
        again = self.fusion.fuse(state, frames, 0.02)
        self.assertEqual(again.fused.rejected_nonfinite, 2)
