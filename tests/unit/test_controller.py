"""The potential-field controller: equation (1) at the paper's values, a
hand-computed equation (4), straight paths, evasion, the protective stop,
singularities, and failing closed."""

import math
import unittest

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from cell.control.controller import (
    AvoidanceConfig,
    PotentialFieldController,
    StopReason,
)
from cell.control.equations import (
    damped_pseudoinverses,
    make_reference,
    reference_pose_error,
    repulsive_speed,
    symmetric_eigen,
)
from cell.core.faults import Fault, wrist_tilt
from cell.core.rates import CONTROL_PERIOD
from cell.core.skeleton import FusedSkeleton
from cell.robot.kinematics import (
    VELOCITY_LIMITS,
    ArmKinematics,
    pose_error,
    solve_tcp_ik,
)
from cell.robot.models import DEFAULT_DIRECTIVES
from cell.robot.ur3_station import make_control_plant
from cell.task.sequencer import tool_down
from tests.unit.control_rig import (
    closed_loop,
    line_distance,
    skeleton_with_hand,
)

START, END = [0.3, -0.12, 0.3], [0.3, 0.12, 0.3]


class TestDampedPseudoinverses(unittest.TestCase):
    def test_jacobi_eigenpairs_equal_lapacks(self):
        rng = np.random.default_rng(8)
        for n in (3, 6):
            for _ in range(20):
                J = rng.normal(size=(n, 6))
                values, vectors = symmetric_eigen(J @ J.T)
                expected = np.linalg.eigvalsh(J @ J.T)[::-1]
                np.testing.assert_allclose(values, expected, atol=1e-12)
                np.testing.assert_allclose(
                    vectors @ np.diag(values) @ vectors.T, J @ J.T,
                    atol=1e-12)
                np.testing.assert_allclose(vectors.T @ vectors, np.eye(n),
                                           atol=1e-12)

    def test_batch_equals_each_partial_jacobians_own_inverse(self):
        # Zero-padded partial Jacobians (3 x 6, k own columns) in one batch:
        # each equals numpy's pinv of its 3 x k block away from
        # singularities, with zero rows for the padding.
        rng = np.random.default_rng(3)
        ranks = [2, 3, 4, 6]
        J = np.zeros((4, 3, 6))
        for b, k in enumerate(ranks):
            J[b, :, :k] = rng.normal(size=(3, k))
        inverses = damped_pseudoinverses(J, ranks, 0.04, 1e-6)
        for b, k in enumerate(ranks):
            np.testing.assert_allclose(inverses[b, :k],
                                       np.linalg.pinv(J[b, :, :k]),
                                       atol=1e-12)
            np.testing.assert_array_equal(inverses[b, k:], 0.0)

    def test_damping_near_a_singularity_is_the_closed_form(self):
        # Smallest singular value 0.01 below the 0.04 threshold: lambda^2 =
        # (1 - (0.01 / 0.04)^2) 0.04^2, and the inverse is J^T (J J^T +
        # lambda^2 I)^-1.
        U, _ = np.linalg.qr(np.random.default_rng(4).normal(size=(3, 3)))
        V, _ = np.linalg.qr(np.random.default_rng(5).normal(size=(3, 3)))
        J = U @ np.diag([1.0, 0.5, 0.01]) @ V.T
        lam2 = (1 - (0.01 / 0.04) ** 2) * 0.04 ** 2
        expected = J.T @ np.linalg.inv(J @ J.T + lam2 * np.eye(3))
        np.testing.assert_allclose(
            damped_pseudoinverses(J[None], [3], 0.04, 0.04)[0], expected,
            atol=1e-12)


class TestReferencePoseError(unittest.TestCase):
    def test_equals_the_rigid_transform_pose_error(self):
        # The controller reads the desired pose straight from the reference
        # vector; Drake's RigidTransform arithmetic must agree.
        rng = np.random.default_rng(6)
        for _ in range(20):
            X_desired, X_actual = (RigidTransform(
                RotationMatrix(RollPitchYaw(rng.uniform(-3, 3, 3))),
                rng.uniform(-1, 1, 3)) for _ in range(2))
            np.testing.assert_allclose(
                reference_pose_error(make_reference(X_desired), X_actual),
                pose_error(X_desired, X_actual), atol=1e-9)


