"""Extrinsic calibration of the Kinects: each camera's pose in the world
frame from corresponding 3-D points (Kabsch / Umeyama without scale),
gathered while the operator moves in front of the sensors."""

import dataclasses

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator

from cell.core.skeleton import Capsules, TrackingState, body_capsules
from cell.human.operator import OperatorModel
from cell.perception.kinect import KINECT_PERIOD, KinectSensor
from cell.robot.models import station_layout
from cell.robot.ur3_station import make_control_plant
from cell.runs.scenario import ExtrinsicsFile, SensorExtrinsics


def estimate_pose(points_camera, points_world):
    """X_WC minimizing sum |X_WC p_C - p_W|^2 over corresponding points
    (n, 3) (Umeyama 1991 with unit scale); returns (X_WC, residual RMS)."""
    p_C = np.asarray(points_camera, dtype=float)
    p_W = np.asarray(points_world, dtype=float)
    if p_C.shape != p_W.shape or len(p_C) < 3:
        raise ValueError("need at least 3 corresponding points")
    mean_C, mean_W = p_C.mean(axis=0), p_W.mean(axis=0)
    covariance = (p_W - mean_W).T @ (p_C - mean_C)
    U, _, Vt = np.linalg.svd(covariance)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    t = mean_W - R @ mean_C
    residual = p_C @ R.T + t - p_W
    return (RigidTransform(RotationMatrix(R), t),
            float(np.sqrt(np.mean(np.sum(residual**2, axis=1)))))


@dataclasses.dataclass
class CalibrationResult:
    """One sensor's calibration, with its error against the simulated
    sensor's true pose (known here, unknown on a real cell)."""

    name: str
    X_WC: object
    residual_rms: float
    samples: int
    position_error: float
    angle_error_deg: float


def calibrate(scenario, duration=20.0):
    """Calibrates every Kinect of a scenario.

    The operator does its work cycle for `duration` seconds; each sensor
    measures it (noise, field of view, self-occlusion) and its Tracked
    joints are paired with the world-frame joints of the reference. On a
    real cell the reference is a tracked marker (e.g. held at the robot's
    TCP); here it is the simulator's ground truth.
    """
    control_plant = make_control_plant(
        scenario.resolve(scenario.model_directives))
    layout = station_layout(control_plant)
    operator = OperatorModel(scenario.operator, layout, "responsive",
                             scenario.seed)
    simulator = Simulator(operator)
    context = simulator.get_mutable_context()
    operator.GetInputPort("robot_in_zone").FixValue(context, [0.0])
    sensors = [KinectSensor(config, i, scenario.seed, master=(i == 0))
               for i, config in enumerate(scenario.kinects)]
    pairs = [([], []) for _ in sensors]
    no_robot = Capsules.none()
    for k in range(int(duration / KINECT_PERIOD)):
        t = k * KINECT_PERIOD
        simulator.AdvanceTo(t)
        truth = operator.GetOutputPort("skeleton").Eval(context).positions
        body = body_capsules(truth)
        for i, sensor in enumerate(sensors):
            rng = np.random.default_rng([scenario.seed, 400, i, k])
            frame = sensor.measure(truth, body, no_robot, rng, t, t)
            tracked = frame.tracking == TrackingState.Tracked
            pairs[i][0].append(frame.positions[tracked])
            pairs[i][1].append(truth[tracked])
    results = []
    for sensor, (camera, world) in zip(sensors, pairs):
        camera, world = np.vstack(camera), np.vstack(world)
        X_WC, residual = estimate_pose(camera, world)
        true = sensor.X_WC
        angle = RotationMatrix(true.rotation().inverse() @ X_WC.rotation()
                               ).ToAngleAxis().angle()
        results.append(CalibrationResult(
            sensor.config.name, X_WC, residual, len(camera),
            float(np.linalg.norm(X_WC.translation() - true.translation())),
            float(np.degrees(angle))))
    return results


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
