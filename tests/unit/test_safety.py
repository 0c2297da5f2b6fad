"""Speed and separation monitoring against hand computations: S_p and its
terms, the speed scale, the capsule separation against brute-force
sampling, the human-motion filter, the stopping model against the
simulated arm, and Annex A's permissible contact speed."""

import dataclasses
import unittest

import numpy as np

from cell.control.contact_limits import (
    CAPSULE_REGIONS,
    clamping_travel,
    permissible_speed,
)
from cell.control.safety import (
    BODY_REGIONS,
    SafetyConfig,
    SeparationMonitor,
    human_travel,
    largest_scale,
)
from cell.core.rates import CONTROL_PERIOD
from cell.core.skeleton import (
    BODY_CAPSULES,
    UPPER_BODY,
    FusedSkeleton,
    JointType,
)
from cell.perception.human_motion import FilterState, HumanState, kalman_step
from cell.robot.ur3_station import FixedBox

J = JointType
U = {joint: i for i, joint in enumerate(UPPER_BODY)}
PERIOD = CONTROL_PERIOD
LATENCY = 0.07


def human_with_right_hand(wrist, tip, elbow, sigma=0.01, stamp=0.0,
                          untracked=None, velocities=None):
    """Every joint 10 m away except the right arm's wrist, hand, tip and
    elbow (the shoulder far behind the elbow)."""
    positions = np.tile([10.0, 0.0, 0.0], (len(UPPER_BODY), 1))
    positions[U[J.WristRight]] = wrist
    positions[U[J.HandRight]] = (np.array(wrist) + tip) / 2
    positions[U[J.HandTipRight]] = tip
    positions[U[J.ElbowRight]] = elbow
    n = len(UPPER_BODY)
    return HumanState(
        positions, np.zeros((n, 3)) if velocities is None else velocities,
        np.full(n, sigma), np.full(n, 0.1),
        np.zeros(n) if untracked is None else untracked, stamp, True)


def one_capsule_robot():
    """A vertical robot capsule at the origin (radius 0.05) whose points
    all move at qdot[0] along +x (a Jacobian by construction)."""
    ends = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]]])
    jacobians = np.zeros((1, 2, 3, 6))
    jacobians[0, :, 0, 0] = 1.0
    return ends, jacobians


