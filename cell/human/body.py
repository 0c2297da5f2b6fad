"""The operator's body: segment lengths from the stature, the torso's
forward lean that brings the hands within reach, two-link arm inverse
kinematics with a natural elbow, and the reach envelope the layout
search checks. Computed in the operator's own frame (facing -x, their
right along +y); heading_rotation turns it into W."""

import math

import numba
import numpy as np
from pydrake.math import RotationMatrix

from cell.core.skeleton import JointType

J = JointType

# The arm joints skeleton_at computes, per side, in the order it fills them.
_ARM_JOINTS = ("Shoulder", "Elbow", "Wrist", "Hand", "HandTip", "Thumb")
_RIGHT_ARM = np.array([J[f"{name}Right"] for name in _ARM_JOINTS])
_LEFT_ARM = np.array([J[f"{name}Left"] for name in _ARM_JOINTS])
_SPINE_MID, _SPINE_SHOULDER = int(J.SpineMid), int(J.SpineShoulder)
_NECK_JOINT, _HEAD_JOINT = int(J.Neck), int(J.Head)
LATERAL = np.array([0.0, 1.0, 0.0])       # the operator's right
# The order of Body's lengths in the array upper_body takes.
(_TRUNK, _NECK, _HEAD, _SHOULDER_HALF_WIDTH, _SHOULDER_DROP, _UPPER_ARM,
 _FOREARM, _WRIST_TO_HAND, _HAND_TO_TIP) = range(9)


@numba.njit(cache=True)
def _lean_for(pelvis, right_hand, left_hand, lengths):
    """The smallest forward lean (up to 45 deg) that brings both hands
    within 92 % of arm reach (bisection)."""
    reach = lengths[_UPPER_ARM] + lengths[_FOREARM] + lengths[_WRIST_TO_HAND]
    limit2 = (0.92 * reach) ** 2
    rise = lengths[_TRUNK] - lengths[_SHOULDER_DROP]
    half_width = lengths[_SHOULDER_HALF_WIDTH]
    # Each hand relative to the pelvis and, sideways, to its shoulder (the
    # right one at +y).
    hands = np.empty((2, 3))
    hands[0] = right_hand - pelvis
    hands[1] = left_hand - pelvis
    hands[0, 1] -= half_width
    hands[1, 1] += half_width
    if _fits(hands, 0.0, rise, limit2):
        return 0.0
    low, high = 0.0, math.radians(45)
    for _ in range(12):
        middle = (low + high) / 2
        if _fits(hands, middle, rise, limit2):
            high = middle
        else:
            low = middle
    return high


@numba.njit(cache=True)
def _fits(hands, lean, rise, limit2):
    """Whether both hands are within reach (limit2: its square) at a lean."""
    ux, uz = -math.sin(lean) * rise, math.cos(lean) * rise
    for i in range(2):
        x, y, z = hands[i]
        if not (x - ux) ** 2 + y * y + (z - uz) ** 2 <= limit2:
            return False
    return True


def heading_rotation(heading_deg):
    """R_WO: the operator's own frame O (in which they face -x, their
    right along +y) in W, for a heading [deg] about W's z axis."""
    return RotationMatrix.MakeZRotation(math.radians(heading_deg)).matrix()


def reachable(stature, position, floor_z, target, heading_deg=0.0):
    """Whether an operator of `stature` standing at `position` (the
    pelvis on the floor plan, W) and facing `heading_deg` can put a hand
    on `target` (W) in front of their shoulders: within the model's own
    envelope (_lean_for: 92 % of arm reach, leaning forward up to 45
    deg), with either hand."""
    body = Body(stature)
    R_OW = heading_rotation(heading_deg).T
    pelvis = R_OW @ [*position[:2], floor_z + body.pelvis_height]
    target = R_OW @ np.asarray(target, dtype=float)
    reach = body.upper_arm + body.forearm + body.wrist_to_hand
    if not target[0] < pelvis[0]:       # behind the shoulders
        return False
    hands = [target - pelvis - [0.0, side, 0.0]
             for side in (body.shoulder_half_width, -body.shoulder_half_width)]
    return any(_fits(np.array([hand, hand]), lean,
                     body.trunk - body.shoulder_drop, (0.92 * reach) ** 2)
               for hand in hands
               for lean in np.linspace(0.0, math.radians(45), 10))


