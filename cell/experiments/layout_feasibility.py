"""Whether a candidate layout can work at all, decided without simulating
it: the stations lie on the table and apart, the UR3 reaches every task
point with the tool down and its joints away from their limits, a small
operator reaches every collaborative station, and both Kinects see the
work area. Each check names what failed; the search records the reason
and never simulates the candidate."""

import math

import numpy as np
from pydrake.geometry import Box
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from cell.assembly.checks import solve_task_points
from cell.core.errors import CellInputError
from cell.human.body import reachable
from cell.robot.kinematics import ArmKinematics
from cell.robot.models import (
    STATION_NAMES,
    add_cell_models,
    station_layout,
)
from cell.robot.ur3_station import fixed_boxes
from cell.task.sequencer import TaskSequencer

# The smallest operator the cell is laid out for [m]: ISO 7250's 5th
# percentile of adult stature, as the studies draw it (1.55-1.95 m).
SMALL_OPERATOR_STATURE = 1.55
# Two stations' plates closer than this [m] overlap for a hand's work.
STATION_GAP = 0.01
# Where the hand closes on a cube: above its top [m] (the operator's
# hand targets, cell/human/operator.py).
GRASP_HEIGHT = 0.03


def _footprint(p_W, R_WB, half_size):
    """A box's footprint on the floor plan of W: (xy centre, the 2 x 2
    rotation of its z-turn, xy half extents)."""
    return (np.asarray(p_W)[:2], np.asarray(R_WB)[:2, :2],
            np.asarray(half_size)[:2])


def footprint_corners(footprint):
    """The four xy corners in W (4, 2) of a footprint."""
    centre, R, half = footprint
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    return centre + (signs * half) @ R.T


def _extents(footprint):
    """The xy half extents in W of a footprint's axis-aligned bounds."""
    _, R, half = footprint
    return np.abs(R) @ half


def cell_plant(directives):
    """A finalized continuous plant of the models with its SceneGraph:
    one parse serves every check (kinematics, the footprints)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_cell_models(plant, directives)
    plant.Finalize()
    return plant, scene_graph


def table_and_stations(plant, scene_graph):
    """The footprints (_footprint) of the table top (its collision box)
    and of each station's plate (its drawn box: a 5 mm plate has no
    collision geometry)."""
    table, = [_footprint(box.p_WB, box.R_WB, box.half_size)
              for box in fixed_boxes(plant, scene_graph)
              if box.name.startswith("table::")]
    inspector = scene_graph.model_inspector()
    context = plant.CreateDefaultContext()
    stations = {}
    for name in STATION_NAMES:
        plate = plant.GetBodyByName(
            "plate", plant.GetModelInstanceByName(f"station_{name}"))
        X_WB = plant.EvalBodyPoseInWorld(context, plate)
        for geometry in plant.GetVisualGeometriesForBody(plate):
            shape = inspector.GetShape(geometry)
            if isinstance(shape, Box):
                X_WG = X_WB @ inspector.GetPoseInFrame(geometry)
                stations[name] = _footprint(
                    X_WG.translation(), X_WG.rotation().matrix(),
                    np.array(shape.size()) / 2)
    return table, stations


def _check_table(plant, scene_graph):
    table, stations = table_and_stations(plant, scene_graph)
    table_c, table_R, table_h = table
    for name, footprint in stations.items():
        # The plate's corners in the table's own frame.
        corners = (footprint_corners(footprint) - table_c) @ table_R
        if np.any(np.abs(corners) > table_h + 1e-9):
            return f"station {name} at {np.round(footprint[0], 3).tolist()}" \
                   " is off the table"
    names = sorted(stations)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            # Their axis-aligned bounds: the plates are square to the robot.
            if np.all(np.abs(stations[a][0] - stations[b][0]) <
                      _extents(stations[a]) + _extents(stations[b]) +
                      STATION_GAP):
                return f"stations {a} and {b} overlap"
    return None


def _check_arm(scenario, control_plant, joint_margin):
    """(why the arm cannot do the task or None, the StationLayout)."""
    layout = station_layout(control_plant)
    sequencer = TaskSequencer(scenario.task, layout, scenario.collaboration,
                              scenario.robot.gripper_open_width)
    try:
        solved = solve_task_points(scenario, ArmKinematics(control_plant),
                                   sequencer.plan)
    except CellInputError as e:
        return e.problem, layout
    lower = control_plant.GetPositionLowerLimits() + joint_margin
    upper = control_plant.GetPositionUpperLimits() - joint_margin
    for point, q in solved.items():
        if np.any(q < lower) or np.any(q > upper):
            return f"the UR3 reaches {np.round(point, 3).tolist()} only " \
                   f"within {joint_margin} rad of a joint limit", layout
    return None, layout


def _check_operator(scenario, layout):
    operator = scenario.operator
    for s in "ABC":
        target = layout.cube_top(s) + [0.0, 0.0, GRASP_HEIGHT]
        if not reachable(SMALL_OPERATOR_STATURE, operator.position,
                         operator.floor_z, target, operator.heading_deg):
            return f"an operator of {SMALL_OPERATOR_STATURE} m at " \
                   f"{np.round(operator.position, 3).tolist()} cannot " \
                   f"reach station {s}"
    return None


def work_area(scenario, layout):
    """The points the Kinects must see (W, (n, 3)): where the hands take
    the cubes at A, B and C, and where they rest to work."""
    operator = scenario.operator
    points = [layout.cube_top(s) + [0.0, 0.0, GRASP_HEIGHT] for s in "ABC"]
    points += [operator.work_right, operator.work_left]
    return np.array(points, dtype=float)


def _check_kinects(scenario, layout):
    points = work_area(scenario, layout)
    for kinect in scenario.kinects:
        X_CW = kinect.pose().inverse()
        tan_h = math.tan(math.radians(kinect.horizontal_fov_deg) / 2)
        tan_v = math.tan(math.radians(kinect.vertical_fov_deg) / 2)
        for p_W in points:
            x, y, depth = X_CW.multiply(p_W)
            if not (kinect.min_range <= depth <= kinect.max_range and
                    abs(x) <= tan_h * depth and abs(y) <= tan_v * depth):
                return f"Kinect {kinect.name} does not see " \
                       f"{np.round(p_W, 3).tolist()} (outside its field " \
                       "of view or range)"
    return None


def infeasibility(scenario, directives, joint_margin):
    """Why a candidate cannot work (a sentence), or None when it passes
    every check. `directives` is the path of its model directives."""
    plant, scene_graph = cell_plant(directives)
    reason = _check_table(plant, scene_graph)
    if reason:
        return reason
    reason, layout = _check_arm(scenario, plant, joint_margin)
    return reason or _check_operator(scenario, layout) or \
        _check_kinects(scenario, layout)
