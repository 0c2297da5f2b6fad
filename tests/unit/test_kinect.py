"""The Kinect sensors against the simulated ground truth: field of view,
occlusion, the error model (depth, frame-to-frame correlation,
view-dependent offsets, the SDK's guesses, left/right confusions, lost
bodies), free-running clocks, latency and the master's request."""

import dataclasses
import math
import unittest

import numpy as np

from cell.assembly.scenario import load_scenario
from cell.core.rates import KINECT_PERIOD
from cell.core.skeleton import (
    UPPER_BODY_INDICES,
    Capsules,
    JointType,
    TrackingState,
    body_capsules,
)
from cell.perception.kinect import KinectConfig, KinectSensor
from cell.perception.kinect_errors import MIRROR, TrackerMemory
from tests.unit.perception_rig import (
    SCENARIO,
    PerceptionRig,
    exact_tick_scenario,
)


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

    def white(self, **changes):
        """A sensor with white, depth-independent noise and no offsets."""
        return self.sensor(**{
            "jitter_correlation_time": 0.0, "noise_depth_exponent": 0.0,
            "bias_torso": 0.0, "bias_limbs": 0.0, "bias_hands": 0.0,
            "confusion_rate": 0.0, "reacquire_rate": 0.0, **changes})

    def errors(self, sensor, frames, joints=None, memory=True):
        """The reported minus the true camera-frame joints over frames at
        30 Hz, carrying the tracker's memory (or not)."""
        joints = self.joints if joints is None else joints
        p_C = sensor._X_CW.multiply(joints.T).T
        body = body_capsules(joints)
        state, result = TrackerMemory.initial(), []
        for k in range(frames):
            frame, new = sensor.measure(
                joints, body, Capsules.none(), np.random.default_rng(k),
                k * KINECT_PERIOD, k * KINECT_PERIOD, state)
            state = new if memory else state
            result.append(frame.positions - p_C)
        return np.array(result)

    def test_field_of_view_and_range(self):
        sensor = self.sensor()
        p_C, states = sensor.camera_view(self.joints, self.body,
                                         Capsules.none())
        # The compiled transform into the camera frame against Drake's.
        np.testing.assert_allclose(
            p_C, sensor._X_CW.multiply(self.joints.T).T, atol=1e-14)
        self.assertTrue(np.all(states[UPPER_BODY_INDICES] >=
                               TrackingState.Inferred))
        # Turn the sensor away: nothing is in its field of view.
        away = self.sensor(look_at=[-2.0, 3.0, 0.8])
        states = away.camera_view(self.joints, self.body,
                                  Capsules.none())[1]
        np.testing.assert_array_equal(states, TrackingState.NotTracked)
        # Beyond the 4.5 m range.
        far = self.sensor(max_range=1.0)
        self.assertTrue(np.all(far.camera_view(
            self.joints, self.body, Capsules.none())[1] ==
            TrackingState.NotTracked))

    def test_robot_between_sensor_and_joint_makes_it_inferred(self):
        sensor = self.sensor()
        hand = self.joints[JointType.HandRight]
        eye = sensor.X_WC.translation()
        middle = (eye + hand) / 2
        blocker = Capsules(middle[None] - [0, 0, 0.1], middle[None] +
                           [0, 0, 0.1], np.array([0.05]))
        free = sensor.camera_view(self.joints, self.body, Capsules.none())[1]
        hidden = sensor.camera_view(self.joints, self.body, blocker)[1]
        self.assertEqual(free[JointType.HandRight], TrackingState.Tracked)
        self.assertEqual(hidden[JointType.HandRight], TrackingState.Inferred)

    def test_noise_per_joint_group(self):
        sensor = self.white(noise_torso=0.01, noise_hands=0.03)
        errors = self.errors(sensor, 2000, memory=False)
        for joint, sigma in ((JointType.SpineMid, 0.01),
                             (JointType.HandRight, 0.03)):
            std = np.std(errors[:, joint], axis=0)
            np.testing.assert_allclose(std, sigma, rtol=0.1)

    def test_noise_grows_with_depth_as_configured(self):
        # The same body 1.2 m and 2.4 m from the sensor along its axis:
        # quadratic growth means four times the noise.
        sensor = self.white(noise_depth_exponent=2.0)
        axis = sensor.X_WC.rotation().matrix()[:, 2]
        spine = self.joints[JointType.SpineMid]
        stds = []
        for depth in (1.2, 2.4):
            shift = sensor.X_WC.translation() + depth * axis - spine
            errors = self.errors(sensor, 1500, self.joints + shift,
                                 memory=False)
            stds.append(np.std(errors[:, JointType.SpineMid]))
        self.assertAlmostEqual(stds[1] / stds[0], 4.0, delta=0.4)

    def test_jitter_is_correlated_from_frame_to_frame(self):
        tau = 0.1
        sensor = self.sensor(jitter_correlation_time=tau,
                             noise_depth_exponent=0.0, bias_torso=0.0,
                             bias_limbs=0.0, bias_hands=0.0,
                             confusion_rate=0.0, reacquire_rate=0.0)
        e = self.errors(sensor, 3000)[:, JointType.SpineMid, 0]
        lag1 = np.corrcoef(e[:-1], e[1:])[0, 1]
        # AR(1) with a = exp(-T / tau): its lag-1 autocorrelation is a.
        self.assertAlmostEqual(lag1, math.exp(-KINECT_PERIOD / tau),
                               delta=0.04)
        np.testing.assert_allclose(np.std(e), sensor.config.noise_torso,
                                   rtol=0.15)

    def test_offsets_are_systematic_and_grow_in_a_side_view(self):
        # Two sensors with the same drawn offsets (same index), one in
        # front of the operator and one at their side: the mean error is
        # the offset, and 1 + bias_view_gain times larger from the side.
        spine = self.joints[JointType.SpineShoulder]
        left = self.joints[JointType.ShoulderLeft] - \
            self.joints[JointType.ShoulderRight]
        up = spine - self.joints[JointType.SpineBase]
        forward = np.cross(left, up)
        forward /= np.linalg.norm(forward)
        side = np.cross(up / np.linalg.norm(up), forward)
        means = []
        for direction in (forward, side):
            config = dataclasses.replace(
                self.scenario.kinects[0], position=(spine + 2.0 * direction)
                .tolist(), look_at=spine.tolist(), noise_depth_exponent=0.0,
                confusion_rate=0.0, reacquire_rate=0.0, bias_view_gain=1.0,
                bias_torso=0.015, jitter_correlation_time=0.0)
            sensor = KinectSensor(config, 0, 0)
            errors = self.errors(sensor, 400, memory=False)
            R_WC = sensor.X_WC.rotation().matrix()
            means.append(errors[:, JointType.SpineMid].mean(axis=0) @ R_WC.T)
        ratio = np.linalg.norm(means[1]) / np.linalg.norm(means[0])
        self.assertAlmostEqual(ratio, 2.0, delta=0.15)
        self.assertGreater(np.linalg.norm(means[0]), 0.005)

    def hidden_hand(self, guesses, frames=12):
        """The right hand hidden by a capsule from frame 3 on while the
        operator's joints move 1 cm per frame along +x; returns (the
        reported hand, the reported right wrist, the reported left hand,
        the true hand) per frame, camera frame."""
        sensor = self.white(inferred_guesses=guesses, noise_torso=0.0,
                            noise_limbs=0.0, noise_hands=0.0,
                            noise_inferred=0.0)
        eye = sensor.X_WC.translation()
        memory, rows = TrackerMemory.initial(), []
        for k in range(frames):
            joints = self.joints + [0.01 * k, 0.0, 0.0]
            hand = joints[JointType.HandRight]
            middle = (eye + hand) / 2
            robot = Capsules(middle[None] - [0, 0, 0.1],
                             middle[None] + [0, 0, 0.1],
                             np.array([0.05])) if k >= 3 else Capsules.none()
            frame, memory = sensor.measure(
                joints, body_capsules(joints), robot,
                np.random.default_rng(k), k * KINECT_PERIOD, 0.0, memory)
            p_C = sensor._X_CW.multiply(joints.T).T
            rows.append((frame.positions[JointType.HandRight],
                         frame.positions[JointType.WristRight],
                         frame.positions[JointType.HandLeft],
                         p_C[JointType.HandRight],
                         frame.tracking[JointType.HandRight]))
        return rows

    def test_hidden_hand_is_held_snapped_or_mirrored_as_the_sdk_does(self):
        held = self.hidden_hand([0, 1, 0, 0])
        self.assertEqual(held[5][4], TrackingState.Inferred)
        # Held where it was last seen (frame 2) while the truth moves on.
        for row in held[3:]:
            np.testing.assert_allclose(row[0], held[2][0], atol=1e-12)
        self.assertGreater(np.linalg.norm(held[-1][0] - held[-1][3]), 0.08)
        snapped = self.hidden_hand([0, 0, 1, 0])
        for row in snapped[3:]:
            np.testing.assert_allclose(row[0], row[1], atol=1e-12)
        # Mirrored: where the left hand is, reflected through the body's
        # sagittal plane; the spine joints lie in that plane.
        mirrored = self.hidden_hand([0, 0, 0, 1], frames=5)
        sensor = self.white()
        p_C = sensor._X_CW.multiply((self.joints + [0.04, 0, 0]).T).T
        left = p_C[JointType.ShoulderLeft] - p_C[JointType.ShoulderRight]
        left /= np.linalg.norm(left)
        hand, other = mirrored[4][0], mirrored[4][2]
        centre = p_C[JointType.SpineMid]
        self.assertAlmostEqual(float((hand - centre) @ left),
                               -float((other - centre) @ left), delta=0.03)

    def test_left_right_confusion_and_a_lost_body(self):
        spine = self.joints[JointType.SpineShoulder]
        left = self.joints[JointType.ShoulderLeft] - \
            self.joints[JointType.ShoulderRight]
        config = dataclasses.replace(
            self.scenario.kinects[0], position=(spine + 2.0 * left /
                                                np.linalg.norm(left)).tolist(),
            look_at=spine.tolist(), confusion_rate=1e6,
            confusion_duration=1.0, reacquire_rate=0.0, noise_torso=0.0,
            noise_limbs=0.0, noise_hands=0.0, bias_torso=0.0,
            bias_limbs=0.0, bias_hands=0.0)
        sensor = KinectSensor(config, 0, 0)
        frame, _ = sensor.measure(self.joints, self.body, Capsules.none(),
                                  np.random.default_rng(0), 0.0, 0.0)
        p_C = sensor._X_CW.multiply(self.joints.T).T
        tracked = frame.tracking == TrackingState.Tracked
        np.testing.assert_allclose(frame.positions[tracked],
                                   p_C[MIRROR][tracked], atol=1e-9)
        lost = KinectSensor(dataclasses.replace(
            config, confusion_rate=0.0, reacquire_rate=1e6,
            reacquire_time=0.09), 0, 0)
        memory, seen = TrackerMemory.initial(), []
        for k in range(8):
            frame, memory = lost.measure(
                self.joints, self.body, Capsules.none(),
                np.random.default_rng(k), k * KINECT_PERIOD, 0.0, memory)
            seen.append((frame.body_tracked, frame.body_id))
        # Each loss lasts 0.09 s (three frames) and ends under a new id;
        # at this absurd rate the next loss starts at once.
        self.assertEqual([s[1] for s in seen], [2, 2, 2, 3, 3, 3, 4, 4])
        self.assertFalse(any(s[0] for s in seen))