class TestProtectiveDistance(unittest.TestCase):
    def setUp(self):
        self.config = SafetyConfig(mode="ssm")
        self.monitor = SeparationMonitor(self.config, [0.05], 3.0, PERIOD,
                                         LATENCY)
        self.ends, self.jacobians = one_capsule_robot()
        # The hand capsule (radius 0.045) 0.5 m out along +x.
        self.human = human_with_right_hand([0.5, 0, 0.05], [0.6, 0, 0.05],
                                           [0.8, 0, 0.05])

    def test_iso_terms_by_hand(self):
        qdot = np.array([0.3, 0, 0, 0, 0, 0])
        result = self.monitor.evaluate(0.05, self.human, self.ends,
                                       self.jacobians, qdot, qdot)
        c = self.config
        S = 0.5 - 0.05 - 0.045
        T_r = LATENCY + PERIOD                 # age 0.05 < latency
        T_s = c.stop_delay + 0.3 / 3.0
        expected = {
            "S_h": 2.0 * (T_r + T_s),
            "S_r": 0.3 * T_r,
            "S_s": 0.3 * (c.stop_delay + 0.3 / 3.0 / 2),
            "C": c.intrusion_distance,
            "Z_d": c.uncertainty_sigmas * 0.01,
            "Z_r": c.robot_uncertainty,
        }
        self.assertAlmostEqual(result.separation, S, places=9)
        self.assertEqual(BODY_REGIONS[result.body_part], "hand_right")
        self.assertAlmostEqual(result.reaction_time, T_r, places=9)
        self.assertAlmostEqual(result.stopping_time, T_s, places=9)
        for term, value in expected.items():
            self.assertAlmostEqual(result.terms[term], value, places=9,
                                   msg=term)
        self.assertAlmostEqual(result.protective_distance,
                               sum(expected.values()), places=9)
        self.assertTrue(result.violation)           # 0.405 < 0.50
        self.assertEqual(result.speed_scale, 0.0)   # and not stoppable

    def test_speed_scale_keeps_the_margin_it_promises(self):
        # Far enough that a scale between 0 and 1 exists.
        human = human_with_right_hand([0.9, 0, 0.05], [1.0, 0, 0.05],
                                      [1.2, 0, 0.05])
        command = np.array([1.0, 0, 0, 0, 0, 0])
        still = np.zeros(6)
        result = self.monitor.evaluate(0.0, human, self.ends, self.jacobians,
                                       still, command)
        scale = result.speed_scale
        self.assertGreater(scale, 0.05)
        self.assertLess(scale, 1.0)
        # At the scaled speed, S_p plus the look-ahead just fits in S;
        # 10 % faster it does not (an independent evaluation).
        for factor, fits in ((1.0, True), (1.1, False)):
            moving = command * scale * factor
            again = self.monitor.evaluate(0.0, human, self.ends,
                                          self.jacobians, moving, moving)
            v_r = moving[0]
            ahead = (2.0 + v_r) * PERIOD * self.config.lookahead_periods
            slack = again.separation - ahead - again.protective_distance
            self.assertEqual(slack >= -1e-9, fits, (factor, slack))

    def test_one_period_ahead_leaves_the_next_stop_in_time(self):
        # The scale chosen now, run for a control period, must leave the
        # next update room to stop on the same data a period older: S >=
        # S_p there at the measured speed. One period of look-ahead is the
        # least that does (pfl.yaml's); without it the next S_p is broken.
        human = human_with_right_hand([0.9, 0, 0.05], [1.0, 0, 0.05],
                                      [1.2, 0, 0.05])
        command = np.array([1.0, 0, 0, 0, 0, 0])
        now = 0.1                                 # data older than latency
        for periods, keeps in ((1.0, True), (2.0, True), (0.0, False)):
            config = SafetyConfig(mode="ssm", lookahead_periods=periods)
            monitor = SeparationMonitor(config, [0.05], 3.0, PERIOD, LATENCY)
            scale = monitor.evaluate(now, human, self.ends, self.jacobians,
                                     np.zeros(6), command).speed_scale
            self.assertGreater(scale, 0.05)
            moved = self.ends + [scale * PERIOD, 0.0, 0.0]
            later = monitor.evaluate(now + PERIOD, human, moved,
                                     self.jacobians, command * scale,
                                     np.zeros(6))
            self.assertEqual(not later.violation, keeps, (periods, scale))

    def evaluate_untracked(self, joint, seconds):
        untracked = np.zeros(len(UPPER_BODY))
        untracked[U[joint]] = seconds
        hidden = dataclasses.replace(self.human, untracked=untracked)
        return self.monitor.evaluate(0.05, hidden, self.ends, self.jacobians,
                                     np.zeros(6), np.zeros(6))

    def test_untracked_joint_grows_at_the_hand_speed(self):
        # The wrist is the hand capsule's end nearest the robot: its Z_d
        # grows by 2 m/s x 20 ms (within what its bones allow, see
        # TestUntrackedJoints); the tip's growth, 0.1 m farther out, does
        # not reach the nearest point (Z_d is linear along the capsule).
        seen = self.evaluate_untracked(J.WristRight, 0.0)
        wrist = self.evaluate_untracked(J.WristRight, 0.02)
        self.assertAlmostEqual(wrist.terms["Z_d"] - seen.terms["Z_d"],
                               2.0 * 0.02, places=6)
        tip = self.evaluate_untracked(J.HandTipRight, 0.02)
        self.assertAlmostEqual(tip.terms["Z_d"], seen.terms["Z_d"],
                               places=6)

    def test_measured_policy_uses_the_directed_speed(self):
        config = SafetyConfig(mode="ssm", speed_policy="measured",
                              max_acceleration=10.0, velocity_sigmas=0.0)
        monitor = SeparationMonitor(config, [0.05], 3.0, PERIOD, LATENCY)
        velocities = np.zeros((len(UPPER_BODY), 3))
        # The hand moves toward the robot (-x) at 0.5 m/s, sideways fast.
        for joint in (J.WristRight, J.HandRight, J.HandTipRight):
            velocities[U[joint]] = [-0.5, 3.0, 0.0]
        human = dataclasses.replace(self.human, velocities=velocities)
        result = monitor.evaluate(0.05, human, self.ends, self.jacobians,
                                  np.zeros(6), np.zeros(6))
        H = LATENCY + PERIOD + config.stop_delay
        # 0.5 m/s growing at 10 m/s^2 reaches the 2 m/s cap after 0.15 s.
        expected = 0.5 * H + 5.0 * H ** 2 if H < 0.15 else None
        self.assertAlmostEqual(result.terms["S_h"], expected, places=9)


