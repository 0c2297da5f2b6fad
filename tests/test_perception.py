"""The Kinect sensors and the skeleton fusion, against the simulated
ground truth: field of view, occlusion, noise, latency, the master-slave
trigger, fusion accuracy, fail-closed staleness, bad data, calibration."""

import math
import unittest

import numpy as np

from cell.core.skeleton import (
    UPPER_BODY,
    UPPER_BODY_INDICES,
    BodyFrame,
    Capsules,
    JointType,
    TrackingState,
    body_capsules,
)
from cell.perception.calibration import calibrate, estimate_pose
from cell.perception.fusion import SkeletonFusion
from cell.perception.kinect import KINECT_PERIOD, KinectConfig, KinectSensor
from cell.runs.scenario import load_scenario
from tests.perception_rig import (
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


class TestKinectModel(unittest.TestCase):
    def setUp(self):
        self.scenario = load_scenario(SCENARIO)
        self.joints = standing_joints()
        self.body = body_capsules(self.joints)

    def sensor(self, **changes):
        config = self.scenario.kinects[0]
        for key, value in changes.items():
            setattr(config, key, value)
        return KinectSensor(config, 0, 0)

    def test_field_of_view_and_range(self):
        sensor = self.sensor()
        p_C = sensor._X_CW.multiply(self.joints.T).T
        states = sensor.tracking_states(p_C, self.joints, self.body,
                                        Capsules.none())
        self.assertTrue(np.all(states[UPPER_BODY_INDICES] >=
                               TrackingState.Inferred))
        # Turn the sensor away: nothing is in its field of view.
        away = self.sensor(look_at=[-2.0, 3.0, 0.8])
        p_C = away._X_CW.multiply(self.joints.T).T
        states = away.tracking_states(p_C, self.joints, self.body,
                                      Capsules.none())
        np.testing.assert_array_equal(states, TrackingState.NotTracked)
        # Beyond the 4.5 m range.
        far = self.sensor(max_range=1.0)
        p_C = far._X_CW.multiply(self.joints.T).T
        self.assertTrue(np.all(far.tracking_states(
            p_C, self.joints, self.body, Capsules.none()) ==
            TrackingState.NotTracked))

    def test_robot_between_sensor_and_joint_makes_it_inferred(self):
        sensor = self.sensor()
        hand = self.joints[JointType.HandRight]
        eye = sensor.X_WC.translation()
        middle = (eye + hand) / 2
        blocker = Capsules(middle[None] - [0, 0, 0.1], middle[None] +
                           [0, 0, 0.1], np.array([0.05]))
        p_C = sensor._X_CW.multiply(self.joints.T).T
        free = sensor.tracking_states(p_C, self.joints, self.body,
                                      Capsules.none())
        hidden = sensor.tracking_states(p_C, self.joints, self.body, blocker)
        self.assertEqual(free[JointType.HandRight], TrackingState.Tracked)
        self.assertEqual(hidden[JointType.HandRight], TrackingState.Inferred)

    def test_noise_per_joint_group(self):
        sensor = self.sensor(noise_torso=0.01, noise_hands=0.03)
        errors = {JointType.SpineMid: [], JointType.HandRight: []}
        p_C = sensor._X_CW.multiply(self.joints.T).T
        for k in range(2000):
            frame = sensor.measure(self.joints, self.body, Capsules.none(),
                                   np.random.default_rng(k), 0.0, 0.0)
            for joint in errors:
                if frame.tracking[joint] == TrackingState.Tracked:
                    errors[joint].append(frame.positions[joint] - p_C[joint])
        for joint, sigma in ((JointType.SpineMid, 0.01),
                             (JointType.HandRight, 0.03)):
            std = np.std(np.array(errors[joint]), axis=0)
            np.testing.assert_allclose(std, sigma, rtol=0.1)


class TestSensorsInTheRig(unittest.TestCase):
    def test_both_sample_at_the_same_30_hz_instants_with_latency(self):
        # pydrake does not expose a system's declared unrestricted-update
        # events, so their period is checked through the instants at which
        # each sensor actually samples.
        rig = PerceptionRig(exact_tick_scenario(drop_probability=0.0))
        self.assertEqual(KINECT_PERIOD, 1.0 / 30.0)
        stamps = [], []

        def check(rig, t):
            for i in range(2):
                stamps[i].append(rig.frame(i).sample_time)
        rig.run(2.0, check)
        np.testing.assert_array_equal(stamps[0], stamps[1])
        valid = np.array(stamps[0])[np.isfinite(stamps[0])]
        np.testing.assert_allclose(np.diff(valid), KINECT_PERIOD, atol=1e-9)
        # Read at tick k, the delivered frame is latency_frames + 1 old.
        last_tick = 2.0
        self.assertAlmostEqual(stamps[0][-1], last_tick - 3 * KINECT_PERIOD)

    def test_trigger_delay_shifts_the_slave(self):
        scenario = exact_tick_scenario(drop_probability=0.0)
        scenario.kinects[1].trigger_delay = 0.005
        rig = PerceptionRig(scenario)
        rig.run(0.5)
        master, slave = rig.frame(0), rig.frame(1)
        self.assertAlmostEqual(slave.sample_time - master.sample_time, 0.005)
        self.assertAlmostEqual(slave.trigger_time, master.sample_time)


class TestFusion(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        # A whole cycle with the robot frozen where its gripper hides the
        # right hand from the master while the operator takes B (70 % of
        # the way along that line of sight): occlusions on.
        scenario = exact_tick_scenario()
        eye = np.array(scenario.kinects[0].position)
        hand_at_b = np.array([0.3, 0.0, 0.075])
        gripper_body = eye + 0.7 * (hand_at_b - eye)
        cls.rig = PerceptionRig(scenario, robot=robot_capsules_at(
            gripper_body - [0.0, 0.0, 0.11]))
        cls.errors = {"master": [], "slave": [], "fused": []}
        cls.states = {"master": [], "slave": []}
        cls.hand = {"master": [], "slave": [], "fused": [], "state0": []}

        def record(rig, t):
            fused = rig.fused()
            if fused.valid:
                error = fused.positions - rig.upper_truth_at(fused.stamp)
                cls.errors["fused"].append(np.linalg.norm(error, axis=1))
                cls.hand["fused"].append(error[RIGHT_HAND])
            for i, name in enumerate(("master", "slave")):
                frame = rig.frame(i)
                if not frame.body_tracked:
                    continue
                upper = rig.world(i, frame)[UPPER_BODY_INDICES]
                error = upper - rig.upper_truth_at(frame.sample_time)
                reported = frame.tracking[UPPER_BODY_INDICES] > 0
                cls.errors[name].append(np.where(
                    reported, np.linalg.norm(error, axis=1), np.nan))
                cls.states[name].append(frame.tracking[UPPER_BODY_INDICES])
        cls.rig.run(sum(cls.rig.scenario.operator.durations.as_array()),
                    record)

    def rms(self, name):
        errors = np.array(self.errors[name])
        return float(np.sqrt(np.nanmean(errors**2)))

    def test_fused_error_is_below_the_better_sensor(self):
        fused, master, slave = (self.rms(n) for n in
                                ("fused", "master", "slave"))
        inferred = np.mean(np.array(self.states["master"]) ==
                           TrackingState.Inferred)
        print(f"\n  joint RMS error over a cycle: master {master * 100:.2f} "
              f"cm, slave {slave * 100:.2f} cm, fused {fused * 100:.2f} cm "
              f"(margin {(min(master, slave) - fused) * 100:.2f} cm; "
              f"{inferred * 100:.0f} % of the master's joints inferred)")
        self.assertGreater(inferred, 0.01)          # occlusions do happen
        self.assertLess(fused, min(master, slave))

    def test_fused_hand_stays_within_the_other_sensors_bound(self):
        # Frames where the robot hides the right hand from one sensor only.
        hidden = []
        master = np.array(self.states["master"])[:, RIGHT_HAND]
        slave = np.array(self.states["slave"])[:, RIGHT_HAND]
        n = min(len(master), len(slave), len(self.hand["fused"]))
        for k in range(n):
            if (master[k] != TrackingState.Tracked) != \
                    (slave[k] != TrackingState.Tracked):
                hidden.append(np.linalg.norm(self.hand["fused"][k]))
        self.assertGreater(len(hidden), 10)
        sigma = self.rig.scenario.kinects[0].noise_hands
        # 3 sigma of the other sensor's 3-D error.
        bound = 3 * sigma * math.sqrt(3)
        print(f"\n  right hand hidden from one sensor in {len(hidden)} "
              f"frames: fused error max {max(hidden) * 100:.1f} cm, bound "
              f"{bound * 100:.1f} cm")
        self.assertLess(np.percentile(hidden, 99), bound)


class TestFusionStep(unittest.TestCase):
    def setUp(self):
        scenario = load_scenario(SCENARIO)
        self.config = scenario.fusion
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
                          np.random.default_rng(i), time, time)
                for i, s in enumerate(self.sensors)]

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