class TestSensorsInTheRig(unittest.TestCase):
    def test_both_sample_at_the_same_30_hz_instants_with_latency(self):
        # pydrake does not expose a system's declared unrestricted-update
        # events, so their period is checked through the instants at which
        # each sensor actually samples.
        rig = PerceptionRig(exact_tick_scenario(drop_probability=0.0))
        self.assertEqual(KINECT_PERIOD, 1.0 / 30.0)
        stamps, ticks = ([], []), []

        def check(rig, t):
            ticks.append(rig.clock.tick(t))
            for i in range(2):
                stamps[i].append(rig.frame(i).sample_time)
        rig.run(2.0, check)
        np.testing.assert_array_equal(stamps[0], stamps[1])
        valid = np.isfinite(stamps[0])
        np.testing.assert_allclose(np.diff(np.array(stamps[0])[valid]),
                                   KINECT_PERIOD, atol=1e-9)
        # Read just after the fusion step of tick k, the delivered frame
        # was sampled latency_frames ticks before.
        np.testing.assert_allclose(np.array(stamps[0])[valid], np.array(
            ticks)[valid] - 2 * KINECT_PERIOD, atol=1e-9)

    def test_trigger_delay_shifts_the_slave(self):
        scenario = exact_tick_scenario(drop_probability=0.0)
        scenario.kinects[1].trigger_delay = 0.005
        rig = PerceptionRig(scenario)
        rig.run(0.5)
        master, slave = rig.frame(0), rig.frame(1)
        self.assertAlmostEqual(slave.sample_time - master.sample_time, 0.005)
        self.assertAlmostEqual(slave.trigger_time, master.sample_time)