class TestAccelerationByBodyPart(unittest.TestCase):
    """The measured policy's acceleration bound per body part, as SaRA
    sets them: the torso by trunk_acceleration, the rest by
    max_acceleration (S_h in closed form: the integral of min(cap,
    start + a t))."""

    def torso_near(self):
        """The torso (spine base to shoulders) 0.5 m from the robot,
        moving toward it at 0.5 m/s; every other joint 10 m away."""
        positions = np.tile([10.0, 0.0, 0.0], (len(UPPER_BODY), 1))
        positions[U[J.SpineBase]] = [0.5, 0.0, -0.3]
        positions[U[J.SpineMid]] = [0.5, 0.0, 0.0]
        positions[U[J.SpineShoulder]] = [0.5, 0.0, 0.3]
        velocities = np.zeros((len(UPPER_BODY), 3))
        for joint in (J.SpineBase, J.SpineMid, J.SpineShoulder):
            velocities[U[joint]] = [-0.5, 0.0, 0.0]
        n = len(UPPER_BODY)
        return HumanState(positions, velocities, np.full(n, 0.01),
                          np.full(n, 0.1), np.zeros(n), 0.0, True)

    @staticmethod
    def travel(start, acceleration, cap, horizon):
        reach = min((cap - start) / acceleration, horizon)
        return start * reach + acceleration * reach ** 2 / 2 + \
            cap * (horizon - reach)

    def test_the_torso_takes_the_trunk_bound(self):
        ends, jacobians = one_capsule_robot()
        H = LATENCY + PERIOD + SafetyConfig().stop_delay
        for arms, trunk in ((50.0, 20.0), (50.0, 50.0), (10.0, 10.0)):
            with self.subTest(arms=arms, trunk=trunk):
                config = SafetyConfig(
                    mode="ssm", speed_policy="measured", velocity_sigmas=0.0,
                    max_acceleration=arms, trunk_acceleration=trunk)
                result = SeparationMonitor(
                    config, [0.05], 3.0, PERIOD, LATENCY).evaluate(
                        0.05, self.torso_near(), ends, jacobians,
                        np.zeros(6), np.zeros(6))
                self.assertEqual(result.body_part,
                                 BODY_REGIONS.index("torso"))
                self.assertAlmostEqual(
                    result.terms["S_h"],
                    self.travel(0.5, trunk, config.body_speed, H), places=9)


