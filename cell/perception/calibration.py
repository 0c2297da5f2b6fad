"""Extrinsic calibration of the Kinects without ground truth: rigid fits
of corresponding 3-D points (Umeyama 1991 without scale), from what a lab
has. The sensors' relative pose comes from their skeletons of the same
person, paired in time; each sensor's pose in the robot base comes from a
marker on the gripper, which the robot moves to known poses."""

import dataclasses
import math
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from cell.core.errors import CellInputError
from cell.core.skeleton import UPPER_BODY_INDICES, TrackingState
from cell.perception.kinect_errors import group_values

# The skeleton joints paired between the sensors: the upper body's, whose
# systematic offsets are smallest on the torso (they are weighted by the
# inverse of each group's variance).
_PAIRED = UPPER_BODY_INDICES


def estimate_pose(points_camera, points_world, weights=None):
    """X_WC minimizing sum w |X_WC p_C - p_W|^2 over corresponding points
    (n, 3) (Umeyama 1991 with unit scale); returns (X_WC, weighted
    residual RMS)."""
    p_C = np.asarray(points_camera, dtype=float)
    p_W = np.asarray(points_world, dtype=float)
    if p_C.shape != p_W.shape or len(p_C) < 3:
        raise ValueError("need at least 3 corresponding points")
    w = np.ones(len(p_C)) if weights is None else np.asarray(weights, float)
    w = w / w.sum()
    mean_C, mean_W = w @ p_C, w @ p_W
    covariance = (p_W - mean_W).T @ ((p_C - mean_C) * w[:, None])
    U, _, Vt = np.linalg.svd(covariance)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    t = mean_W - R @ mean_C
    residual = p_C @ R.T + t - p_W
    return (RigidTransform(RotationMatrix(R), t),
            float(np.sqrt(w @ np.sum(residual**2, axis=1))))


def pose_error(X_estimated, X_true):
    """(position error [m], angle error [deg]) between two poses."""
    angle = RotationMatrix(X_true.rotation().inverse() @
                           X_estimated.rotation()).ToAngleAxis().angle()
    return (float(np.linalg.norm(X_estimated.translation() -
                                 X_true.translation())),
            float(np.degrees(angle)))


def paired_skeleton_points(frames_a, frames_b, config_a, config_b,
                           period):
    """Corresponding joints of two sensors' frames of the same person.

    Each frame of b is paired with a's two frames around its sample time
    (at most one period apart), a's joints interpolated to b's instant;
    a joint counts when both sensors track it in all three frames.
    Returns (points in a's camera frame, points in b's, weights), the
    weights the inverse variance of the two sensors' joint errors.
    """
    stamps = np.array([f.sample_time for f in frames_a])
    sigma = np.hypot(
        group_values(config_a.noise_torso, config_a.noise_limbs,
                     config_a.noise_hands),
        group_values(config_b.noise_torso, config_b.noise_limbs,
                     config_b.noise_hands))
    bias = np.hypot(
        group_values(config_a.bias_torso, config_a.bias_limbs,
                     config_a.bias_hands),
        group_values(config_b.bias_torso, config_b.bias_limbs,
                     config_b.bias_hands))
    weight = 1.0 / (np.square(sigma) + np.square(bias))
    points_a, points_b, weights = [], [], []
    tracked = TrackingState.Tracked
    for frame in frames_b:
        k = int(np.searchsorted(stamps, frame.sample_time))
        if not 0 < k < len(stamps) or stamps[k] - stamps[k - 1] > \
                1.5 * period:
            continue
        before, after = frames_a[k - 1], frames_a[k]
        s = (frame.sample_time - before.sample_time) / (
            after.sample_time - before.sample_time)
        both = ((frame.tracking == tracked) & (before.tracking == tracked) &
                (after.tracking == tracked))
        joints = _PAIRED[both[_PAIRED]]
        if len(joints) == 0:
            continue
        points_a.append((1 - s) * before.positions[joints] +
                        s * after.positions[joints])
        points_b.append(frame.positions[joints])
        weights.append(weight[joints])
    if not points_a:
        raise ValueError("the sensors never tracked the same joints at "
                         "the same time")
    return np.vstack(points_a), np.vstack(points_b), np.concatenate(weights)


@dataclasses.dataclass
class SensorExtrinsics:
    """One sensor's calibrated pose X_WC."""

    name: str = ""
    translation: list[float] = dataclasses.field(
        default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_deg: list[float] = dataclasses.field(
        default_factory=lambda: [0.0, 0.0, 0.0])
    residual_rms: float = 0.0
    samples: int = 0

    def pose(self):
        return RigidTransform(RollPitchYaw(np.radians(self.rpy_deg)),
                              self.translation)


@dataclasses.dataclass
class ExtrinsicsFile:
    """What `hrc-cell calibrate` writes and the fusion reads."""

    sensors: list[SensorExtrinsics] = dataclasses.field(default_factory=list)


def load_extrinsics(file, kinects):
    """X_WC of each of the `kinects` (their configs): from the calibration
    file `file` (what `hrc-cell calibrate` wrote) if one is given, else
    their nominal poses. Raises CellInputError naming the file and what is
    wrong with it."""
    poses = [k.pose() for k in kinects]
    if not file:
        return poses
    if not Path(file).is_file():
        raise CellInputError(file, "extrinsics file not found "
                             "(run `hrc-cell calibrate` to make it)")
    try:
        loaded = yaml_load_typed(schema=ExtrinsicsFile, filename=file)
    except Exception as e:
        raise CellInputError(file, f"cannot load extrinsics: {e}") from None
    by_name = {s.name: s for s in loaded.sensors}
    for i, kinect in enumerate(kinects):
        if kinect.name not in by_name:
            raise CellInputError(file, f"no extrinsics for sensor "
                                 f"{kinect.name!r}")
        k = [s.name for s in loaded.sensors].index(kinect.name)
        for field in ("translation", "rpy_deg"):
            values = getattr(by_name[kinect.name], field)
            if len(values) != 3 or not all(math.isfinite(v)
                                           for v in values):
                raise CellInputError(file, f"sensors[{k}].{field}: needs 3 "
                                     f"finite numbers, not {values}")
        poses[i] = by_name[kinect.name].pose()
    return poses
