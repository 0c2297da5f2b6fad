"""The force the robot presses into the operator with, for the station's
force limit: k of the body region over the robot's own travel into the
body (its contact point's speed, checked by a finite difference of the
capsule ends), at most the overlap."""

import unittest

import numpy as np
from pydrake.systems.analysis import Simulator

from cell.control.safety import BODY_REGIONS
from cell.core.rates import CONTROL_PERIOD
from cell.robot.kinematics import ArmKinematics
from cell.robot.models import DEFAULT_DIRECTIVES
from cell.robot.ur3_station import (
    RobotConfig,
    Ur3Station,
    make_control_plant,
)
from cell.task.contacts import ContactForce

HAND = BODY_REGIONS.index("hand_right")
# Annex A's spring constant of the hand [N/m] (75 N/mm).
K_HAND = 75e3
Q = np.array([2.7, -1.65, 1.0, -0.92, -1.571, -2.0])
QDOT = np.array([0.0, 0.3, -0.2, 0.0, 0.0, 0.0])
GRIPPER = 9          # a robot capsule of the gripper


class TestContactForce(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        capsules = Ur3Station(RobotConfig(), DEFAULT_DIRECTIVES, Q).capsules
        cls.kinematics = ArmKinematics(make_control_plant(DEFAULT_DIRECTIVES),
                                       capsules=capsules)
        # The capsule's mid point's speed by a finite difference: the
        # body lies straight ahead of it (the normal points back).
        h = 1e-6
        ends = [cls.kinematics.evaluate(Q + s * h * QDOT).capsule_ends[
            GRIPPER].mean(axis=0) for s in (-1, 1)]
        cls.speed = np.linalg.norm(ends[1] - ends[0]) / (2 * h)
        cls.normal = -(ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])

    def forces(self, clearances, qdot=QDOT, normal=None):
        """The contact force after each control sample, with the right
        hand at `clearances` [m] from the gripper capsule's mid point."""
        normal = self.normal if normal is None else normal
        system = ContactForce(self.kinematics)
        simulator = Simulator(system)
        context = simulator.get_mutable_context()
        system.GetInputPort("q").FixValue(context, Q)
        system.GetInputPort("qdot").FixValue(context, qdot)
        forces = []
        for k, c in enumerate(clearances):
            system.GetInputPort("clearance").FixValue(
                context, [c, HAND, GRIPPER, 0.5, *normal])
            simulator.AdvanceTo((k + 0.5) * CONTROL_PERIOD)
            forces.append(system.GetOutputPort("contact_force").Eval(
                context)[0])
        return np.array(forces)

    def test_the_robot_pressing_in(self):
        # Its travel a period is speed x 16 ms; the depth it pressed is
        # that sum, at most the overlap.
        step = self.speed * CONTROL_PERIOD
        self.assertGreater(step, 1e-3)
        overlaps = np.array([0.0, 0.5, 3.0, 10.0]) * step
        forces = self.forces([0.001, *(-overlaps[1:])])
        expected = [0.0, 0.5 * step, 2 * step, 3 * step]
        np.testing.assert_allclose(forces, K_HAND * np.array(expected),
                                   rtol=1e-4)

    def test_a_body_moving_into_a_still_robot_presses_nothing(self):
        forces = self.forces([0.0, -0.004, -0.010, -0.020],
                             qdot=np.zeros(6))
        np.testing.assert_allclose(forces, 0.0)
        # Nor a robot moving away from it.
        forces = self.forces([0.0, -0.004, -0.010], normal=-self.normal)
        np.testing.assert_allclose(forces, 0.0)

    def test_the_depth_is_forgotten_when_the_contact_ends(self):
        step = self.speed * CONTROL_PERIOD
        forces = self.forces([-0.02, -0.02, 0.001, -0.02])
        np.testing.assert_allclose(forces, K_HAND * np.array(
            [step, 2 * step, 0.0, step]), rtol=1e-4)


if __name__ == "__main__":
    unittest.main()