class TestPowerAndForceLimiting(unittest.TestCase):
    """pfl mode: a pair that cannot keep S_p may meet the body part at its
    permissible contact speed, by the contact's class; never the head."""

    MASS = 5.3

    def monitor(self, boxes=(), force_limit=np.inf):
        return SeparationMonitor(SafetyConfig(mode="pfl"), [0.05], 3.0,
                                 PERIOD, LATENCY, self.MASS, boxes,
                                 force_limit)

    def scale(self, monitor, human, speed, down=False):
        """The monitor's result for the capsule moving at `speed` along
        +x (down: along -z instead)."""
        ends, jacobians = one_capsule_robot()
        if down:
            jacobians = jacobians[:, :, [2, 1, 0]] * -1.0
        command = np.array([speed, 0, 0, 0, 0, 0])
        return monitor.evaluate(0.05, human, ends, jacobians, np.zeros(6),
                                command)

    def brute_force(self, contact_class, speed):
        """The largest s on a fine grid at which the capsule's speed under
        the scaled command is within the permissible speed of the hand and
        of the forearm, whose wrist is as near (S_p cannot be kept this
        close at any speed)."""
        limit = min(permissible_speed(CAPSULE_REGIONS[name][0], self.MASS,
                                      contact_class)
                    for name in ("hand_right", "forearm_right"))
        grid = np.linspace(0.0, 1.0, 100001)
        return grid[grid * speed <= limit].max(), limit

    def near_hand(self):
        """The right hand 0.2 m from the robot, its elbow 3 m up (the upper
        arm out of reach)."""
        return human_with_right_hand([0.2, 0, 0.05], [0.3, 0, 0.05],
                                     [0.2, 0, 3.0])

    def test_a_hand_within_s_p_is_met_at_its_transient_speed(self):
        # The hand 0.2 m away: S_p is out of reach (the ssm mode stops).
        human = self.near_hand()
        ends, jacobians = one_capsule_robot()
        ssm = SeparationMonitor(SafetyConfig(mode="ssm"), [0.05], 3.0,
                                PERIOD, LATENCY).evaluate(
            0.05, human, ends, jacobians, np.zeros(6),
            np.array([3.0, 0, 0, 0, 0, 0]))
        self.assertEqual(ssm.speed_scale, 0.0)
        for speed in (0.5, 2.0, 3.0):
            result = self.scale(self.monitor(), human, speed)
            expected, limit = self.brute_force("transient", speed)
            self.assertAlmostEqual(result.speed_scale, expected, places=4)
            if speed > limit:
                self.assertEqual(result.limiting_class, "transient")
                self.assertAlmostEqual(result.permissible_speed, limit)
        # The forearm (lower arm, 1.33 m/s) limits before the hand (1.39).
        self.assertEqual(BODY_REGIONS[result.limiting_body],
                         "forearm_right")

    def pressed_on(self, speed, force_limit, step=1e-5):
        """How far [m] the capsule, at `speed` along +x (joint 0 at
        `speed` rad/s), travels on once the robot's force limit trips:
        one control period until the station reads the force, the stop
        delay, then joint 0 ramped down at 3 rad/s^2, time-stepped."""
        travel = speed * (PERIOD + SafetyConfig().stop_delay)
        while speed > 0:
            speed = max(speed - 3.0 * step, 0.0)
            travel += speed * step
        return travel

    def table(self, depth=0.28):
        """A table top `depth` - 0.2 m below the capsule's lowest point
        (3 cm: within a hand's thickness, 2 x 0.045 m + 1 cm)."""
        return FixedBox("table", np.eye(3), np.array([0.0, 0.0, -depth]),
                        np.array([1.0, 1.0, 0.2]))

    def test_a_pinned_hand_is_pressed_no_further_than_its_force(self):
        # The capsule comes down onto the table, the hand within reach.
        # The hand's clamping force is 140 N at k = 75 N/mm: with the
        # robot's force limit at 50 N, it senses the hand at 0.67 mm and
        # may go 1.2 mm further before the hand's 140 N.
        human = self.near_hand()
        room = (140.0 - 50.0) / 75e3
        for speed in (0.02, 0.1, 3.0):
            with self.subTest(speed=speed):
                result = self.scale(self.monitor((self.table(),), 50.0),
                                    human, speed, down=True)
                grid = np.linspace(0.0, 1.0, 2001)
                fits = [s for s in grid if s * speed <= self.brute_force(
                    "clamping", 1.0)[1] and self.pressed_on(
                        s * speed, 50.0, 1e-4) <= room]
                expected = max(fits)
                self.assertEqual(result.limiting_class, "clamping"
                                 if expected < 1 else "ssm")
                self.assertAlmostEqual(result.speed_scale, expected,
                                       delta=1e-3)
                self.assertLessEqual(self.pressed_on(
                    result.speed_scale * speed, 50.0), room + 1e-6)
        # Along the table top the capsule does not close on it: only the
        # clamping speed limits (the energy a pinned hand takes).
        result = self.scale(self.monitor((self.table(),), 50.0), human, 3.0)
        expected, _ = self.brute_force("clamping", 3.0)
        self.assertEqual(result.limiting_class, "clamping")
        self.assertAlmostEqual(result.speed_scale, expected, places=4)
        # The pinned hand under a force limit above its 140 N (UR's
        # default 150 N): no clamping contact at any speed; S_p holds it.
        result = self.scale(self.monitor((self.table(),), 150.0), human,
                            0.02)
        self.assertEqual((result.limiting_class, result.speed_scale),
                         ("ssm", 0.0))
        # The same table 0.5 m down: free to recoil, the transient speed.
        result = self.scale(self.monitor((self.table(0.75),), 150.0),
                            human, 3.0)
        expected, limit = self.brute_force("transient", 3.0)
        self.assertEqual(result.limiting_class, "transient")
        self.assertAlmostEqual(result.speed_scale, expected, places=4)

    def test_clamping_travel_of_each_capsule(self):
        # Hand 140 N at 75 N/mm; torso: abdomen 110 N at 10 N/mm, chest
        # 140 N at 25 N/mm, sensed at the chest's k; head never.
        self.assertAlmostEqual(clamping_travel("hand_left", 50.0),
                               90.0 / 75e3)
        self.assertAlmostEqual(clamping_travel("torso", 50.0),
                               min(110.0 / 10e3, 140.0 / 25e3) - 50.0 / 25e3)
        self.assertLess(clamping_travel("hand_right", 150.0), 0.0)
        self.assertEqual(clamping_travel("head", 50.0), -np.inf)

    def test_the_head_is_never_offered_contact(self):
        human = human_with_right_hand([10.0, 0, 0.05], [10.1, 0, 0.05],
                                      [10.3, 0, 0.05])
        positions = human.positions.copy()
        positions[U[J.Neck]] = [0.25, 0.0, 0.0]
        positions[U[J.Head]] = [0.25, 0.0, 0.2]
        head = dataclasses.replace(human, positions=positions)
        result = self.scale(self.monitor(), head, 0.1)
        self.assertEqual(BODY_REGIONS[result.limiting_body], "head")
        self.assertEqual(result.speed_scale, 0.0)