class TestRepulsiveSpeed(unittest.TestCase):
    def test_equation_1_at_the_paper_values(self):
        rho = 0.4
        np.testing.assert_allclose(
            repulsive_speed(np.array([0.0, rho / 2, rho])),
            [0.2980, 0.1500, 0.0020], atol=5e-5)
        self.assertLess(repulsive_speed(2 * rho), 1e-5)
        # The closed form, anywhere.
        d = 0.123
        self.assertAlmostEqual(
            repulsive_speed(d, 0.25, 0.5, 7.0),
            0.25 / (1 + math.exp((2 * d / 0.5 - 1) * 7.0)))
        self.assertLess(repulsive_speed(1e6), 1e-300)   # no overflow


class TestOneUpdate(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.plant = make_control_plant(DEFAULT_DIRECTIVES)
        cls.kinematics = ArmKinematics(cls.plant)
        cls.q = solve_tcp_ik(cls.kinematics,
                             RigidTransform(tool_down(), [0.3, 0.0, 0.3]))

    def controller(self, **changes):
        return PotentialFieldController(AvoidanceConfig(**changes),
                                        self.plant)

    def test_equation_4_by_hand(self):
        """All 15 joints at one point P: each cluster's nearest point and
        its d_i, then qdot = J^+ (v_rep,5 + v_task + K e) + sum_i
        J_part,i^+ v_rep,i with Jacobians taken by finite differences."""
        P = np.array([0.55, 0.05, 0.42])
        fused = FusedSkeleton(np.tile(P, (15, 1)), np.ones(15), 0.0, True, 2)
        X = self.kinematics.evaluate(self.q).X_WT
        v_task = np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.0])
        # Exact pseudo-inverses: no damping above a 1e-3 singular value.
        out = self.controller(singular_threshold=1e-3).compute(
            0.0, fused, self.q, np.zeros(6), make_reference(X, v_task))
        # Independent computation.
        h = 1e-6

        def points(q):
            return self.kinematics.evaluate(q).points

        def tcp(q):
            return self.kinematics.evaluate(q).X_WT.translation()
        J_points = np.stack([(points(self.q + h * e) - points(self.q - h * e))
                             / (2 * h) for e in np.eye(6)], axis=-1)
        p = points(self.q)
        clusters = [[0, 1, 2], [3, 4, 5], [6], [7], [8]]
        counts = [2, 3, 4, 6, 6]
        v_rep = []
        chosen = []
        for members in clusters:
            d = np.linalg.norm(p[members] - P, axis=1)
            i = members[int(np.argmin(d))]
            chosen.append(i)
            dist = np.linalg.norm(p[i] - P)
            V = 0.3 / (1 + math.exp((2 * dist / 0.4 - 1) * 5))
            v_rep.append(V * (p[i] - P) / dist)
        # Geometric TCP Jacobian: translation by finite differences; the
        # angular part of a revolute chain from the analytic kinematics.
        J = self.kinematics.evaluate(self.q).tcp_jacobian.copy()
        J[:3] = np.stack([(tcp(self.q + h * e) - tcp(self.q - h * e)) / (2*h)
                          for e in np.eye(6)], axis=1)
        v_res = v_task.copy()
        v_res[:3] += v_rep[4]
        expected = np.linalg.pinv(J) @ v_res
        for c in range(4):
            k = counts[c]
            expected[:k] += np.linalg.pinv(J_points[chosen[c]][:, :k]) @ \
                v_rep[c]
        np.testing.assert_array_equal(out.cluster_points, chosen)
        np.testing.assert_allclose(out.repulsive, v_rep, atol=1e-12)
        np.testing.assert_allclose(out.qdot, expected, rtol=1e-5, atol=1e-7)
        self.assertFalse(out.stopped)

    def test_commands_stay_within_limits_near_a_singularity(self):
        # Wrist singularity: q5 = 0 aligns the wrist-1 and wrist-3 axes.
        q = self.q.copy()
        q[4] = 1e-4
        result = self.kinematics.evaluate(q)
        v_task = np.array([0.05, 0.05, 0.0, 0.3, 0.0, 0.0])
        far = skeleton_with_hand(None, 0.0)
        out = self.controller().compute(
            0.0, far, q, np.zeros(6), make_reference(result.X_WT, v_task))
        # The undamped inverse would ask for far more than the joints have.
        undamped = np.linalg.pinv(result.tcp_jacobian) @ v_task
        print(f"\n  near the wrist singularity: undamped "
              f"{np.max(np.abs(undamped) / VELOCITY_LIMITS):.0f}x the limit, "
              f"commanded {np.max(np.abs(out.qdot) / VELOCITY_LIMITS):.2f}x")
        self.assertGreater(np.max(np.abs(undamped) / VELOCITY_LIMITS), 10)
        self.assertEqual(out.reason, StopReason.NONE)   # it turns away
        self.assertTrue(np.all(np.isfinite(out.qdot)))
        self.assertTrue(np.all(np.abs(out.qdot) <= VELOCITY_LIMITS + 1e-12))

    def test_fails_closed(self):
        controller = self.controller()
        X = self.kinematics.evaluate(self.q).X_WT
        reference = make_reference(X, np.array([0.05, 0, 0, 0, 0, 0]))
        fresh = skeleton_with_hand(None, 1.0)
        cases = [
            (FusedSkeleton.invalid(), self.q, StopReason.SKELETON_INVALID),
            (fresh, self.q, StopReason.SKELETON_STALE),
            (skeleton_with_hand(None, 10.0), np.full(6, np.nan),
             StopReason.BAD_ROBOT_STATE),
        ]
        for fused, q, reason in cases:
            out = controller.compute(10.0, fused, q, np.zeros(6), reference)
            self.assertTrue(out.stopped)
            self.assertEqual(out.reason, reason)
            np.testing.assert_array_equal(out.qdot, 0.0)
        moving = controller.compute(10.0, skeleton_with_hand(None, 9.9),
                                    self.q, np.zeros(6), reference)
        self.assertFalse(moving.stopped)

    def test_stop_has_hysteresis(self):
        controller = self.controller(rho_min=0.15, resume_hysteresis=0.03)
        p_tcp = self.kinematics.evaluate(self.q).X_WT.translation()
        X = self.kinematics.evaluate(self.q).X_WT
        reference = make_reference(X)

        def at(distance, stopped):
            hand = p_tcp + [0.0, 0.0, -distance]
            return controller.compute(0.0, skeleton_with_hand(hand, 0.0),
                                      self.q, np.zeros(6), reference,
                                      stopped=stopped).stopped
        self.assertTrue(at(0.14, stopped=False))
        self.assertFalse(at(0.16, stopped=False))
        self.assertTrue(at(0.17, stopped=True))     # within the hysteresis
        self.assertFalse(at(0.19, stopped=True))


