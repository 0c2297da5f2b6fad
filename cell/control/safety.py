"""Speed and separation monitoring (ISO/TS 15066 §5.5.4) beside the paper's
potential field: the separation S between the operator's body capsules and
the robot's capsules, the protective separation distance

    S_p = S_h + S_r + S_s + C + Z_d + Z_r,

and the largest speed scale at which S >= S_p still holds one control
period ahead. Evaluated for every (body capsule, robot capsule) pair at
once, each pair with its own distance, directions and speeds."""

import dataclasses
import math
import typing

import numba
import numpy as np

from cell.control.body_bounds import BONES, joint_uncertainty, longest_bones
from cell.control.contact_limits import (
    CLAMPING_TOLERANCE,
    ROBOT_MASS_MODELS,
    capsule_speed_limits,
    clamping_travel,
)
from cell.core.arrays import read_only
from cell.core.geometry import (
    capsule_box_gaps,
    closest_pair,
    tapered_closest_pair,
)
from cell.core.skeleton import BODY_CAPSULES, UPPER_BODY

SAFETY_MODES = ("paper", "ssm", "pfl")
# How the pair that limits the speed scale is held: by S_p, or by contact
# at its permissible speed (pfl mode), free or pinned.
LIMITING_CLASSES = ("ssm", "transient", "clamping")
SPEED_POLICIES = ("iso", "measured")
TERMS = ("S_h", "S_r", "S_s", "C", "Z_d", "Z_r")

_UPPER = {joint: i for i, joint in enumerate(UPPER_BODY)}
_CAPSULE_A = np.array([_UPPER[c[1]] for c in BODY_CAPSULES])
_CAPSULE_B = np.array([_UPPER[c[2]] for c in BODY_CAPSULES])
_CAPSULE_RADII = np.array([c[3] for c in BODY_CAPSULES])
BODY_REGIONS = tuple(c[0] for c in BODY_CAPSULES)
# ISO 13855 gives the hand/arm approach speed to arms and hands, the
# walking speed to the torso and head.
_LIMB = np.array([("arm" in name or "hand" in name) for name in
                  BODY_REGIONS])