class TestClosedForms(unittest.TestCase):
    def test_largest_scale(self):
        # 2 s^2 + 3 s <= 2 -> s = 0.5; c < 0 -> 0; a = 0 -> c / b.
        np.testing.assert_allclose(largest_scale(2.0, 3.0, 2.0), 0.5)
        self.assertEqual(largest_scale(1.0, 1.0, -0.1), 0.0)
        np.testing.assert_allclose(largest_scale(0.0, 4.0, 1.0), 0.25)
        np.testing.assert_allclose(largest_scale(0.0, 0.0, 1.0), 1.0)

    def test_human_travel(self):
        # From 0.5 m/s at 10 m/s^2, capped at 2 m/s: 0.15 s to the cap.
        self.assertAlmostEqual(float(human_travel(0.5, 10.0, 2.0, 0.1)),
                               0.5 * 0.1 + 5 * 0.01)
        self.assertAlmostEqual(float(human_travel(0.5, 10.0, 2.0, 0.3)),
                               0.5 * 0.15 + 5 * 0.15 ** 2 + 2.0 * 0.15)
        self.assertAlmostEqual(float(human_travel(2.0, 0.0, 2.0, 0.2)), 0.4)
        # A start above the cap (a joint unseen for long: its velocity
        # uncertainty has grown) travels at the cap, SaRA's velocity model.
        self.assertAlmostEqual(float(human_travel(30.0, 10.0, 2.0, 0.2)),
                               0.4)

    def test_an_unseen_joints_velocity_uncertainty_is_bounded(self):
        # The measured policy with a hand whose velocity sigma is 20 m/s
        # (long unseen): S_h as at ISO's 2 m/s, not 2 x 20 m/s.
        config = SafetyConfig(mode="ssm", speed_policy="measured")
        monitor = SeparationMonitor(config, [0.05], 3.0, PERIOD, LATENCY)
        ends, jacobians = one_capsule_robot()
        human = human_with_right_hand([0.5, 0, 0.05], [0.6, 0, 0.05],
                                      [0.8, 0, 0.05])
        human = dataclasses.replace(human, velocity_sigma=np.full(
            len(UPPER_BODY), 20.0))
        result = monitor.evaluate(0.05, human, ends, jacobians, np.zeros(6),
                                  np.zeros(6))
        H = LATENCY + PERIOD + config.stop_delay
        self.assertAlmostEqual(result.terms["S_h"], config.hand_speed * H,
                               places=9)