class TestWristSingularity(unittest.TestCase):
    def setUp(self):
        plant = make_control_plant(DEFAULT_DIRECTIVES)
        self.kinematics = ArmKinematics(plant)
        self.controller = PotentialFieldController(AvoidanceConfig(), plant)
        self.q = solve_tcp_ik(self.kinematics,
                              RigidTransform(tool_down(), START))

    def test_a_command_into_the_singularity_stops_one_away_is_obeyed(self):
        # Wrist 2 at 8.6 deg from its singularity (q5 = 0), at rest; the
        # reference is the pose with wrist 2 turned on to 2.9 deg (toward)
        # or back to 17 deg (away).
        q = self.q.copy()
        q[4] = -0.15
        far = skeleton_with_hand(None, 0.0)
        for target, reason in ((-0.05, StopReason.WRIST_SINGULARITY),
                               (-0.30, StopReason.NONE)):
            goal = q.copy()
            goal[4] = target
            reference = make_reference(self.kinematics.evaluate(goal).X_WT)
            out = self.controller.compute(0.0, far, q, np.zeros(6),
                                          reference)
            self.assertEqual(out.reason, reason, target)
            self.assertEqual(out.stopped, reason != StopReason.NONE)
            if out.stopped:
                np.testing.assert_array_equal(out.qdot, 0.0)
            else:
                self.assertLess(out.qdot[4], 0.0)       # turning away

    def test_a_tool_turned_into_the_wrist_singularity_stops_short(self):
        # The fault turns the tool's reference about wrist 2 by up to 90
        # deg, from where the task holds it (q5 = -90 deg) onto the
        # singularity (q5 = 0), over 1 s, and back over the next.
        fault = Fault("wrist_singularity", "both", time=0.5, duration=2.0,
                      angle=90.0)
        self.assertAlmostEqual(wrist_tilt([fault], 1.5), math.pi / 2)
        run = closed_loop(START, END, 0.02, lambda t: None, 7.0,
                          faults=[fault])
        q5 = run["q"][:, 4]
        to_singularity = np.degrees(np.abs(
            np.remainder(q5 + math.pi / 2, math.pi) - math.pi / 2))
        closest = to_singularity.min()
        stopped = run["reason"] == StopReason.WRIST_SINGULARITY
        print(f"\n  tool turned onto the wrist singularity: wrist 2 "
              f"stopped {closest:.1f} deg from it (limit "
              f"{AvoidanceConfig().wrist_singularity_angle:.0f} deg), "
              f"{stopped.sum() * 0.016:.2f} s stopped")
        self.assertAlmostEqual(to_singularity[0], 90.0, delta=1.0)
        self.assertTrue(np.any(stopped))
        # The arm, braking on the speedj ramp, ends no nearer than the
        # controller's angle: measured on the joint.
        self.assertGreaterEqual(closest,
                                AvoidanceConfig().wrist_singularity_angle)
        # Once the tool turns back the arm follows it (overshooting: the
        # speedj ramp's 3 rad/s^2 brakes slower than K = 4/s asks for a
        # 90 deg error) and settles where the task holds it.
        after = run["t"] > 2.5
        self.assertFalse(np.any(stopped[after]))
        self.assertGreater(to_singularity[after].min(), 30.0)
        self.assertAlmostEqual(to_singularity[-1], 90.0, delta=1.0)