# The trunk's capsule, whose acceleration bound is its own.
_TORSO = np.array([name == "torso" for name in BODY_REGIONS])
# A body capsule whose two ends' Z_d differ by at most this [m] takes the
# larger all along (a little conservative, and no search along it for
# the pairs whose ends' uncertainties differ only by noise); above it,
# Z_d is linear between them.
TAPER_TOLERANCE = 0.003
# The step [s] over which a robot capsule's closing on a fixed box is
# taken (its gap is piecewise smooth in the capsule's pose).
CLOSING_STEP = 1e-3
@dataclasses.dataclass
class SafetyConfig:
    """Speed and separation monitoring (the `safety:` block of a
    scenario)."""

    # "paper": the paper's controller alone (its rho_min stop); S, S_p and
    # the violations are still computed and reported. "ssm": the paper's
    # potential field, scaled down so that S >= S_p, with a protective
    # stop when even the lowest speed would not keep it. "pfl": the same,
    # where a pair that cannot keep S_p may instead meet the body part at
    # no more than its permissible contact speed (ISO/TS 15066 Annex A;
    # never the head).
    mode: str = "paper"
    # The human speed v_h of S_h. "iso": ISO 13855's constants (below).
    # "measured": each body point's measured speed toward the robot, plus
    # velocity_sigmas of its uncertainty, plus max_acceleration times the
    # reaction time (ISO/TS 15066 allows a monitored speed; the paper's
    # future work).
    speed_policy: str = "iso"
    # ISO 13855: 2.0 m/s for hand and arm approach, 1.6 m/s for the body.
    hand_speed: float = 2.0
    body_speed: float = 1.6
    # "measured" only: the bound on the human's acceleration [m/s^2] over
    # the reaction time (arms, hands and head; trunk_acceleration for the
    # torso), and how many standard deviations of the velocity estimate
    # are added to the measured speed. SaRA (sara-shield's human model)
    # takes 50 m/s^2 for arms, hands and head and 20 for neck and hip;
    # the simulated operator's fast reaches exceed 10 (docs/safety.md).
    max_acceleration: float = 10.0
    trunk_acceleration: float = 10.0
    velocity_sigmas: float = 2.0
    # C [m]: how far the body reaches beyond its capsule model (fingers
    # spread past the hand tip joint, clothing).
    intrusion_distance: float = 0.02
    # Z_d = uncertainty_sigmas x the fusion's per-axis standard deviation
    # of a joint (99 % of an isotropic 3-D Gaussian lies within 3.37 sigma),
    # plus hand_speed x the time since a sensor last tracked that joint
    # (unseen or only inferred); when a neighbour bounds it tighter, the
    # joint is placed at that neighbour with the neighbour's Z_d plus the
    # longest their bone can be (the proportions of an operator of
    # max_stature [m], plus 10 %). Along a body capsule Z_d varies
    # linearly between its two ends' (the larger all along where they
    # differ by at most TAPER_TOLERANCE).
    uncertainty_sigmas: float = 3.4
    max_stature: float = 2.0
    # Z_r [m]: the robot's position uncertainty: measured joint angles
    # (encoders, 0.1 mm repeatability) and the capsule model of the links.
    robot_uncertainty: float = 0.005
    # T_s = stop_delay + (leading joint speed) / speedj acceleration: the
    # speedj ramp to zero, after the servo and PD lag of stop_delay [s]
    # (measured in the simulated station with `hrc-cell stopping`: 20 ms
    # bound every stop of the CB3's 8 ms servo, 12 ms the e-Series' 2 ms).
    stop_delay: float = 0.020
    # After an SSM stop the robot moves again once S exceeds S_p at
    # min_speed_scale by this much [m].
    resume_hysteresis: float = 0.02
    # Below this speed scale the robot stops instead of creeping.
    min_speed_scale: float = 0.05
    # The controller keeps S >= S_p this many control periods ahead (of
    # human and robot motion). One is the least that keeps it at every
    # update (T_r holds the period in which the next decision takes
    # effect, stop_delay the stop's measured lag; the shield runs at 1);
    # the default's second period is a margin the SSM cells' results were
    # measured with.
    lookahead_periods: float = 2.0
    # White acceleration noise of the human-motion Kalman filter [m/s^2].
    kalman_acceleration_noise: float = 10.0
    # The robot's effective mass m_R in the judging of contacts (ISO/TS
    # 15066 Annex A). "ts": A.3.2's M/2 + m_L, M the moving links' mass
    # and m_L the gripper's plus a carried part's (from the models).
    # "reflected": the mass matrix along the contact direction, with
    # joint_armature added to its diagonal, plus the carried part.
    robot_mass_model: str = "ts"
    # The mass of a part the gripper carries [kg] (a 5 cm cube of wood or
    # plastic: 0.06-0.1 kg; the paper gives none).
    part_mass: float = 0.1
    # "reflected" only: each joint's motor rotor inertia reflected through
    # its gear, ratio^2 x I_rotor [kg m^2]. Universal Robots publish no
    # figure; 0.1 is what MuJoCo Menagerie's UR5e model gives every joint
    # (its `armature`), an upper estimate for the UR3's smaller drives.
    joint_armature: list[float] = dataclasses.field(
        default_factory=lambda: [0.1] * 6)


# An empty pair table (read-only: results share it).
_NO_PAIRS = read_only(np.zeros((0, 0)))


