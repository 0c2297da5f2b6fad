"""`hrc-cell calibrate`: the Kinects' extrinsics estimated as a lab would,
without the simulator's ground truth, and then compared with it.

1. The operator works for a while; both free-running sensors track them.
   The slave's pose relative to the master comes from their skeletons,
   paired in time (perception.calibration.paired_skeleton_points).
2. The robot moves a marker on its gripper to known poses (its own
   kinematics says where); each sensor that sees the marker gets its pose
   in the robot base from those points.
3. A sensor that saw too few marker poses is placed by chaining the
   skeleton relative pose onto a registered sensor.
"""

import dataclasses

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator

from cell.core.skeleton import Capsules, body_capsules
from cell.human.operator import OperatorModel
from cell.perception.calibration import (
    ExtrinsicsFile,
    SensorExtrinsics,
    estimate_pose,
    paired_skeleton_points,
    pose_error,
)
from cell.perception.kinect import FrameClock, KinectSensor
from cell.perception.kinect_errors import TrackerMemory
from cell.robot.kinematics import ArmKinematics, solve_tcp_ik
from cell.robot.models import station_layout
from cell.robot.ur3_station import (
    Ur3Station,
    make_control_plant,
    set_station_configuration,
)
from cell.task.sequencer import tool_down

# Marker poses the robot visits (TCP positions, tool down, W) [m]: a grid
# over the table in front of the robot, within the UR3's reach.
MARKER_GRID = [[x, y, z] for x in (0.15, 0.3) for y in (-0.2, 0.0, 0.2)
               for z in (0.12, 0.3)]
# Fewer marker poses seen than this: the sensor is placed by the chain.
MIN_MARKER_VIEWS = 4


@dataclasses.dataclass
class CalibrationResult:
    """One sensor's calibration. method: "marker" or "skeleton chain";
    residual_rms [m] of the fit that placed it (known to a lab);
    position_error [m] and angle_error_deg against the simulated sensor's
    true pose (known only here)."""

    name: str
    X_WC: object
    method: str
    residual_rms: float
    samples: int
    position_error: float
    angle_error_deg: float


@dataclasses.dataclass
class SkeletonPairing:
    """The relative pose of the slave in the master's camera frame from
    their skeletons: residual [m], point pairs, and its error against the
    true relative pose."""

    X_MS: object
    residual_rms: float
    samples: int
    position_error: float
    angle_error_deg: float


def _skeleton_frames(scenario, sensors, duration):
    """Both sensors' frames of the operator at work (robot parked out of
    sight), each sampled on its own clock."""
    control_plant = make_control_plant(
        scenario.resolve(scenario.model_directives))
    operator = OperatorModel(scenario.operator, station_layout(control_plant),
                             "responsive", scenario.seed)
    simulator = Simulator(operator)
    context = simulator.get_mutable_context()
    operator.GetInputPort("robot_in_zone").FixValue(context, [0.0])
    instants = sorted(
        (sensor.clock.phase + k * sensor.clock.period, i, k)
        for i, sensor in enumerate(sensors)
        for k in range(sensor.clock.frame_number(duration) + 1))
    frames = [[] for _ in sensors]
    memories = [TrackerMemory.initial() for _ in sensors]
    for t, i, k in instants:
        simulator.AdvanceTo(t)
        truth = operator.GetOutputPort("skeleton").Eval(context).positions
        rng = np.random.default_rng([scenario.seed, 400, i, k])
        frame, memories[i] = sensors[i].measure(
            truth, body_capsules(truth), Capsules.none(), rng, t, t,
            memories[i])
        if frame.body_tracked:
            frames[i].append(frame)
    return frames


