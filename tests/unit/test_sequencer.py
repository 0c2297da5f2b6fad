"""The robot's task: the planned path of the paper's Figure 5, the timing
law that waits for a held-back robot, the start on the operator's hand,
and the sequential gate."""

import unittest

import numpy as np
from pydrake.math import RigidTransform

from cell.core.skeleton import UPPER_BODY, FusedSkeleton, JointType
from cell.robot.models import DEFAULT_DIRECTIVES, station_layout
from cell.robot.ur3_station import make_control_plant
from cell.task.sequencer import (
    ROBOT_OPERATIONS,
    TaskConfig,
    TaskSequencer,
    collaborative_zone,
    make_task_plan,
    tool_down,
)

LAYOUT = station_layout(make_control_plant(DEFAULT_DIRECTIVES))
RIGHT_HAND = UPPER_BODY.index(JointType.HandRight)


def fused_with_hand(hand):
    positions = np.tile([1.0, 0.0, 0.4], (15, 1))
    positions[RIGHT_HAND] = hand
    return FusedSkeleton(positions, np.ones(15), 0.0, True, 2)


AWAY = fused_with_hand([0.7, 0.0, 0.1])
IN_ZONE = fused_with_hand(LAYOUT.slots["B"] + [0, 0, 0.05])


class TestPlan(unittest.TestCase):
    def setUp(self):
        self.config = TaskConfig()
        self.plan = make_task_plan(LAYOUT, self.config)

    def test_seven_operations_on_continuous_paths(self):
        self.assertEqual(len(self.plan), len(ROBOT_OPERATIONS))
        segments = [s for op in self.plan for s in op]
        for a, b in zip(segments[:-1], segments[1:]):
            np.testing.assert_allclose(a.end, b.start, atol=1e-12)
        np.testing.assert_allclose(segments[0].start, segments[-1].end)

    def test_planar_at_path_height_and_vertical_to_grasp(self):
        for op in self.plan:
            for s in op:
                if s.length == 0:
                    continue
                planar = abs(s.start[2] - s.end[2]) < 1e-12
                vertical = np.allclose(s.start[:2], s.end[:2])
                self.assertTrue(planar or vertical)
                if planar:
                    self.assertAlmostEqual(s.start[2], 0.3)

    def test_collaborative_zone_entered_and_left_through_p_C(self):
        p = {s: np.array([*LAYOUT.slots[s][:2], 0.3]) for s in "ABC"}
        for index, target in ((1, "A"), (3, "B"), (5, "C")):
            op = self.plan[index]
            inside = [s for s in op if s.in_zone]
            self.assertTrue(inside[0].gate)
            np.testing.assert_allclose(inside[0].end, p["C"])
            np.testing.assert_allclose(inside[-1].start, p["C"])
            row = [s.end for s in inside if s.end[2] == 0.3]
            expected = {"A": ["C", "B", "A", "A", "B", "C"],
                        "B": ["C", "B", "B", "C"], "C": ["C", "C"]}[target]
            np.testing.assert_allclose(row[:len(expected)],
                                       [p[s] for s in expected])
            # The zone box holds every in-zone node.
            zone = collaborative_zone(LAYOUT, self.config)
            self.assertTrue(np.all(zone.contains(
                np.array([s.end for s in inside[:-1]]))))


class SequencerHarness:
    """The sequencer alone with fixed inputs, stepped by its update."""

    def __init__(self, collaboration="responsive"):
        self.dut = TaskSequencer(TaskConfig(), LAYOUT, collaboration)
        self.context = self.dut.CreateDefaultContext()
        self.set(AWAY, tcp=np.array([0.0, -0.22, 0.3]))
        self.dut.GetInputPort("controller_status").FixValue(self.context,
                                                            [0, 0, 1.0])
        self.dut.GetInputPort("human_phase").FixValue(self.context,
                                                      [0, -1, 0, 0])

    def set(self, fused=None, tcp=None, stopped=None):
        if fused is not None:
            self.dut.GetInputPort("fused").FixValue(self.context, fused)
        if tcp is not None:
            self.dut.GetInputPort("tcp_pose").FixValue(
                self.context, RigidTransform(tool_down(), tcp))
        if stopped is not None:
            self.dut.GetInputPort("controller_status").FixValue(
                self.context, [float(stopped), 0, 1.0])

    def step(self, n=1, follow=True):
        """n updates; with follow the TCP sits on the reference."""
        for _ in range(n):
            x = self.dut.EvalUniquePeriodicDiscreteUpdate(self.context)
            self.context.get_mutable_discrete_state().SetFrom(x)
            self.context.SetTime(self.context.get_time() + 0.016)
            if follow:
                self.set(tcp=self.reference()[:3])

    def reference(self):
        return self.dut.GetOutputPort("reference").Eval(self.context)

    def status(self):
        return self.dut.GetOutputPort("status").Eval(self.context)