class TestFreeRunningSensors(unittest.TestCase):
    def test_slave_frames_reach_the_fusion_at_every_age_of_a_period(self):
        # A slave clock 3000 ppm fast walks its phase 36 ms in 12 s
        # against the master's: the age of the frame it hands over at the
        # master's request sweeps the whole 33 ms frame period.
        scenario = load_scenario(SCENARIO)
        for kinect in scenario.kinects:
            kinect.drop_probability = 0.0
            kinect.stamp_jitter = 0.0
        scenario.kinects[1].clock_drift_ppm = 3000.0
        rig = PerceptionRig(scenario)
        master, slave = rig.kinects
        self.assertNotAlmostEqual(master.clock.phase, slave.clock.phase)
        ages, handed = [], []

        def record(rig, t):
            fused = rig.fused()
            ages.append(fused.ages)
            frame = rig.frame(1)
            request = frame.trigger_time + scenario.kinects[1].trigger_delay
            # The newest frame the slave had delivered by the request:
            # sampled latency_frames of its periods before its last tick.
            last = slave.clock.tick(request)
            handed.append((frame.sample_time, last - scenario.kinects[1]
                           .latency_frames * slave.clock.period))
        rig.run(12.0, record)
        ages = np.array(ages[10:])
        np.testing.assert_allclose(ages[:, 0], 2 * KINECT_PERIOD +
                                   rig.fusion_delay, atol=1e-9)
        # The slave answers the request trigger_delay after the master's
        # tick with what it had delivered by then (two of its own periods
        # after sampling).
        spread = ages[:, 1] - 2 * slave.clock.period - rig.fusion_delay
        delay = scenario.kinects[1].trigger_delay
        self.assertGreater(spread.min(), -delay - 1e-9)
        self.assertLess(spread.max(), KINECT_PERIOD - delay + 1e-9)
        self.assertGreater(spread.max() - spread.min(), 0.9 * KINECT_PERIOD)
        handed = np.array(handed[10:])
        np.testing.assert_allclose(handed[:, 0], handed[:, 1], atol=1e-9)

    def test_phase_is_drawn_from_the_seed(self):
        phases = {}
        for seed in (1, 2):
            scenario = load_scenario(SCENARIO)
            scenario.seed = seed
            phases[seed] = PerceptionRig(scenario).clock.phase
            self.assertEqual(PerceptionRig(scenario).clock.phase,
                             phases[seed])
            self.assertTrue(0 <= phases[seed] < KINECT_PERIOD)
        self.assertNotEqual(phases[1], phases[2])



class TestKinectConfig(unittest.TestCase):
    def test_camera_frame_convention(self):
        config = KinectConfig(position=[0, 0, 1], look_at=[2, 0, 1])
        R = config.pose().rotation().matrix()
        np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-12)  # +z out
        np.testing.assert_allclose(R[:, 1], [0, 0, 1], atol=1e-12)  # +y up
        np.testing.assert_allclose(R[:, 0], [0, 1, 0], atol=1e-12)  # +x left


if __name__ == "__main__":
    unittest.main()