class SsmResult(typing.NamedTuple):
    """What the separation monitor found at one control instant.

    separation: S, the smallest body-robot surface distance [m] (inf
    without a skeleton); protective_distance: S_p of the critical pair
    (the one with the least S - S_p), with its terms (dict, TERMS) and
    body_part / robot_part (indices into BODY_REGIONS and the robot's
    capsules); reaction_time T_r and stopping_time T_s [s]; human_speed
    v_h and robot_speed v_r [m/s] of that pair; violation: S < S_p for
    some pair at the measured robot velocity; speed_scale: the largest
    scale of the commanded velocity that keeps S >= S_p one control
    period ahead (0: stop); pair_protective (body capsules, robot
    capsules): every pair's S_p less the human's travel in the data's age
    (empty when unknown), which the true body at this instant must keep.

    A named tuple: immutable, and made every control period in a
    fraction of a frozen dataclass's time.
    """

    separation: float
    protective_distance: float
    terms: dict
    body_part: int
    robot_part: int
    reaction_time: float
    stopping_time: float
    human_speed: float
    robot_speed: float
    violation: bool
    speed_scale: float
    pair_protective: np.ndarray = _NO_PAIRS
    # The pair that limits the speed scale, how ("ssm": S_p; "transient"
    # or "clamping": contact at the permissible speed, pfl mode) and that
    # speed [m/s].
    limiting_body: int = -1
    limiting_robot: int = -1
    limiting_class: str = "ssm"
    permissible_speed: float = 0.0

    def __deepcopy__(self, memo):
        return self

    @staticmethod
    def unknown():
        """No skeleton to measure against."""
        return _UNKNOWN

    def to_dict(self):
        return {"separation": self.separation,
                "protective_distance": self.protective_distance,
                "terms": dict(self.terms), "body_part": self.body_part,
                "robot_part": self.robot_part,
                "reaction_time": self.reaction_time,
                "stopping_time": self.stopping_time,
                "human_speed": self.human_speed,
                "robot_speed": self.robot_speed,
                "violation": self.violation,
                "speed_scale": self.speed_scale,
                "limiting_body": self.limiting_body,
                "limiting_robot": self.limiting_robot,
                "limiting_class": self.limiting_class,
                "permissible_speed": self.permissible_speed}


_NAN = float("nan")
_UNKNOWN = SsmResult(float("inf"), _NAN, {k: _NAN for k in TERMS}, -1, -1,
                     _NAN, _NAN, _NAN, _NAN, False, 0.0)


@numba.njit(cache=True)
def human_travel(start, growth, cap, horizon):
    """How far [m] a body point can move toward the robot in `horizon` [s]
    when its speed starts at `start` and grows at `growth` [m/s^2], never
    above `cap` [m/s]: the integral of min(cap, start + growth tau).

    SaRA's two models of the human at once: the velocity model (the ISO
    speed `cap`, whatever was measured) and the acceleration model (the
    measured speed with its uncertainty, `start`, growing at the
    acceleration bound) each bound the speed at every instant, so the
    lesser of the two does; an unseen joint's growing velocity
    uncertainty is thus bounded by the ISO speed."""
    start = min(start, cap)
    reach = (cap - start) / growth if growth > 0 else np.inf
    accelerating = min(reach, horizon)
    return start * accelerating + 0.5 * growth * accelerating ** 2 + \
        cap * (horizon - accelerating)


@numba.njit(cache=True)
def largest_scale(a, b, c):
    """The largest s in [0, 1] with a s^2 + b s <= c (a, b >= 0); 0 where
    even s = 0 fails (c < 0)."""
    if c < 0:
        return 0.0
    if a > 1e-12:
        s = (-b + math.sqrt(b * b + 4 * a * c)) / (2 * a)
    else:
        s = c / b if b > 0 else np.inf
    return min(max(s, 0.0), 1.0)