class TestARobotPartAtRest(unittest.TestCase):
    def test_a_capsule_that_cannot_move_does_not_stop_the_arm(self):
        # Two capsules: one moving at qdot[0] along +x, one welded (zero
        # Jacobian, as the base). The hand 0.2 m from the welded one, far
        # from the moving one: S_p is violated there, yet no speed of
        # the arm changes that pair, so the arm is not slowed by it; the
        # same hand at the moving capsule stops it.
        moving, moving_jacobian = one_capsule_robot()
        welded = moving + np.array([0.0, 2.0, 0.0])
        ends = np.concatenate([moving, welded])
        jacobians = np.concatenate([moving_jacobian,
                                    np.zeros_like(moving_jacobian)])
        monitor = SeparationMonitor(SafetyConfig(mode="ssm"), [0.05, 0.05],
                                    3.0, PERIOD, LATENCY)
        command = np.array([0.3, 0, 0, 0, 0, 0])
        for y, scale in ((2.0, 1.0), (0.0, 0.0)):
            human = human_with_right_hand([0.2, y, 0.05], [0.3, y, 0.05],
                                          [0.2, y, 3.0])
            result = monitor.evaluate(0.05, human, ends, jacobians,
                                      np.zeros(6), command)
            self.assertTrue(result.violation)
            self.assertEqual(result.speed_scale, scale, y)


class TestSeparationGeometry(unittest.TestCase):
    def test_separation_against_sampled_surfaces(self):
        rng = np.random.default_rng(3)
        config = SafetyConfig()
        for _ in range(20):
            ends = rng.uniform(-0.3, 0.3, (3, 2, 3))
            radii = rng.uniform(0.02, 0.06, 3)
            monitor = SeparationMonitor(config, radii, 3.0, PERIOD, LATENCY)
            positions = rng.uniform(-0.6, 0.6, (len(UPPER_BODY), 3))
            n = len(UPPER_BODY)
            human = HumanState(positions, np.zeros((n, 3)), np.zeros(n),
                               np.zeros(n), np.zeros(n), 0.0, True)
            result = monitor.evaluate(0.0, human, ends,
                                      np.zeros((3, 2, 3, 6)), np.zeros(6),
                                      np.zeros(6))
            # Brute force: dense samples along every segment pair.
            s = np.linspace(0, 1, 401)
            best = np.inf
            for name, a, b, r_h in BODY_CAPSULES:
                pa = positions[U[a]] + s[:, None] * (positions[U[b]] -
                                                     positions[U[a]])
                for (p, q), r in zip(ends, radii):
                    pb = p + s[:, None] * (q - p)
                    d = np.linalg.norm(pa[:, None] - pb[None], axis=2).min()
                    best = min(best, d - r_h - r)
            self.assertLessEqual(result.separation, best + 1e-12)
            self.assertGreater(result.separation, best - 2e-3)


