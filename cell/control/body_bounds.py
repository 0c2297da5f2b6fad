"""Where the safety layer holds each joint of the operator to be: the
longest each bone of the upper body can be for an operator up to a
stature, and each joint's centre and Z_d, a joint the sensors have not
tracked for long placed within its bone of a neighbour."""

import numba
import numpy as np

from cell.core.skeleton import UPPER_BODY, UPPER_BODY_BONES, JointType

# The bones' lengths as fractions of stature (Drillis & Contini's segment
# proportions, as in Winter, Biomechanics and Motor Control of Human
# Movement, Fig. 3.1; the trunk's 0.288 H halved at SpineMid), for the
# bound on where an untracked joint can be: within its bone of a
# neighbour. The bound allows BONE_VARIATION on top of the proportions
# (individuals differ from the mean proportions by a few per cent).
_J = JointType
_BONE_FRACTIONS = {
    (_J.SpineBase, _J.SpineMid): 0.144, (_J.SpineMid, _J.SpineShoulder): 0.144,
    (_J.SpineShoulder, _J.Neck): 0.04, (_J.Neck, _J.Head): 0.075,
    (_J.SpineShoulder, _J.ShoulderLeft): 0.13,
    (_J.SpineShoulder, _J.ShoulderRight): 0.13,
    (_J.ShoulderLeft, _J.ElbowLeft): 0.186,
    (_J.ShoulderRight, _J.ElbowRight): 0.186,
    (_J.ElbowLeft, _J.WristLeft): 0.146, (_J.ElbowRight, _J.WristRight): 0.146,
    (_J.WristLeft, _J.HandLeft): 0.045, (_J.WristRight, _J.HandRight): 0.045,
    (_J.HandLeft, _J.HandTipLeft): 0.055,
    (_J.HandRight, _J.HandTipRight): 0.055,
}
BONE_VARIATION = 0.1
# The bones as pairs of UPPER_BODY indices, for the compiled kernels.
BONES = np.array(UPPER_BODY_BONES)
_BONE_STATURE_FRACTIONS = np.array([
    _BONE_FRACTIONS[UPPER_BODY[a], UPPER_BODY[b]] for a, b in UPPER_BODY_BONES])


def longest_bones(max_stature):
    """The longest each upper-body bone (UPPER_BODY_BONES order) can be in
    an operator up to `max_stature` [m]."""
    return _BONE_STATURE_FRACTIONS * max_stature * (1 + BONE_VARIATION)


@numba.njit(cache=True)
def joint_uncertainty(positions, position_sigma, untracked, bones, longest,
                      uncertainty_sigmas, hand_speed):
    """Where each joint is known to be: (centres (n, 3), Z_d (n,)), the
    true joint within Z_d of its centre. A joint's own estimate with
    uncertainty_sigmas x its sigma plus hand_speed x the time since it was
    last tracked (at most 10 s); or, when tighter, a neighbour's centre
    with the neighbour's Z_d plus the longest the bone between them can be
    (the true joint is within its bone of the true neighbour), relaxed
    along the skeleton until nothing tightens (a shortest-path search):
    a joint the sensors only infer for long is placed by its bones."""
    n = positions.shape[0]
    centres = positions.copy()
    z = np.empty(n)
    for j in range(n):
        z[j] = uncertainty_sigmas * position_sigma[j] + \
            hand_speed * min(untracked[j], 10.0)
    for _ in range(n):
        tightened = False
        for k in range(bones.shape[0]):
            for ja, jb in ((bones[k, 0], bones[k, 1]),
                           (bones[k, 1], bones[k, 0])):
                if z[jb] + longest[k] < z[ja]:
                    z[ja] = z[jb] + longest[k]
                    centres[ja] = centres[jb]
                    tightened = True
        if not tightened:
            break
    return centres, z


def joint_bounds(human, config):
    """joint_uncertainty of a HumanState under a SafetyConfig: where the
    safety layer holds each joint to be, (centres (15, 3), Z_d (15,))."""
    return joint_uncertainty(
        human.positions, human.position_sigma, human.untracked, BONES,
        longest_bones(config.max_stature), config.uncertainty_sigmas,
        config.hand_speed)