@numba.njit(cache=True)
def _separation_pairs(a, b, body_radii, velocity_a, velocity_b, start_extra,
                      measured, growth, cap, z_a, z_b, starts, ends,
                      robot_radii, end_velocity, constant, T_r, delay, lead,
                      lead_command, horizon, ahead_time, margin, age,
                      pfl_limits, clamping, closing, pressing_room,
                      force_delay, speed_measured, speed_command):
    """SeparationMonitor.evaluate's work for every pair (body capsule h,
    robot capsule m), in one compiled loop. end_velocity (m, 2, 2, 3):
    the velocities of each robot capsule's two ends at the measured
    (index 0 of the third axis) and the commanded joint velocities.
    z_a, z_b (h,): Z_d at each body capsule's two ends; a pair is judged
    where the capsule's distance less its Z_d (linear between the ends)
    is least. In pfl mode a pair is also safe at a scale s where its
    robot capsule's fastest point moves no faster than the body capsule's
    permissible contact speed, pfl_limits (h, 2) [transient, clamping]
    (0: contact not permitted) by the pair's class, clamping (h, m); the
    capsule's speeds are speed_measured and speed_command (m,) (at the
    unscaled command). A clamping pair's capsule, closing on the surface
    behind the part at closing (m,) [m/s] at the unscaled command, must
    also be able to stop within pressing_room (h,) [m] of further closing
    once the robot's force limit trips: force_delay [s] of reaction, then
    the ramp's braking (lead_command [s] at the unscaled command).
    A robot capsule at rest at both motions (speed 0: the base) is
    measured but does not limit the scale.
    Returns (S, h and m of the critical pair, (S_p, S_h, S_r, S_s, v_r,
    Z_d) of that pair, violation, speed scale, every pair's S_p less what
    the human could have moved in the data's `age` (the S_p that holds
    for the body where it truly is at the control instant), and the pair
    that limits the scale: (h, m, clamping, its permissible speed (0: it
    is held by SSM), its scale))."""
    best, critical_h, critical_m = np.inf, 0, 0
    pairs = np.empty((a.shape[0], starts.shape[0]))
    least_margin, critical = np.inf, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    violation, scale = False, 1.0
    limiting = (-1, -1, False, 0.0, 1.0)
    for h in range(a.shape[0]):
        for m in range(starts.shape[0]):
            radii = body_radii[h] + robot_radii[m]
            distance, s, t = closest_pair(a[h], b[h], starts[m], ends[m])
            best = min(best, distance - radii)
            z = max(z_a[h], z_b[h])
            if abs(z_a[h] - z_b[h]) > TAPER_TOLERANCE:
                distance, s, t, z = tapered_closest_pair(
                    a[h], b[h], z_a[h], z_b[h], starts[m], ends[m])
            separation = distance - radii
            v_measured = v_command = toward_human = 0.0
            for k in range(3):
                normal = ((starts[m, k] + t * (ends[m, k] - starts[m, k])) -
                          (a[h, k] + s * (b[h, k] - a[h, k]))) / \
                    max(distance, 1e-9)                 # human -> robot
                v_measured -= normal * (end_velocity[m, 0, 0, k] + t * (
                    end_velocity[m, 1, 0, k] - end_velocity[m, 0, 0, k]))
                v_command -= normal * (end_velocity[m, 0, 1, k] + t * (
                    end_velocity[m, 1, 1, k] - end_velocity[m, 0, 1, k]))
                toward_human += normal * (velocity_a[h, k] + s * (
                    velocity_b[h, k] - velocity_a[h, k]))
            v_measured, v_command = max(v_measured, 0.0), max(v_command, 0.0)
            start = start_extra[h] + (max(toward_human, 0.0) if measured
                                      else 0.0)
            S_h = human_travel(start, growth[h], cap[h], T_r + delay + lead)
            S_r = v_measured * T_r
            S_s = v_measured * (delay + lead / 2)
            protective = S_h + S_r + S_s + z + constant
            pairs[h, m] = protective - human_travel(
                start, growth[h], cap[h], max(age, 0.0))
            violation |= separation < protective
            if separation - protective < least_margin:
                least_margin = separation - protective
                critical_h, critical_m = h, m
                critical = (protective, S_h, S_r, S_s, v_measured, z)
            if speed_measured[m] == 0.0 and speed_command[m] == 0.0:
                # A capsule that cannot move (the base, welded to the
                # table): no speed scale makes it safer or less safe.
                continue
            v_h = min(cap[h], start + growth[h] * horizon)
            room = separation - (v_h + max(v_measured, v_command)) * \
                ahead_time - margin
            fixed = human_travel(start, growth[h], cap[h], T_r + delay) + \
                z + constant
            # SSM: the largest s that keeps S_p within the room, none when
            # the current motion could not stop in it.
            pair_scale = largest_scale(
                v_command * lead_command / 2,
                v_h * lead_command + v_command * (T_r + delay),
                room - fixed) if room >= protective else 0.0
            # PFL: contact allowed at the region's permissible speed.
            limit = pfl_limits[h, 1 if clamping[h, m] else 0]
            by_contact = 0.0
            if limit > 0.0 and speed_measured[m] <= limit:
                by_contact = 1.0 if speed_command[m] <= limit else \
                    limit / speed_command[m]
            if by_contact > 0.0 and clamping[h, m]:
                # Pinned, the part cannot recoil: the robot's closing on
                # the surface behind it after its force limit trips (the
                # reaction and the braking) must stay within
                # pressing_room. (Closing faster now, the arm brakes
                # toward that scale as fast as it would toward a stop.)
                pressing = largest_scale(
                    closing[m] * lead_command / 2, closing[m] * force_delay,
                    pressing_room[h])
                if pressing < by_contact:
                    by_contact = pressing
                    limit = pressing * speed_command[m]
            if by_contact > pair_scale:
                pair_scale = by_contact
            else:
                limit = 0.0
            if pair_scale < scale:
                scale = pair_scale
                limiting = (h, m, clamping[h, m], limit, pair_scale)
    return best, critical_h, critical_m, critical, violation, scale, \
        pairs, limiting


