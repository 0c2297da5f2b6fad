"""The checks a scenario can only pass once its models are loaded: every
control point on a frame of the robot, every point of the task's path in
the UR3's reach with the tool down. Each failure names the scenario field
that caused it."""

import numpy as np
from pydrake.math import RigidTransform

from cell.core.errors import CellInputError
from cell.robot.kinematics import ArmKinematics, solve_tcp_ik
from cell.robot.ur3_station import make_control_plant
from cell.task.sequencer import tool_down


def _reachable_field(scenario, point):
    """The scenario field that put a task point where it is."""
    task = scenario.task
    if np.allclose(point[:2], task.home) and point[2] == task.path_height:
        return "task.home"
    if np.allclose(point[:2], task.gate) and point[2] == task.path_height:
        return "task.gate"
    if point[2] == task.path_height:
        return "task.path_height"
    return "model_directives"          # a grasp point on a modelled cube


def home_configuration(scenario):
    """The UR3's joint positions at the task's home (tool down at
    task.home, path_height); raises CellInputError when out of reach."""
    control_plant = make_control_plant(
        scenario.resolve(scenario.model_directives))
    return check_reachable(scenario, ArmKinematics(control_plant), [])


def check_reachable(scenario, kinematics, plan):
    """Every point of the task's path is reachable with the tool down (the
    IK converges); returns the joint positions at home. Raises
    CellInputError naming the field that put a point out of reach."""
    task = scenario.task
    home = np.array([*task.home, task.path_height])
    return solve_task_points(scenario, kinematics, plan)[
        tuple(np.round(home, 9))]


def solve_task_points(scenario, kinematics, plan):
    """{point (rounded to 1e-9 m): joint positions} for home and every
    point of the task's path, the tool down. Raises CellInputError naming
    the field that put a point out of reach."""
    task = scenario.task
    home = np.array([*task.home, task.path_height])
    points = [home] + [p for operation in plan for segment in operation
                       for p in (segment.start, segment.end)]
    solved = {}
    for point in points:
        key = tuple(np.round(point, 9))
        if key in solved:
            continue
        try:
            solved[key] = solve_tcp_ik(kinematics,
                                       RigidTransform(tool_down(), point))
        except ValueError:
            raise CellInputError(
                scenario.source or "<scenario>",
                f"{_reachable_field(scenario, point)}: the UR3 cannot put "
                f"its TCP at {np.round(point, 3).tolist()} with the tool "
                "down (out of reach)") from None
    return solved


def check_control_points(scenario, control_plant):
    """Every control point is on a frame of the robot model; raises
    CellInputError naming the field otherwise."""
    for i, point in enumerate(scenario.avoidance.control_points):
        if not control_plant.HasFrameNamed(point.body):
            robot = control_plant.GetModelInstanceByName("ur3")
            frames = sorted(
                control_plant.get_body(b).name()
                for b in control_plant.GetBodyIndices(robot))
            raise CellInputError(
                scenario.source or "<scenario>",
                f"avoidance.control_points[{i}].body: the robot model has "
                f"no frame {point.body!r} (its links: {frames})")
