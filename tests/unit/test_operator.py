"""The simulated operator: the phase timeline, human-like reaches, a
consistent body, seeded randomness and the sequential-mode wait."""

import dataclasses
import unittest

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from cell.assembly.scenario import TaskConfig
from cell.core.skeleton import UPPER_BODY_BONES, UPPER_BODY_INDICES, JointType
from cell.human.operator import (
    HUMAN_PHASES,
    Intrusion,
    OperatorConfig,
    OperatorModel,
    RandomIntrusions,
    minimum_jerk,
)
from cell.robot.models import DEFAULT_DIRECTIVES, station_layout
from cell.robot.ur3_station import make_control_plant
from cell.task.sequencer import collaborative_zone

LAYOUT = station_layout(make_control_plant(DEFAULT_DIRECTIVES))
ZONE = collaborative_zone(LAYOUT, TaskConfig())
HANDS = [JointType.HandLeft, JointType.HandTipLeft, JointType.HandRight,
         JointType.HandTipRight]


def run_operator(config, duration, collaboration="responsive",
                 occupied=lambda t: False, seed=0, step=1 / 60,
                 layout=LAYOUT, tcp=None):
    """Samples (t, phase vector, skeleton) of an operator alone (the
    gripper held at `tcp`, if given)."""
    operator = OperatorModel(config, layout, collaboration, seed)
    simulator = Simulator(operator)
    context = simulator.get_mutable_context()
    if tcp is not None:
        operator.GetInputPort("tcp_pose").FixValue(context,
                                                   RigidTransform(tcp))
    rows = []
    for t in np.arange(0.0, duration, step):
        operator.GetInputPort("robot_in_zone").FixValue(
            context, [float(occupied(t))])
        simulator.AdvanceTo(t)
        rows.append((t, operator.GetOutputPort("phase").Eval(context).copy(),
                     operator.GetOutputPort("skeleton").Eval(context)
                     .positions))
    return rows


class TestIntrusions(unittest.TestCase):
    def test_reach_for_the_gripper_at_the_configured_peak_speed(self):
        config = OperatorConfig(intrusions=[Intrusion(
            "reach_gripper", time=3.0, peak_hand_speed=2.0, hold=0.3)])
        operator = OperatorModel(config, LAYOUT, "responsive", 0)
        simulator = Simulator(operator)
        context = simulator.get_mutable_context()
        operator.GetInputPort("robot_in_zone").FixValue(context, [0.0])
        gripper = np.array([0.3, 0.05, 0.3])
        operator.GetInputPort("tcp_pose").FixValue(
            context, RigidTransform(gripper))
        hand = []
        times = np.arange(2.9, 4.2, 0.004)
        for t in times:
            simulator.AdvanceTo(t)
            hand.append(operator.GetOutputPort("skeleton").Eval(context)
                        .positions[JointType.HandRight].copy())
        hand = np.array(hand)
        speed = np.linalg.norm(np.diff(hand, axis=0), axis=1) / 0.004
        closest = np.min(np.linalg.norm(hand - gripper, axis=1))
        print(f"\n  reach_gripper: peak hand speed {speed.max():.2f} m/s, "
              f"closest to the gripper {closest:.3f} m")
        self.assertLess(closest, 0.01)
        self.assertAlmostEqual(speed.max(), 2.0, delta=0.1)

    def test_a_hand_rests_on_the_station_it_names(self):
        # hand_rest on A: the right hand 5 cm above A's slot (lying on
        # its plate) for the hold; without a station, in the collaborative
        # zone between the stations.
        slot = LAYOUT.slots["A"]
        for station, expected in (("A", slot + [0, 0, 0.05]), ("", None)):
            config = OperatorConfig(intrusions=[Intrusion(
                "hand_rest", time=3.0, peak_hand_speed=1.0, hold=2.0,
                station=station)])
            rows = run_operator(config, 4.6)
            hand = rows[-1][2][JointType.HandRight]
            if expected is not None:
                np.testing.assert_allclose(hand, expected, atol=1e-9)
            else:
                self.assertLess(abs(hand[1]), 0.07)
                self.assertGreater(np.linalg.norm(hand[:2] - slot[:2]), 0.05)

    def test_random_intrusions_are_seeded(self):
        config = OperatorConfig(random_intrusions=RandomIntrusions(
            rate_per_minute=30.0))
        a = OperatorModel(config, LAYOUT, "responsive", 4)
        b = OperatorModel(config, LAYOUT, "responsive", 4)
        c = OperatorModel(config, LAYOUT, "responsive", 5)
        drawn = [i for k in range(6) for i in a.random_intrusions(k)]
        self.assertGreater(len(drawn), 15)       # about 30 in 60 s
        self.assertEqual(drawn, [i for k in range(6)
                                 for i in b.random_intrusions(k)])
        self.assertNotEqual(drawn, [i for k in range(6)
                                    for i in c.random_intrusions(k)])
        for k in range(6):
            for i in a.random_intrusions(k):
                self.assertTrue(10 * k <= i.time < 10 * (k + 1))
                self.assertTrue(1.0 <= i.peak_hand_speed <= 2.0)