@numba.njit(cache=True)
def _monitor(positions, velocities, position_sigma, velocity_sigma,
             untracked, capsule_ends, capsule_jacobians, qdot, command, T_r,
             age, margin, bones, longest, capsule_a, capsule_b, body_radii,
             iso_speed, robot_radii, measured, velocity_sigmas, growth,
             uncertainty_sigmas, hand_speed, constant, delay, acceleration,
             ahead_time, pfl_limits, box_rotations, box_centers, box_halves,
             thickness, pressing_room, force_delay):
    """SeparationMonitor.evaluate from the human state's arrays and the
    robot's capsule ends and Jacobians at one instant (the arguments up to
    `margin`; the rest are the monitor's own, SeparationMonitor._fixed):
    the per-capsule inputs of _separation_pairs (the joints where
    joint_uncertainty places them, with their Z_d; in pfl mode, with
    fixed boxes, each pair's clamping class and each robot capsule's
    closing on the boxes), then its result and the leading joint's
    braking time.

    A body part could be pinned between a robot capsule and a fixed box
    where their gap is within the part's thickness (h,); the part is
    pressed only by the gap's closing, the rate [m/s] at which it shrinks
    at the unscaled commanded joint velocities (a finite difference over
    CLOSING_STEP, 0 where it opens)."""
    centres, z_joint = joint_uncertainty(
        positions, position_sigma, untracked, bones, longest,
        uncertainty_sigmas, hand_speed)
    h = capsule_a.shape[0]
    a, b = np.empty((h, 3)), np.empty((h, 3))
    velocity_a, velocity_b = np.empty((h, 3)), np.empty((h, 3))
    start_extra, z_a, z_b = np.empty(h), np.empty(h), np.empty(h)
    for i in range(h):
        ja, jb = capsule_a[i], capsule_b[i]
        a[i], b[i] = centres[ja], centres[jb]
        velocity_a[i], velocity_b[i] = velocities[ja], velocities[jb]
        start_extra[i] = velocity_sigmas * max(
            velocity_sigma[ja], velocity_sigma[jb]) if measured \
            else iso_speed[i]
        z_a[i], z_b[i] = z_joint[ja], z_joint[jb]
    m = capsule_ends.shape[0]
    end_velocity = np.zeros((m, 2, 2, 3))
    for i in range(m):
        for e in range(2):
            for k in range(3):
                for j in range(qdot.shape[0]):
                    end_velocity[i, e, 0, k] += capsule_jacobians[
                        i, e, k, j] * qdot[j]
                    end_velocity[i, e, 1, k] += capsule_jacobians[
                        i, e, k, j] * command[j]
    speed_measured, speed_command = np.zeros(m), np.zeros(m)
    for i in range(m):
        for e in range(2):
            measured_2 = command_2 = 0.0
            for k in range(3):
                measured_2 += end_velocity[i, e, 0, k] ** 2
                command_2 += end_velocity[i, e, 1, k] ** 2
            speed_measured[i] = max(speed_measured[i], math.sqrt(measured_2))
            speed_command[i] = max(speed_command[i], math.sqrt(command_2))
    clamping = np.zeros((h, m), dtype=np.bool_)
    closing = np.zeros(m)
    if box_rotations.shape[0] > 0:
        moved = np.empty((m, 2, 3))
        for i in range(m):
            for e in range(2):
                for k in range(3):
                    moved[i, e, k] = capsule_ends[i, e, k] + \
                        CLOSING_STEP * end_velocity[i, e, 1, k]
        gaps = capsule_box_gaps(capsule_ends, box_rotations, box_centers,
                                box_halves, robot_radii)
        later = capsule_box_gaps(moved, box_rotations, box_centers,
                                 box_halves, robot_radii)
        for j in range(m):
            closing[j] = max(gaps[j] - later[j], 0.0) / CLOSING_STEP
            for i in range(h):
                clamping[i, j] = gaps[j] <= thickness[i]
    lead = np.max(np.abs(qdot)) / acceleration
    lead_command = np.max(np.abs(command)) / acceleration
    horizon = T_r + delay + max(lead, lead_command) + ahead_time
    separation, i, j, critical, violation, scale, pairs, limiting = \
        _separation_pairs(
            a, b, body_radii, velocity_a, velocity_b, start_extra, measured,
            growth, iso_speed, z_a, z_b,
            capsule_ends[:, 0], capsule_ends[:, 1], robot_radii,
            end_velocity, constant, T_r, delay, lead, lead_command, horizon,
            ahead_time, margin, age, pfl_limits, clamping, closing,
            pressing_room, force_delay, speed_measured, speed_command)
    return separation, i, j, critical, violation, scale, lead, pairs, \
        limiting