def _marker_views(scenario, sensors, marker_sigma, marker_samples):
    """Each sensor's view of the marker at each grid pose: (camera points,
    robot-base points) per sensor."""
    directives = scenario.resolve(scenario.model_directives)
    kinematics = ArmKinematics(make_control_plant(directives))
    views = [([], []) for _ in sensors]
    station, context, q = None, None, None
    for k, point in enumerate(MARKER_GRID):
        q = solve_tcp_ik(kinematics, RigidTransform(tool_down(), point))
        if station is None:
            station = Ur3Station(scenario.robot, directives, q)
            context = station.CreateDefaultContext()
        set_station_configuration(station, context, q)
        robot = station.GetOutputPort("robot_geometry").Eval(context)
        # A copy: translation() views the cached pose, which the next
        # configuration overwrites.
        marker = station.GetOutputPort("tcp_pose").Eval(context) \
            .translation().copy()
        for i, sensor in enumerate(sensors):
            rng = np.random.default_rng([scenario.seed, 410, i, k])
            seen = sensor.observe_marker(marker, robot, rng, marker_sigma,
                                         marker_samples)
            if seen is not None:
                views[i][0].append(seen)
                views[i][1].append(marker)
    return views


def calibrate(scenario, duration=20.0, marker_sigma=0.003,
              marker_samples=30, marker_sensors=None):
    """Calibrates the scenario's Kinects (master first) without ground
    truth; returns ([CalibrationResult per sensor], SkeletonPairing).

    marker_sigma: the marker's localization noise per axis at the noise
    reference depth [m] (a sphere fitted in a time-of-flight depth image);
    marker_samples: frames averaged at each robot pose; marker_sensors:
    the names of the sensors that look for the marker (default: all).
    """
    clock = FrameClock.of(scenario.kinects[0], 0, scenario.seed)
    sensors = [KinectSensor(config, i, scenario.seed, master=(i == 0),
                            master_clock=clock)
               for i, config in enumerate(scenario.kinects)]
    master, slave = sensors[0], sensors[1]
    frames = _skeleton_frames(scenario, sensors, duration)
    points_m, points_s, weights = paired_skeleton_points(
        frames[0], frames[1], master.config, slave.config, clock.period)
    X_MS, _ = estimate_pose(points_s, points_m, weights)
    # Refit without the pairs a left/right confusion or a guess spoilt
    # (more than three times the median distance off the first fit).
    misfit = np.linalg.norm(X_MS.multiply(points_s.T).T - points_m, axis=1)
    keep = misfit < 3.0 * np.median(misfit)
    points_m, points_s, weights = points_m[keep], points_s[keep], \
        weights[keep]
    X_MS, pairing_residual = estimate_pose(points_s, points_m, weights)
    true_MS = master.X_WC.inverse() @ slave.X_WC
    pairing = SkeletonPairing(X_MS, pairing_residual, len(points_m),
                              *pose_error(X_MS, true_MS))
    views = _marker_views(scenario, sensors, marker_sigma, marker_samples)
    placed = {}
    for i, (camera, world) in enumerate(views):
        looks = marker_sensors is None or \
            sensors[i].config.name in marker_sensors
        if looks and len(camera) >= MIN_MARKER_VIEWS:
            X_WC, residual = estimate_pose(camera, world)
            placed[i] = (X_WC, "marker", residual, len(camera))
    if not placed:
        raise ValueError("no sensor saw the marker at enough robot poses "
                         f"({MIN_MARKER_VIEWS}); move the sensors or the "
                         "marker grid")
    for i, other, X_relative in ((1, 0, X_MS), (0, 1, X_MS.inverse())):
        if i not in placed and other in placed:
            placed[i] = (placed[other][0] @ X_relative, "skeleton chain",
                         pairing_residual, len(points_m))
    results = []
    for i, sensor in enumerate(sensors):
        X_WC, method, residual, samples = placed[i]
        results.append(CalibrationResult(
            sensor.config.name, X_WC, method, residual, samples,
            *pose_error(X_WC, sensor.X_WC)))
    return results, pairing


def to_extrinsics_file(results):
    """The ExtrinsicsFile (what the fusion reads) of calibration results."""
    return ExtrinsicsFile(sensors=[
        SensorExtrinsics(
            name=r.name,
            translation=r.X_WC.translation().tolist(),
            rpy_deg=np.degrees(RollPitchYaw(r.X_WC.rotation()).vector())
            .tolist(),
            residual_rms=r.residual_rms, samples=r.samples)
        for r in results])