class TestSequencer(unittest.TestCase):
    def test_starts_when_the_hand_enters_the_zone(self):
        h = SequencerHarness()
        h.step(20)
        self.assertEqual(h.status()[4], 0)       # idle
        h.set(IN_ZONE)
        h.step()
        self.assertEqual(h.status()[4], 1)
        self.assertEqual(h.status()[1], 0)       # pick_a
        self.assertEqual(h.status()[0], 1)       # first cycle

    def test_reference_waits_for_a_robot_held_back(self):
        h = SequencerHarness()
        h.set(IN_ZONE)
        h.step(30)
        moved = h.reference()[:3].copy()
        # The robot is stuck 5 cm behind: the reference stops.
        h.set(tcp=moved - [0.05, 0, 0])
        h.step(5, follow=False)
        before = h.reference()[:3].copy()
        h.step(30, follow=False)
        np.testing.assert_allclose(h.reference()[:3], before, atol=1e-9)
        np.testing.assert_array_equal(h.reference()[7:], 0.0)  # v_task = 0
        # A protective stop holds it too, even when the TCP is on it.
        h.set(tcp=before, stopped=True)
        h.step(30, follow=False)
        np.testing.assert_allclose(h.reference()[:3], before, atol=1e-9)
        h.set(stopped=False)
        h.step(30)
        self.assertGreater(np.linalg.norm(h.reference()[:3] - before), 0.01)

    def run_to_gate(self, h):
        for _ in range(5000):
            h.step()
            if h.status()[1] == 1 and h.status()[2] == 1:
                return
        self.fail("never reached the gate")

    def test_sequential_robot_waits_at_the_gate_while_the_hand_is_in(self):
        h = SequencerHarness("sequential")
        h.set(IN_ZONE)
        h.step()
        h.set(AWAY)
        self.run_to_gate(h)
        h.set(IN_ZONE)
        h.step(50)
        self.assertEqual(h.status()[3], 1)          # waiting
        self.assertEqual(h.status()[5], 0)          # not in the zone
        h.set(FusedSkeleton.invalid())              # blind: still waits
        h.step(10)
        self.assertEqual(h.status()[3], 1)
        h.set(AWAY)
        h.step(5)
        self.assertEqual(h.status()[3], 0)
        self.assertEqual(h.status()[5], 1)          # entered

    def test_responsive_robot_enters_with_the_hand_in_the_zone(self):
        h = SequencerHarness("responsive")
        h.set(IN_ZONE)
        h.step()
        self.run_to_gate(h)
        h.step(5)
        self.assertEqual(h.status()[3], 0)
        self.assertEqual(h.status()[5], 1)

    def test_inventory(self):
        h = SequencerHarness()
        stock = TaskConfig().stock
        np.testing.assert_array_equal(
            h.dut.GetOutputPort("inventory").Eval(h.context),
            [stock] * 3 + [1] * 3)
        # The operator's take A ends: A is empty.
        h.dut.GetInputPort("human_phase").FixValue(h.context, [0, 0, 0, 0])
        h.step()
        h.dut.GetInputPort("human_phase").FixValue(h.context, [0, 1, 2, 0])
        h.set(IN_ZONE)
        h.step()
        inventory = h.dut.GetOutputPort("inventory").Eval(h.context)
        self.assertEqual(inventory[3], 0)
        # Run through pick a and place a->A: a loses one, A is full again.
        h.set(AWAY)
        for _ in range(6000):
            h.step()
            if h.status()[1] == 2:
                break
        inventory = h.dut.GetOutputPort("inventory").Eval(h.context)
        self.assertEqual((inventory[0], inventory[3]), (stock - 1, 1))


if __name__ == "__main__":
    unittest.main()