class SeparationMonitor:
    """Computes S, S_p and the speed scale (no Drake state).

    robot_radii: the radii of the robot's capsules (in the order of the
    capsule ends given to evaluate); acceleration: the speedj acceleration
    of the leading joint [rad/s^2]; control_period [s]; sensor_latency:
    the scenario's sampling-to-delivery time of a skeleton [s] (the least
    data age T_r assumes); pfl mode: robot_mass, the robot's effective
    mass [kg] (ISO/TS 15066 A.3.2), fixed_boxes, the cell's surfaces a
    body part could be pinned against, and force_limit, the robot's own
    force limit [N] (its safety configuration's protective stop, which
    ends a pinned part's quasi-static push; ContactForce reports the
    force to it at most one control period late).
    """

    def __init__(self, config, robot_radii, acceleration, control_period,
                 sensor_latency, robot_mass=None, fixed_boxes=(),
                 force_limit=math.inf):
        self._config = config
        self._period = float(control_period)
        self._latency = float(sensor_latency)
        n = len(BODY_REGIONS)
        # pfl mode: each body capsule's permissible contact speeds for the
        # robot's effective mass (transient, clamping), and how far the
        # robot may press on into it, pinned, once its force limit trips
        # (no clamping contact where that is not above 0).
        if config.mode == "pfl" and robot_mass is None:
            raise ValueError("pfl mode needs the robot's effective mass")
        pfl_limits = np.array(
            capsule_speed_limits(BODY_REGIONS, robot_mass), dtype=float) \
            if config.mode == "pfl" else np.zeros((n, 2))
        pressing_room = np.array(
            [clamping_travel(name, force_limit) for name in BODY_REGIONS])
        pfl_limits[pressing_room <= 0, 1] = 0.0
        # The fixed boxes (rotations, centres, half sizes) where only
        # contact-limited pairs have a class to tell, none otherwise.
        boxes = tuple(fixed_boxes) if np.any(pfl_limits > 0) else ()
        box_arrays = (
            read_only(np.array([b.R_WB for b in boxes]).reshape(-1, 3, 3)),
            read_only(np.array([b.p_WB for b in boxes]).reshape(-1, 3)),
            read_only(np.array([b.half_size for b in boxes]).reshape(-1, 3)))
        iso_speed = np.where(_LIMB, config.hand_speed,
                             config.body_speed).astype(float)
        # Each body capsule's acceleration bound (measured policy only:
        # the iso policy's speed does not grow).
        growth = np.where(
            _TORSO, config.trunk_acceleration,
            config.max_acceleration).astype(float) * (
            config.speed_policy == "measured")
        # _monitor's arguments that do not change from instant to instant.
        self._fixed = (
            BONES, longest_bones(config.max_stature), _CAPSULE_A, _CAPSULE_B,
            _CAPSULE_RADII, iso_speed, np.asarray(robot_radii, dtype=float),
            config.speed_policy == "measured", config.velocity_sigmas,
            growth, config.uncertainty_sigmas, config.hand_speed,
            config.intrusion_distance + config.robot_uncertainty,
            config.stop_delay, float(acceleration),
            self._period * config.lookahead_periods, pfl_limits,
            *box_arrays, read_only(2 * _CAPSULE_RADII + CLAMPING_TOLERANCE),
            pressing_room, self._period + config.stop_delay)

    def reaction_time(self, age):
        """T_r: the data's age (at least the sensors' latency) plus the
        control period in which the next decision takes effect."""
        return max(age, self._latency) + self._period

    def evaluate(self, time, human, capsule_ends, capsule_jacobians,
                 qdot, command, margin=0.0):
        """One control instant: human (HumanState), the robot's capsule
        ends (m, 2, 3) and their Jacobians (m, 2, 3, 6) from the
        kinematics, the measured joint velocities qdot and the unscaled
        command (6,). `margin` [m] is demanded on top of S_p (the resume
        hysteresis). Returns SsmResult.

        For each pair, at its closest points: S; the human's speed toward
        the robot (speed_policy "iso": the ISO constant, not growing;
        "measured": the directed speed plus velocity_sigmas of its
        uncertainty, growing at max_acceleration; both never above the
        ISO speed, SaRA's velocity model); v_r, the robot's speed toward the
        human at the measured joint velocity; S_p with T_r and T_s =
        stop_delay + the speedj ramp's braking time. Its speed scale is
        the largest s that keeps S_p(s) <= A s^2 + B s + C0 within the
        room left one lookahead ahead, at the faster of the measured and
        the commanded motion (0 when the current motion could not stop in
        that room)."""
        if not human.valid:
            return SsmResult.unknown()
        age = time - human.stamp
        T_r = self.reaction_time(age)
        separation, i, j, critical, violation, scale, lead, pairs, \
            limiting = _monitor(
                read_only(human.positions), human.velocities,
                human.position_sigma, human.velocity_sigma, human.untracked,
                capsule_ends, read_only(capsule_jacobians), qdot, command,
                T_r, age, margin, *self._fixed)
        protective, S_h, S_r, S_s, v_r, z_d = critical
        h, m, clamped, permissible, _ = limiting
        config = self._config
        T_s = config.stop_delay + lead
        return SsmResult(
            separation=separation, protective_distance=protective,
            terms={"S_h": S_h, "S_r": S_r, "S_s": S_s,
                   "C": config.intrusion_distance, "Z_d": z_d,
                   "Z_r": config.robot_uncertainty},
            body_part=i, robot_part=j, reaction_time=float(T_r),
            stopping_time=T_s, human_speed=S_h / (T_r + T_s),
            robot_speed=v_r, violation=violation, speed_scale=scale,
            pair_protective=pairs, limiting_body=h, limiting_robot=m,
            limiting_class=LIMITING_CLASSES[
                0 if permissible <= 0 else 2 if clamped else 1],
            permissible_speed=permissible)