@numba.njit(cache=True)
def _unit(x, y, z):
    """The unit vector along (x, y, z), as three floats."""
    norm = math.sqrt(x * x + y * y + z * z)
    return x / norm, y / norm, z / norm


@numba.njit(cache=True)
def _arm(p, joints, shoulder, hand, outward, lengths):
    """Fills one arm's joints (indices `joints`, in _ARM_JOINTS' order) of
    p for a hand target: two-link IK, the elbow hanging down and slightly
    outward, as people hold it."""
    sx, sy, sz = shoulder
    rx, ry, rz = _unit(hand[0] - sx, hand[1] - sy, hand[2] - sz)
    hx, hy, hz = _unit(rx, ry, rz - 0.5)               # hand direction
    w = lengths[_WRIST_TO_HAND]
    ax, ay, az = hand[0] - w * hx - sx, hand[1] - w * hy - sy, \
        hand[2] - w * hz - sz
    distance = math.sqrt(ax * ax + ay * ay + az * az)
    ax, ay, az = ax / distance, ay / distance, az / distance
    l1, l2 = lengths[_UPPER_ARM], lengths[_FOREARM]
    distance = min(distance, 0.999 * (l1 + l2))
    along = (l1**2 + distance**2 - l2**2) / (2 * distance)
    radius = math.sqrt(max(l1**2 - along**2, 0.0))
    # The pole: down and outward, orthogonal to the shoulder-wrist axis.
    px, py, pz = 0.0, 0.35 * outward, -1.0
    dot = py * ay + pz * az
    px, py, pz = _unit(px - dot * ax, py - dot * ay, pz - dot * az)
    wrist = np.array([sx + distance * ax, sy + distance * ay,
                      sz + distance * az])
    hand_dir = np.array([hx, hy, hz])
    p[joints[0]] = shoulder
    p[joints[1]] = (sx + along * ax + radius * px,
                    sy + along * ay + radius * py,
                    sz + along * az + radius * pz)
    p[joints[2]] = wrist
    p[joints[3]] = wrist + w * hand_dir
    p[joints[4]] = p[joints[3]] + lengths[_HAND_TO_TIP] * hand_dir
    p[joints[5]] = wrist + 0.6 * w * hand_dir - 0.03 * outward * LATERAL


@numba.njit(cache=True)
def upper_body(p, pelvis, right_hand, left_hand, lengths, min_lean):
    """Fills the torso, head and arms of p (25, 3) for the hand targets:
    the torso leans forward (_lean_for) until both hands are in reach, or
    at least min_lean [rad]; the spine top and the shoulders follow the
    lean."""
    lean = max(_lean_for(pelvis, right_hand, left_hand, lengths), min_lean)
    up = np.array([-math.sin(lean), 0.0, math.cos(lean)])
    spine_top = pelvis + lengths[_TRUNK] * up
    drop = lengths[_SHOULDER_DROP] * up
    half_width = lengths[_SHOULDER_HALF_WIDTH] * LATERAL
    p[_SPINE_MID] = pelvis + 0.5 * lengths[_TRUNK] * up
    p[_SPINE_SHOULDER] = spine_top
    p[_NECK_JOINT] = spine_top + lengths[_NECK] * up
    # The head sits a little ahead of the neck, leaning with the torso.
    chest_forward = np.array([-math.cos(lean), 0.0, -math.sin(lean)])
    p[_HEAD_JOINT] = p[_NECK_JOINT] + lengths[_HEAD] * up + \
        0.01 * chest_forward
    _arm(p, _RIGHT_ARM, spine_top + half_width - drop, right_hand, 1.0,
         lengths)
    _arm(p, _LEFT_ARM, spine_top - half_width - drop, left_hand, -1.0,
         lengths)


class Body:
    """Segment lengths of a human of stature H (fractions of H)."""

    def __init__(self, H):
        self.pelvis_height = 0.53 * H
        self.trunk = 0.288 * H
        self.neck = 0.04 * H
        self.head = 0.075 * H
        self.shoulder_half_width = 0.13 * H
        self.shoulder_drop = 0.02 * H
        self.upper_arm = 0.186 * H
        self.forearm = 0.146 * H
        self.wrist_to_hand = 0.045 * H
        self.hand_to_tip = 0.055 * H
        self.hip_half_width = 0.095 * H
        self.thigh = 0.245 * H
        self.shank = 0.22 * H
        self.foot = 0.1 * H
