"""The Kinect sensors and the skeleton fusion, against the simulated
ground truth: field of view, occlusion, the error model (depth, frame-to-
frame correlation, view-dependent offsets, the SDK's guesses, left/right
confusions, lost bodies), free-running clocks, latency, the master's
request, time-aligned fusion, fail-closed staleness, bad data, and
calibration without ground truth."""

import dataclasses
import math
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
from cell.experiments.calibration import calibrate
from cell.perception.calibration import estimate_pose
from cell.perception.fusion import SkeletonFusion
from cell.perception.kinect import KinectConfig, KinectSensor
from cell.perception.kinect_errors import MIRROR, TrackerMemory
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

        def record(rig, t):
            fused = rig.fused()
            frames = [rig.frame(i) for i in range(2)]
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

    def test_weighted_fit_ignores_zero_weight_points(self):
        rng = np.random.default_rng(3)
        from pydrake.math import RigidTransform, RollPitchYaw
        X = RigidTransform(RollPitchYaw(0.1, 0.2, -0.3), [1.0, 0.0, 0.5])
        p_C = rng.normal(size=(40, 3))
        p_W = X.multiply(p_C.T).T
        p_W[:5] += 1.0                              # five wrong pairs
        weights = np.r_[np.zeros(5), np.ones(35)]
        X_est, residual = estimate_pose(p_C, p_W, weights)
        np.testing.assert_allclose(X_est.GetAsMatrix4(), X.GetAsMatrix4(),
                                   atol=1e-12)

    def test_calibration_without_ground_truth(self):
        scenario = load_scenario(SCENARIO)
        results, pairing = calibrate(scenario, duration=8.0)
        print(f"\n  skeleton pairing: {pairing.samples} pairs, residual "
              f"{pairing.residual_rms * 100:.1f} cm, error "
              f"{pairing.position_error * 100:.1f} cm / "
              f"{pairing.angle_error_deg:.2f} deg", end="")
        for result in results:
            print(f"\n  {result.name} ({result.method}): {result.samples} "
                  f"points, residual {result.residual_rms * 1000:.1f} mm, "
                  f"error {result.position_error * 1000:.1f} mm / "
                  f"{result.angle_error_deg:.3f} deg", end="")
            self.assertEqual(result.method, "marker")
            self.assertLess(result.position_error, 0.02)
            self.assertLess(result.angle_error_deg, 1.0)
        # The skeletons' relative pose is only as good as the trackers'
        # systematic offsets allow: several cm.
        self.assertLess(pairing.position_error, 0.15)

    def test_a_sensor_blind_to_the_marker_is_placed_by_the_skeletons(self):
        scenario = load_scenario(SCENARIO)
        results, pairing = calibrate(scenario, duration=8.0,
                                     marker_sensors=("master",))
        self.assertEqual([r.method for r in results],
                         ["marker", "skeleton chain"])
        chained = results[1]
        # Its error is the pairing's, carried by the master's pose.
        self.assertAlmostEqual(chained.position_error,
                               pairing.position_error, delta=0.03)


class TestKinectConfig(unittest.TestCase):
    def test_camera_frame_convention(self):
        config = KinectConfig(position=[0, 0, 1], look_at=[2, 0, 1])
        R = config.pose().rotation().matrix()
        np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-12)  # +z out
        np.testing.assert_allclose(R[:, 1], [0, 0, 1], atol=1e-12)  # +y up
        np.testing.assert_allclose(R[:, 0], [0, 1, 0], atol=1e-12)  # +x left


if __name__ == "__main__":
    unittest.main()
