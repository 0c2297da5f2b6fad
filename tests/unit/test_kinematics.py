"""The UR3 model against UR's DH table, and every Jacobian against a finite
difference of the kinematics."""

import math
from pathlib import Path
import sys
import unittest

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable

from cell.robot.kinematics import (
    ArmKinematics,
    flange_pose_dh,
    pose_error,
    rotation_vector,
    solve_tcp_ik,
)
from cell.robot.models import DEFAULT_DIRECTIVES
from cell.robot.ur3_station import (
    RobotConfig,
    Ur3Station,
    make_control_plant,
)

ROOT = Path(__file__).resolve().parents[2]


class TestFlangeKinematics(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.kinematics = ArmKinematics(make_control_plant(DEFAULT_DIRECTIVES))

    def test_plant_flange_equals_dh_product(self):
        rng = np.random.default_rng(1)
        worst_p, worst_r = 0.0, 0.0
        for _ in range(250):
            q = rng.uniform(-math.pi, math.pi, 6)
            X = self.kinematics.flange_pose(q).GetAsMatrix4()
            T = flange_pose_dh(q)
            worst_p = max(worst_p, np.max(np.abs(X[:3, 3] - T[:3, 3])))
            worst_r = max(worst_r, np.max(np.abs(X[:3, :3] - T[:3, :3])))
        self.assertLess(worst_p, 1e-9)
        self.assertLess(worst_r, 1e-9)

    def test_dh_zero_configuration_closed_form(self):
        # At q = 0 the flange is at (a2 + a3, -(d4 + d6), d1 - d5).
        T = flange_pose_dh(np.zeros(6))
        np.testing.assert_allclose(
            T[:3, 3], [-0.24365 - 0.21325, -(0.11235 + 0.0819),
                       0.1519 - 0.08535], atol=1e-12)

    def test_dh_rejects_wrong_shape(self):
        with self.assertRaises(ValueError):
            flange_pose_dh(np.zeros(5))

    def test_committed_urdf_is_generated_from_the_table(self):
        sys.path.insert(0, str(ROOT / "tools"))
        try:
            import generate_ur3_urdf
        finally:
            sys.path.pop(0)
        self.assertEqual((ROOT / "models" / "ur3.urdf").read_text(),
                         generate_ur3_urdf.make_urdf())


class TestJacobians(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.kinematics = ArmKinematics(make_control_plant(DEFAULT_DIRECTIVES))

    def _configurations(self):
        rng = np.random.default_rng(7)
        return [rng.uniform(-math.pi, math.pi, 6) for _ in range(20)]

    def test_tcp_jacobian_matches_finite_difference(self):
        h = 1e-6
        for q in self._configurations():
            result = self.kinematics.evaluate(q)
            fd = np.empty((6, 6))
            for j in range(6):
                dq = np.zeros(6)
                dq[j] = h
                plus = self.kinematics.evaluate(q + dq).X_WT
                minus = self.kinematics.evaluate(q - dq).X_WT
                fd[:3, j] = (plus.translation() - minus.translation()) / (2*h)
                dR = plus.rotation().matrix() @ minus.rotation().matrix().T
                fd[3:, j] = rotation_vector(dR) / (2 * h)
            np.testing.assert_allclose(result.tcp_jacobian, fd, atol=1e-6)

    def test_point_jacobians_match_finite_difference(self):
        h = 1e-6
        for q in self._configurations():
            result = self.kinematics.evaluate(q)
            for j in range(6):
                dq = np.zeros(6)
                dq[j] = h
                fd = (self.kinematics.evaluate(q + dq).points
                      - self.kinematics.evaluate(q - dq).points) / (2 * h)
                np.testing.assert_allclose(
                    result.point_jacobians[:, :, j], fd, atol=1e-6)

    def test_compiled_kinematics_match_drakes_own(self):
        # The kinematics run their own compiled chain built from the
        # plant's joint frames: the TCP pose and spatial Jacobian, every
        # control point and each capsule's ends and Jacobians must be what
        # Drake computes for the same frames, and locate() (no Jacobians)
        # must agree with evaluate().
        station = Ur3Station(RobotConfig(), DEFAULT_DIRECTIVES,
                                   np.zeros(6))
        capsules = station.capsules
        plant = make_control_plant(DEFAULT_DIRECTIVES)
        kinematics = ArmKinematics(plant, capsules=capsules)
        context, world = plant.CreateDefaultContext(), plant.world_frame()
        self.assertEqual(len(capsules), 11)
        tcp = plant.GetFrameByName("tcp")
        for q in self._configurations():
            result = kinematics.evaluate(q)
            plant.SetPositions(context, q)
            np.testing.assert_allclose(
                result.X_WT.GetAsMatrix4(),
                tcp.CalcPoseInWorld(context).GetAsMatrix4(), atol=1e-12)
            spatial = plant.CalcJacobianSpatialVelocity(
                context, JacobianWrtVariable.kV, tcp, np.zeros(3), world,
                world)
            np.testing.assert_allclose(
                result.tcp_jacobian, np.vstack([spatial[3:], spatial[:3]]),
                atol=1e-12)
            for i, point in enumerate(kinematics.control_points):
                frame = plant.GetFrameByName(point.body)
                np.testing.assert_allclose(
                    result.points[i], plant.CalcPointsPositions(
                        context, frame, np.asarray(point.offset, float),
                        world).ravel(), atol=1e-12)
                np.testing.assert_allclose(
                    result.point_jacobians[i],
                    plant.CalcJacobianTranslationalVelocity(
                        context, JacobianWrtVariable.kV, frame,
                        np.asarray(point.offset, float), world, world),
                    atol=1e-12)
            for i, capsule in enumerate(capsules):
                frame = plant.GetBodyByName(
                    capsule.body, plant.GetModelInstanceByName(capsule.model)
                ).body_frame()
                ends = np.array([capsule.start, capsule.end]).T
                np.testing.assert_allclose(
                    result.capsule_ends[i],
                    plant.CalcPointsPositions(context, frame, ends, world).T,
                    atol=1e-12)
                J = plant.CalcJacobianTranslationalVelocity(
                    context, JacobianWrtVariable.kV, frame, ends, world,
                    world).reshape(2, 3, 6)
                np.testing.assert_allclose(result.capsule_jacobians[i], J,
                                           atol=1e-12)
            X_WT, ends = kinematics.locate(q)
            np.testing.assert_allclose(ends, result.capsule_ends, atol=1e-15)
            np.testing.assert_allclose(X_WT.GetAsMatrix4(),
                                       result.X_WT.GetAsMatrix4(), atol=1e-15)

    def test_partial_jacobian_columns_beyond_the_link_are_zero(self):
        result = self.kinematics.evaluate(self._configurations()[0])
        for i, k in enumerate(self.kinematics.joint_counts):
            np.testing.assert_array_equal(result.point_jacobians[i][:, k:],
                                          0.0)
        # Upper arm: joints 1-2; forearm 1-3; wrist 1 housing 1-4.
        np.testing.assert_array_equal(self.kinematics.joint_counts,
                                      [2, 2, 2, 3, 3, 3, 4, 6, 6])

    def test_nine_points_in_five_clusters(self):
        np.testing.assert_array_equal(self.kinematics.clusters,
                                      [1, 1, 1, 2, 2, 2, 3, 4, 5])

    def test_rejects_nan_configuration(self):
        with self.assertRaises(ValueError):
            self.kinematics.evaluate([0, 0, math.nan, 0, 0, 0])


class TestPoseHelpers(unittest.TestCase):
    def test_rotation_vector_round_trip(self):
        rng = np.random.default_rng(3)
        for angle in [0.0, 1e-8, 0.3, 2.0, math.pi - 1e-9, math.pi]:
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            matrix = RotationMatrix(AngleAxis(angle, axis)).matrix()
            w = rotation_vector(matrix)
            self.assertAlmostEqual(np.linalg.norm(w), angle, places=6)
            if 1e-6 < angle < math.pi - 1e-6:
                np.testing.assert_allclose(w / angle, axis, atol=1e-9)

    def test_ik_reaches_every_station_node(self):
        kinematics = ArmKinematics(make_control_plant(DEFAULT_DIRECTIVES))
        down = RotationMatrix.MakeXRotation(math.pi)
        for p in [[0.26, 0.12, 0.3], [0.26, -0.12, 0.3], [-0.2, -0.17, 0.03]]:
            X = RigidTransform(down, p)
            q = solve_tcp_ik(kinematics, X)
            self.assertLess(np.linalg.norm(
                pose_error(X, kinematics.evaluate(q).X_WT)), 1e-9)


if __name__ == "__main__":
    unittest.main()