class TestCalibration(unittest.TestCase):
    def test_umeyama_recovers_an_exact_transform(self):
        rng = np.random.default_rng(2)
        from pydrake.math import RigidTransform, RollPitchYaw
        X = RigidTransform(RollPitchYaw(0.3, -1.0, 2.0), [0.5, -1.0, 2.0])
        p_C = rng.normal(size=(50, 3))
        X_est, residual = estimate_pose(p_C, X.multiply(p_C.T).T)
        np.testing.assert_allclose(X_est.GetAsMatrix4(), X.GetAsMatrix4(),
                                   atol=1e-12)
        self.assertLess(residual, 1e-12)

    def test_calibration_recovers_the_camera_poses_from_noisy_joints(self):
        scenario = load_scenario(SCENARIO)
        for result in calibrate(scenario, duration=8.0):
            print(f"\n  {result.name}: {result.samples} joints, residual "
                  f"{result.residual_rms * 100:.1f} cm, error "
                  f"{result.position_error * 1000:.1f} mm / "
                  f"{result.angle_error_deg:.3f} deg", end="")
            self.assertLess(result.position_error, 0.01)
            self.assertLess(result.angle_error_deg, 1.0)


class TestKinectConfig(unittest.TestCase):
    def test_camera_frame_convention(self):
        config = KinectConfig(position=[0, 0, 1], look_at=[2, 0, 1])
        R = config.pose().rotation().matrix()
        np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-12)  # +z out
        np.testing.assert_allclose(R[:, 1], [0, 0, 1], atol=1e-12)  # +y up
        np.testing.assert_allclose(R[:, 0], [0, 1, 0], atol=1e-12)  # +x left


if __name__ == "__main__":
    unittest.main()