class TestHumanMotion(unittest.TestCase):
    def test_velocity_of_a_known_trajectory(self):
        rng = np.random.default_rng(0)
        velocity = np.array([0.8, -0.3, 0.2])
        state = FilterState(HumanState.invalid(), np.zeros((15, 2, 2)),
                            np.full(15, -np.inf))
        errors = []
        for k in range(90):
            t = k / 30
            z = np.tile(velocity * t, (15, 1)) + rng.normal(0, 0.01, (15, 3))
            fused = FusedSkeleton(z, np.ones(15), t, True, 2, 0,
                                  np.full(15, 0.01))
            state = kalman_step(state, fused, 10.0, 1.0, 0.5)
            if k >= 30:
                errors.append(state.human.velocities - velocity)
        errors = np.array(errors)
        rms = np.sqrt(np.mean(np.square(errors)))
        sigma = state.human.velocity_sigma[0]
        print(f"\n  Kalman velocity RMS error {rms:.3f} m/s per axis, "
              f"its sigma {sigma:.3f}, bias {np.abs(errors.mean((0, 1)))}")
        # Unbiased on a constant velocity, and no worse than the filter
        # claims (the safety layer adds velocity_sigmas of that sigma).
        self.assertLess(np.max(np.abs(errors.mean(axis=(0, 1)))), 0.05)
        self.assertLessEqual(rms, sigma)

    def test_a_joint_nobody_sees_stays_and_counts_its_untracked_time(self):
        state = FilterState(HumanState.invalid(), np.zeros((15, 2, 2)),
                            np.full(15, -np.inf))
        confidence = np.ones(15)
        for k in range(10):
            t = k / 30
            z = np.tile([0.1 * t, 0.0, 0.0], (15, 1))
            if k >= 5:
                confidence[3] = 0.0          # Head hidden from frame 5 on
                z[3] = [5.0, 5.0, 5.0]       # the fusion's stale guess
            state = kalman_step(state, FusedSkeleton(
                z, confidence, t, True, 1, 0, np.full(15, 0.01)),
                10.0, 1.0, 0.5)
        self.assertAlmostEqual(state.human.untracked[3], 5 / 30)
        self.assertEqual(state.human.untracked[0], 0.0)
        self.assertLess(np.linalg.norm(state.human.positions[3] -
                                       [0.1 * 4 / 30, 0, 0]), 0.01)


class TestUntrackedJoints(unittest.TestCase):
    """Guessed is not seen: a joint the sensors only infer grows its Z_d
    from when one last tracked it, bounded by its bones."""

    def test_an_inferred_joint_counts_as_untracked(self):
        # The head is Inferred from frame 5 on: the filter still follows
        # the sensors' guess, but its untracked time runs.
        state = FilterState(HumanState.invalid(), np.zeros((15, 2, 2)),
                            np.full(15, -np.inf))
        tracked = np.ones(15, dtype=bool)
        for k in range(10):
            t = k / 30
            z = np.tile([0.1 * t, 0.0, 0.0], (15, 1))
            if k >= 5:
                tracked[3] = False
            state = kalman_step(state, FusedSkeleton(
                z, np.ones(15), t, True, 2, 0, np.full(15, 0.01),
                tracked=tracked), 10.0, 1.0, 0.5)
        self.assertAlmostEqual(state.human.untracked[3], 5 / 30)
        self.assertEqual(state.human.untracked[0], 0.0)
        self.assertLess(np.linalg.norm(state.human.positions[3] -
                                       [0.1 * 9 / 30, 0, 0]), 0.01)


if __name__ == "__main__":
    unittest.main()