class TestOperator(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.config = OperatorConfig()
        cls.rows = run_operator(cls.config, 115.0)

    def test_phase_timeline_follows_the_scenario(self):
        starts = {}
        for t, phase, _ in self.rows:
            key = (int(phase[0]), int(phase[1]))
            starts.setdefault(key, phase[2])
        expected = self.config.start_delay + np.concatenate(
            [[0], np.cumsum(self.config.durations.as_array())])
        for i, name in enumerate(HUMAN_PHASES):
            # Phase starts are the nominal ends (no drift), to one 16 ms
            # tick at the very first start.
            self.assertAlmostEqual(starts[(0, i)], expected[i], delta=0.017,
                                   msg=name)
        self.assertAlmostEqual(starts[(1, 0)] - starts[(0, 0)],
                               sum(self.config.durations.as_array()),
                               places=6)

    def test_reaches_are_minimum_jerk_at_the_configured_peak_speed(self):
        t = np.array([r[0] for r in self.rows])
        hand = np.array([r[2][JointType.HandRight] for r in self.rows])
        speed = np.linalg.norm(np.diff(hand, axis=0), axis=1) / np.diff(t)
        # Take A: the reach out from the work position.
        reach = (t[1:] > 0.5) & (t[1:] < 1.2)
        peak = np.max(speed[reach])
        self.assertAlmostEqual(peak, self.config.peak_hand_speed, delta=0.06)
        self.assertTrue(1.0 <= peak <= 1.6)
        # The bell shape: the peak is at the middle of the reach.
        moving = reach & (speed > 0.05)
        times = t[1:][moving]
        middle = (times[0] + times[-1]) / 2
        self.assertAlmostEqual(t[1:][reach][np.argmax(speed[reach])], middle,
                               delta=0.04)
        self.assertAlmostEqual(minimum_jerk(0.0, 1.0, 0.5), 0.5)

    def test_the_body_keeps_its_bone_lengths(self):
        lengths = np.array([[np.linalg.norm(p[UPPER_BODY_INDICES[a]] -
                                            p[UPPER_BODY_INDICES[b]])
                             for a, b in UPPER_BODY_BONES]
                            for _, _, p in self.rows[::20]])
        np.testing.assert_allclose(lengths.std(axis=0), 0.0, atol=1e-9)
        upper_arm = UPPER_BODY_BONES.index((10, 11))
        self.assertAlmostEqual(lengths[0, upper_arm], 0.186 * 1.75)

    def test_takes_reach_into_the_zone_and_lean_the_torso(self):
        in_zone = {}
        for t, phase, p in self.rows:
            if ZONE.contains(p[HANDS]).any():
                in_zone.setdefault(HUMAN_PHASES[int(phase[1])], 0)
                in_zone[HUMAN_PHASES[int(phase[1])]] += 1
        self.assertEqual(set(in_zone), {"take_A", "take_B", "take_C"})
        leans = [p[JointType.SpineShoulder][0] for _, phase, p in self.rows
                 if int(phase[1]) == 2]
        rest = self.rows[0][2][JointType.SpineShoulder][0]
        self.assertLess(min(leans), rest - 0.1)   # leans toward the robot

    def test_seeded_randomness(self):
        config = dataclasses.replace(self.config, duration_jitter=0.05,
                                     target_jitter=0.01, stature_jitter=0.05)
        a = run_operator(config, 4.0, seed=3, step=0.25)
        b = run_operator(config, 4.0, seed=3, step=0.25)
        c = run_operator(config, 4.0, seed=4, step=0.25)
        np.testing.assert_array_equal(a[-1][2], b[-1][2])
        self.assertFalse(np.allclose(a[-1][2], c[-1][2]))

    def test_sequential_operator_waits_while_the_zone_is_occupied(self):
        occupied = lambda t: t < 20.0 or 30.0 <= t < 60.0  # noqa: E731
        rows = run_operator(self.config, 70.0, "sequential", occupied)
        for t, phase, p in rows:
            if occupied(t):
                self.assertFalse(ZONE.contains(p[HANDS]).any(),
                                 f"hand in the occupied zone at {t:.2f} s")
        takes = [(t, phase) for t, phase, _ in rows
                 if int(phase[1]) == 0 and phase[3] == 0]
        self.assertAlmostEqual(takes[0][0], 20.0, delta=0.02)
        # Take B (due at 34.5 s) waits for the second occupation to end.
        take_b = next(t for t, phase, _ in rows
                      if int(phase[1]) == 2 and phase[3] == 0)
        self.assertGreaterEqual(take_b, 60.0)


if __name__ == "__main__":
    unittest.main()


class TestHeading(unittest.TestCase):
    """A cell turned about W's z axis, the operator turned with it, gives
    the same body turned: the heading turns what the operator reaches for
    into their own frame and their body back out of it."""

    def test_a_turned_cell_gives_the_turned_body(self):
        angle = 35.0
        c, s = np.cos(np.radians(angle)), np.sin(np.radians(angle))
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        turned_layout = dataclasses.replace(
            LAYOUT, slots={k: R @ v for k, v in LAYOUT.slots.items()})
        intrusion = [Intrusion("reach_gripper", time=2.0,
                               peak_hand_speed=2.0, hold=0.3)]
        base = OperatorConfig(target_jitter=0.02, intrusions=intrusion)
        turned = dataclasses.replace(
            base, heading_deg=angle,
            position=(R[:2, :2] @ base.position).tolist(),
            work_right=(R @ base.work_right).tolist(),
            work_left=(R @ base.work_left).tolist())
        gripper = np.array([0.3, 0.05, 0.3])
        straight, turned_body = (
            np.array([row[2] for row in run_operator(
                config, 12.0, seed=3, step=0.1, layout=layout, tcp=tcp)])
            for config, layout, tcp in ((base, LAYOUT, gripper),
                                        (turned, turned_layout, R @ gripper)))
        # The body moved (a take and the reach for the gripper) ...
        self.assertGreater(np.ptp(straight[:, JointType.HandRight], axis=0)
                           .max(), 0.2)
        # ... and the turned cell's is the same body, turned.
        np.testing.assert_allclose(turned_body, straight @ R.T, atol=1e-9)
        # The operator faces the row: the shoulders' line is turned too.
        shoulders = turned_body[:, JointType.ShoulderRight] - \
            turned_body[:, JointType.ShoulderLeft]
        np.testing.assert_allclose(
            np.degrees(np.arctan2(shoulders[:, 1], shoulders[:, 0])),
            90.0 + angle, atol=1e-6)

    def test_reach_follows_the_heading(self):
        from cell.human.body import reachable
        target = [0.45, 0.0, 0.05]
        self.assertTrue(reachable(1.75, [0.8, 0.0], -0.9, target))
        # Turned half round, the operator has the target behind them.
        self.assertFalse(reachable(1.75, [0.8, 0.0], -0.9, target, 180.0))
        # Cell and operator turned together: the same answer.
        c, s = np.cos(np.radians(-40)), np.sin(np.radians(-40))
        R = np.array([[c, -s], [s, c]])
        self.assertTrue(reachable(1.75, R @ [0.8, 0.0], -0.9,
                                  [*(R @ target[:2]), target[2]], -40.0))
