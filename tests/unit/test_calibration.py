"""Calibration of the Kinects without ground truth: the marker fits, the
skeleton pairing and its chained fallback, against the true poses."""

import unittest

import numpy as np

from cell.assembly.scenario import load_scenario
from cell.experiments.calibration import calibrate
from cell.perception.calibration import estimate_pose
from tests.unit.perception_rig import SCENARIO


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
