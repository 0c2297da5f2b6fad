"""A test rig: the UR3 station and the potential-field controller in closed
loop, following a straight-line reference, with a scripted operator (the
fused skeleton comes from a function of time)."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from cell.control.controller import AvoidanceConfig, PotentialFieldController
from cell.control.equations import REFERENCE_SIZE, make_reference
from cell.core.skeleton import UPPER_BODY, FusedSkeleton, JointType
from cell.robot.kinematics import ArmKinematics, solve_tcp_ik
from cell.robot.models import DEFAULT_DIRECTIVES
from cell.robot.ur3_station import (
    RobotConfig,
    Ur3Station,
    make_control_plant,
    set_station_configuration,
)
from cell.task.sequencer import tool_down

FAR = np.array([3.0, 0.0, 0.5])
RIGHT_HAND = UPPER_BODY.index(JointType.HandRight)


def skeleton_with_hand(hand, stamp):
    """All 15 joints far away except the right hand at `hand` (or none)."""
    positions = np.tile(FAR, (len(UPPER_BODY), 1))
    if hand is not None:
        positions[RIGHT_HAND] = hand
    return FusedSkeleton(positions, np.ones(len(UPPER_BODY)), stamp, True, 2)


class ScriptedSkeleton(LeafSystem):
    """A fused skeleton whose right hand is at hand(t) (None: away)."""

    def __init__(self, hand):
        super().__init__()
        self._hand = hand
        self.DeclareAbstractOutputPort(
            "fused", lambda: AbstractValue.Make(FusedSkeleton.invalid()),
            lambda context, output: output.set_value(skeleton_with_hand(
                self._hand(context.get_time()), context.get_time())),
            prerequisites_of_calc={self.time_ticket()})


class LineReference(LeafSystem):
    """The TCP reference along a straight line at constant speed (tool
    down), starting at t = 0 and resting at the end."""

    def __init__(self, start, end, speed):
        super().__init__()
        self._start, self._end = np.array(start), np.array(end)
        self._length = np.linalg.norm(self._end - self._start)
        self._speed = speed
        self.DeclareVectorOutputPort(
            "reference", REFERENCE_SIZE, self._Calc,
            prerequisites_of_calc={self.time_ticket()})

    def _Calc(self, context, output):
        s = min(self._speed * context.get_time(), self._length)
        direction = (self._end - self._start) / self._length
        velocity = np.zeros(6)
        if s < self._length:
            velocity[:3] = self._speed * direction
        output.SetFromVector(make_reference(
            RigidTransform(tool_down(), self._start + s * direction),
            velocity))


def closed_loop(start, end, speed, hand, duration, config=None,
                sample=0.016, faults=()):
    """Runs the loop (with the controller's `faults`); returns per-sample
    arrays: t, tcp (n, 3), stopped, min_distance, command (n, 6),
    repulsive TCP velocity (n, 3), reason, q (n, 6) measured."""
    control_plant = make_control_plant(DEFAULT_DIRECTIVES)
    q0 = solve_tcp_ik(ArmKinematics(control_plant),
                      RigidTransform(tool_down(), start))
    builder = DiagramBuilder()
    station = builder.AddSystem(Ur3Station(RobotConfig(),
                                                 DEFAULT_DIRECTIVES, q0))
    controller = builder.AddSystem(PotentialFieldController(
        config or AvoidanceConfig(), control_plant, faults=faults))
    skeleton = builder.AddSystem(ScriptedSkeleton(hand))
    reference = builder.AddSystem(LineReference(start, end, speed))
    builder.Connect(skeleton.get_output_port(),
                    controller.GetInputPort("fused"))
    builder.Connect(reference.get_output_port(),
                    controller.GetInputPort("reference"))
    builder.Connect(station.GetOutputPort("q"), controller.GetInputPort("q"))
    builder.Connect(station.GetOutputPort("qdot"),
                    controller.GetInputPort("qdot"))
    builder.Connect(controller.GetOutputPort("qdot_command"),
                    station.GetInputPort("qdot_command"))
    builder.ExportInput(station.GetInputPort("gripper_command"), "gripper")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    set_station_configuration(station, context, q0)
    diagram.GetInputPort("gripper").FixValue(context, [0.085])
    station_context = station.GetMyContextFromRoot(context)
    controller_context = controller.GetMyContextFromRoot(context)
    rows = []
    for t in np.arange(sample, duration, sample):
        simulator.AdvanceTo(t)
        status = controller.GetOutputPort("status").Eval(controller_context)
        diagnostics = controller.GetOutputPort("diagnostics").Eval(
            controller_context)
        rows.append((t, station.GetOutputPort("tcp_pose").Eval(
            station_context).translation().copy(), status[0], status[2],
            controller.GetOutputPort("qdot_command").Eval(
                controller_context).copy(), diagnostics.repulsive[4].copy(),
            status[1], station.GetOutputPort("q").Eval(
                station_context).copy()))
    return {name: np.array([row[i] for row in rows]) for i, name in
            enumerate(("t", "tcp", "stopped", "min_distance", "command",
                       "repulsive", "reason", "q"))}


def line_distance(points, start, end):
    """Distance of points (n, 3) from the segment start-end."""
    start, end = np.array(start), np.array(end)
    direction = (end - start) / np.linalg.norm(end - start)
    offsets = points - start
    along = np.clip(offsets @ direction, 0, np.linalg.norm(end - start))
    return np.linalg.norm(offsets - along[:, None] * direction, axis=1)