def validate_safety(config, fail):
    """Checks the safety block; `fail(field, problem)` raises."""
    if config.mode not in SAFETY_MODES:
        fail("safety.mode", f"must be one of {SAFETY_MODES}, not "
             f"{config.mode!r}")
    if config.robot_mass_model not in ROBOT_MASS_MODELS:
        fail("safety.robot_mass_model", f"must be one of "
             f"{ROBOT_MASS_MODELS}, not {config.robot_mass_model!r}")
    if len(config.joint_armature) != 6:
        fail("safety.joint_armature", "must list the 6 joints, not "
             f"{len(config.joint_armature)}")
    if config.speed_policy not in SPEED_POLICIES:
        fail("safety.speed_policy", f"must be one of {SPEED_POLICIES}, not "
             f"{config.speed_policy!r}")
    for field in ("hand_speed", "body_speed", "stop_delay",
                  "kalman_acceleration_noise"):
        if not getattr(config, field) > 0:
            fail(f"safety.{field}", "must be positive")
    for field in ("max_acceleration", "trunk_acceleration",
                  "velocity_sigmas",
                  "intrusion_distance", "uncertainty_sigmas",
                  "robot_uncertainty", "resume_hysteresis"):
        if not getattr(config, field) >= 0:
            fail(f"safety.{field}", "must be zero or positive")
    if not config.lookahead_periods >= 1:
        fail("safety.lookahead_periods", "must be at least 1")
    if not 0 < config.min_speed_scale <= 1:
        fail("safety.min_speed_scale", "must be in (0, 1]")