class TestClosedLoop(unittest.TestCase):
    def test_straight_path_without_a_human(self):
        run = closed_loop(START, END, 0.05, lambda t: None, 6.0)
        deviation = line_distance(run["tcp"], START, END)
        print(f"\n  straight path: max deviation {deviation.max() * 1e3:.2f}"
              f" mm, final error "
              f"{np.linalg.norm(run['tcp'][-1] - END) * 1e3:.2f} mm")
        self.assertLess(deviation.max(), 2e-3)
        self.assertLess(np.linalg.norm(run["tcp"][-1] - END), 2e-3)
        # The command changes only at the 62.5 Hz updates.
        changes = np.flatnonzero(np.any(np.diff(run["command"], axis=0) != 0,
                                        axis=1)) + 1
        self.assertGreater(len(changes), 100)
        np.testing.assert_allclose(
            np.remainder(run["t"][changes] - 1e-9, CONTROL_PERIOD),
            CONTROL_PERIOD, atol=2e-3)

    def test_hand_beside_the_path_bends_it_away_then_it_rejoins(self):
        # The hand 0.2 m in front of the path (+x, the operator's side)
        # from 1.5 s to 3.0 s, while the TCP passes y = 0 at 2.4 s.
        hand = np.array([0.5, 0.0, 0.28])
        run = closed_loop(START, END, 0.05,
                          lambda t: hand if 1.5 <= t < 3.0 else None, 8.0)
        deviation = line_distance(run["tcp"], START, END)
        peak = int(np.argmax(deviation))
        print(f"\n  hand beside the path: deviation {deviation[peak] * 1e3:.1f}"
              f" mm at t = {run['t'][peak]:.2f} s, "
              f"{deviation[-1] * 1e3:.2f} mm at the end")
        self.assertGreater(deviation[peak], 0.01)
        self.assertTrue(1.5 <= run["t"][peak] <= 3.3)
        offset = run["tcp"][peak] - [0.3, run["tcp"][peak][1], 0.3]
        self.assertLess(offset[0], -0.005)     # away from the hand (-x)
        while_near = (run["t"] > 1.6) & (run["t"] < 3.0)
        self.assertTrue(np.all(run["repulsive"][while_near, 0] < 0))
        self.assertEqual(run["stopped"].max(), 0.0)
        self.assertLess(deviation[-1], 2e-3)   # back on the path
        self.assertLess(np.linalg.norm(run["tcp"][-1] - END), 3e-3)

    def test_hand_on_the_path_stops_the_robot_until_it_withdraws(self):
        config = AvoidanceConfig()
        hand = np.array([0.3, 0.08, 0.24])   # 0.21 m ahead of the TCP
        run = closed_loop(START, END, 0.05,
                          lambda t: hand if t < 6.0 else None, 10.0, config)
        moving = np.any(run["command"] != 0, axis=1)
        closest_moving = run["min_distance"][moving].min()
        stopped_for = run["stopped"].sum() * 0.016
        print(f"\n  hand on the path: stopped {stopped_for:.1f} s, closest "
              f"control point while moving "
              f"{closest_moving:.3f} m (rho_min {config.rho_min} m)")
        self.assertGreater(run["stopped"].sum(), 10)
        self.assertGreaterEqual(closest_moving, config.rho_min)
        # Released only beyond rho_min + hysteresis, once the hand left.
        releases = np.flatnonzero(np.diff(run["stopped"]) < 0) + 1
        self.assertTrue(len(releases) >= 1)
        for i in releases:
            self.assertGreater(run["min_distance"][i],
                               config.rho_min + config.resume_hysteresis)
        self.assertEqual(run["stopped"][-1], 0.0)
        self.assertLess(np.linalg.norm(run["tcp"][-1] - END), 3e-3)


if __name__ == "__main__":
    unittest.main()
