"""The simulated operator: a kinematic human at the table doing the human
half of the paper's assembly cycle (Figure 3), with minimum-jerk reaches
and unplanned intrusions; the body's kinematics (arm inverse kinematics,
torso lean) are in body.py."""

import dataclasses
import functools
import math

import numpy as np
from pydrake.common.containers import namedview
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem, ValueProducer

from cell.core.faults import walk_away
from cell.core.rates import CONTROL_PERIOD
from cell.core.skeleton import (
    NUM_KINECT_JOINTS,
    Capsules,
    JointType,
    Skeleton,
    body_capsules,
)
from cell.human.body import LATERAL, Body, heading_rotation, upper_body

J = JointType
HUMAN_PHASES = ("take_A", "glue_A", "take_B", "prepare_AB", "take_C",
                "assemble", "check_deliver")
# The phases that reach into the collaborative zone, and their station.
TAKE_STATIONS = {0: "A", 2: "B", 4: "C"}
COLLABORATION_MODES = ("responsive", "sequential")
# Unplanned motions an operator makes (operator.intrusions), and those
# random intrusions draw from by default (head_in, the worst case for
# the head, is asked for by name).
INTRUSION_KINDS = ("reach_across", "reach_gripper", "lean_in", "hand_rest",
                   "head_in")
RANDOM_INTRUSION_KINDS = INTRUSION_KINDS[:4]
# How far a head_in intrusion bends the torso forward [rad].
HEAD_IN_LEAN = math.radians(45)


@dataclasses.dataclass
class Intrusion:
    """One unplanned motion (an entry of operator.intrusions): out to a
    target at a minimum-jerk peak hand speed, a hold there, and back.

    reach_across: the hand sweeps over the robot's path row (stations A-C)
    at the path height, to the row's far side. reach_gripper: the hand
    goes to where the gripper is when the motion starts. lean_in: the
    operator leans over the table with both hands forward. hand_rest: a
    hand rests on the table in the collaborative zone for `hold`, or on
    `station`'s plate where the robot places its part.
    head_in: the operator bends over the stations to look closely, the
    torso leaning to 45 deg and the head coming down over the row at the
    height of the arm's wrists, the hands where the plan has them.
    """

    kind: str = "reach_across"
    time: float = 0.0              # start [s]
    peak_hand_speed: float = 2.0   # [m/s]
    hold: float = 0.3              # at the target [s]
    hand: str = "right"            # "right" or "left"
    station: str = ""              # hand_rest only: "A", "B" or "C"


@dataclasses.dataclass
class RandomIntrusions:
    """Intrusions at a seeded random rate (operator.random_intrusions)."""

    rate_per_minute: float = 0.0
    kinds: list[str] = dataclasses.field(
        default_factory=lambda: list(RANDOM_INTRUSION_KINDS))
    # Peak hand speed and hold drawn uniformly from these ranges.
    peak_hand_speed: list[float] = dataclasses.field(
        default_factory=lambda: [1.0, 2.0])
    hold: list[float] = dataclasses.field(default_factory=lambda: [0.2, 1.5])


@dataclasses.dataclass
class HumanPhaseDurations:
    """Nominal duration of each human phase [s] (scenario inputs: the paper
    reports only the cycle totals)."""

    take_A: float = 2.0
    glue_A: float = 12.5
    take_B: float = 2.0
    prepare_AB: float = 31.0
    take_C: float = 2.0
    assemble: float = 30.0
    check_deliver: float = 32.5

    def as_array(self):
        return np.array([getattr(self, name) for name in HUMAN_PHASES])


@dataclasses.dataclass
class OperatorConfig:
    """The operator (the `operator:` block of a scenario)."""

    # Stature [m]; segment lengths are fractions of it (Winter, after
    # Drillis & Contini).
    stature: float = 1.75
    # Pelvis position on the floor plan, W [m].
    position: list[float] = dataclasses.field(
        default_factory=lambda: [0.82, 0.0])
    # Which way the operator faces: the paper's operator (0) faces -x of
    # W, toward the robot; a heading turns the body about the vertical
    # through W's origin by that angle [deg], counter-clockwise seen from
    # above (a layout that turns the table under the robot turns its
    # operator with it).
    heading_deg: float = 0.0
    # Floor height in W [m] (the table top is z = 0, 0.9 m above it).
    floor_z: float = -0.9
    durations: HumanPhaseDurations = dataclasses.field(
        default_factory=HumanPhaseDurations)
    # Peak hand speed of a reach [m/s] (minimum-jerk: peak = 1.875 D / T).
    peak_hand_speed: float = 1.3
    # Hand rest positions while working on the table, W [m].
    work_right: list[float] = dataclasses.field(
        default_factory=lambda: [0.6, 0.12, 0.1])
    work_left: list[float] = dataclasses.field(
        default_factory=lambda: [0.6, -0.12, 0.1])
    # The first cycle starts this long after t = 0 [s].
    start_delay: float = 0.5
    # Randomization, each a uniform relative (or absolute, for the target)
    # spread drawn from the scenario seed: stature once, the others per
    # cycle.
    stature_jitter: float = 0.0
    duration_jitter: float = 0.0
    hand_speed_jitter: float = 0.0
    target_jitter: float = 0.0       # [m], per axis
    # Unplanned motions: at given times, and at a seeded random rate.
    intrusions: list[Intrusion] = dataclasses.field(default_factory=list)
    random_intrusions: RandomIntrusions = dataclasses.field(
        default_factory=RandomIntrusions)


def minimum_jerk(start, end, s):
    """Flash & Hogan's minimum-jerk blend at normalized time s in [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return start + (end - start) * (s**3 * (10 - 15 * s + 6 * s * s))


# The operator's phase output: the cycle, the phase index into
# HUMAN_PHASES (-1 before the first cycle), the start time of the phase or
# of the wait, and whether the operator waits (0/1).
HumanPhase = namedview("HumanPhase", ["cycle", "phase", "start", "waiting"])


class OperatorModel(LeafSystem):
    """The operator (LeafSystem, phase logic at 62.5 Hz).

    Inputs: robot_in_zone (1): the robot occupies the collaborative zone
    (used in sequential mode only: the operator then waits before a take);
    tcp_pose (RigidTransform, optional): where the gripper is, for the
    reach_gripper intrusion.
    Outputs: skeleton (Skeleton, 25 joints in W), body (Capsules), phase
    (4, a HumanPhase), intrusion (9): [active (0/1), kind index, start,
    reach duration, hold, target (3, in the operator's frame: W turned
    by the heading), hand (+1 right, -1 left)].
    """

    PERIOD = CONTROL_PERIOD

    def __init__(self, config, layout, collaboration="responsive", seed=0,
                 faults=()):
        super().__init__()
        self._faults = [f for f in faults if f.kind == "operator_leaves"]
        if collaboration not in COLLABORATION_MODES:
            raise ValueError(f"collaboration must be one of "
                             f"{COLLABORATION_MODES}, not {collaboration!r}")
        self._config = config
        self._sequential = collaboration == "sequential"
        self._seed = int(seed)
        rng = np.random.default_rng([self._seed, 100])
        stature = config.stature * (
            1 + config.stature_jitter * rng.uniform(-1, 1))
        self.body = Body(stature)
        # The body is computed in the operator's own frame O (facing -x)
        # and turned into W at the end; what it reaches for is turned
        # from W into O here.
        self._R_WO = heading_rotation(config.heading_deg)
        R_OW = self._R_WO.T
        self._pelvis = R_OW @ [config.position[0], config.position[1],
                               config.floor_z + self.body.pelvis_height]
        self._standing = self._standing_joints()
        body = self.body
        self._lengths = np.array([
            body.trunk, body.neck, body.head, body.shoulder_half_width,
            body.shoulder_drop, body.upper_arm, body.forearm,
            body.wrist_to_hand, body.hand_to_tip])
        self._work = {"right": R_OW @ np.array(config.work_right, float),
                      "left": R_OW @ np.array(config.work_left, float)}
        # Hand targets: just above the cube, where the fingers close on it.
        self._targets = {
            s: R_OW @ (layout.cube_top(s) + [0.0, 0.0, 0.03]) for s in "ABC"}
        self._durations = config.durations.as_array()
        if np.any(self._durations <= 0):
            raise ValueError("every human phase needs a positive duration")
        self._row = np.array([layout.slots[s] for s in "ABC"]) @ R_OW.T
        self._path_height = 0.3
        self._zone = self.DeclareVectorInputPort("robot_in_zone", 1)
        self._tcp = self.DeclareAbstractInputPort(
            "tcp_pose", AbstractValue.Make(RigidTransform()))
        self._state = self.DeclareDiscreteState(
            [0.0, -1.0, 0.0, 0.0])
        self._intrusion = self.DeclareDiscreteState(np.zeros(9))
        self.DeclareStateOutputPort("phase", self._state)
        self.DeclareStateOutputPort("intrusion", self._intrusion)
        # The body at an instant, computed once for every system that
        # samples it: it depends on the time and this system's own state
        # only (not on the robot's state, which changes between them).
        self._pose = self.DeclareCacheEntry(
            "pose", ValueProducer(
                allocate=AbstractValue.Make((
                    Skeleton(np.zeros((NUM_KINECT_JOINTS, 3))),
                    Capsules.none())).Clone,
                calc=self._CalcPose),
            {self.time_ticket(), self.discrete_state_ticket(self._state),
             self.discrete_state_ticket(self._intrusion)})
        self.DeclareAbstractOutputPort(
            "skeleton", lambda: AbstractValue.Make(
                Skeleton(np.zeros((NUM_KINECT_JOINTS, 3)))),
            lambda context, output: output.set_value(
                self._pose.Eval(context)[0]),
            {self._pose.ticket()})
        self.DeclareAbstractOutputPort(
            "body", lambda: AbstractValue.Make(Capsules.none()),
            lambda context, output: output.set_value(
                self._pose.Eval(context)[1]),
            {self._pose.ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self.PERIOD, offset_sec=0.0, update=self._Update)

    @functools.lru_cache(maxsize=64)
    def cycle_plan(self, cycle):
        """(durations (7,), peak hand speed, target offsets) of one cycle,
        drawn from the scenario seed and the cycle number alone."""
        config = self._config
        rng = np.random.default_rng([self._seed, 200, int(cycle)])
        durations = self._durations * (
            1 + config.duration_jitter * rng.uniform(-1, 1, 7))
        speed = config.peak_hand_speed * (
            1 + config.hand_speed_jitter * rng.uniform(-1, 1))
        offsets = {s: config.target_jitter * rng.uniform(-1, 1, 3)
                   for s in "ABC"}
        return durations, speed, offsets

    # Intrusions.

    @functools.lru_cache(maxsize=64)
    def random_intrusions(self, window):
        """The random intrusions starting in the 10 s window [10 k,
        10 (k + 1)), drawn from the scenario seed and k alone."""
        config = self._config.random_intrusions
        if config.rate_per_minute <= 0:
            return ()
        rng = np.random.default_rng([self._seed, 500, int(window)])
        count = rng.poisson(config.rate_per_minute * 10.0 / 60.0)
        return tuple(sorted(
            (Intrusion(str(rng.choice(config.kinds)),
                       10.0 * window + 10.0 * rng.uniform(),
                       float(rng.uniform(*config.peak_hand_speed)),
                       float(rng.uniform(*config.hold)),
                       str(rng.choice(["right", "left"])))
             for _ in range(count)), key=lambda i: i.time))

    def _starting(self, t):
        """The intrusion that starts in (t - PERIOD, t], if any."""
        window = int(math.floor(t / 10.0))
        for intrusion in (*self._config.intrusions,
                          *self.random_intrusions(window)):
            if t - self.PERIOD < intrusion.time <= t + 1e-9:
                return intrusion
        return None

    def _intrusion_target(self, intrusion, context):
        """Where the moving hand goes (in the operator's frame) and which
        hand (+1 right)."""
        side = 1.0 if intrusion.hand == "right" else -1.0
        row_x = float(np.mean(self._row[:, 0]))
        if intrusion.kind == "reach_across":
            return np.array([row_x, -side * 0.15, self._path_height]), side
        if intrusion.kind == "reach_gripper":
            tcp = self._R_WO.T @ self._tcp.Eval(context).translation() \
                if self._tcp.HasValue(context) else self._row[1]
            return np.array(tcp), (1.0 if tcp[1] >= 0 else -1.0)
        if intrusion.kind == "lean_in":
            return np.array([row_x + 0.05, side * 0.1, 0.2]), side
        if intrusion.kind == "head_in":
            # Where the head goes: over the row at the wrists' height.
            return np.array([row_x, 0.0, 0.5]), side
        if intrusion.station:      # on the plate, where the part goes
            return self._row["ABC".index(intrusion.station)] + [0, 0, .05], side
        return np.array([row_x - 0.02, side * 0.06, 0.05]), side

    def _update_intrusion(self, context, discrete_state, phase_state, t):
        active, _, start, reach, hold, *_ = context.get_discrete_state(
            self._intrusion).value()
        if active and t >= start + 2 * reach + hold:
            discrete_state.set_value(self._intrusion, np.zeros(9))
            active = 0
        intrusion = None if active else self._starting(t)
        if intrusion is None:
            return
        target, side = self._intrusion_target(intrusion, context)
        right, left = self._hand_targets(*self._plan_args(phase_state, t))
        origin = right if side > 0 else left
        distance = float(np.linalg.norm(target - origin))
        reach = max(1.875 * distance / intrusion.peak_hand_speed, 0.05)
        discrete_state.set_value(self._intrusion, [
            1.0, INTRUSION_KINDS.index(intrusion.kind), t, reach,
            intrusion.hold, *target, side])

    @staticmethod
    def _plan_args(phase_state, time):
        cycle, phase, start, waiting = phase_state
        return int(cycle), int(phase), bool(waiting), time - start

    def _intrude(self, intrusion, time, right, left):
        """The hands and the least lean [rad] during an intrusion (the
        lean 0 outside one): a hand (both for lean_in) minimum-jerk from
        the planned hand to the target, a hold, and back to where the plan
        has the hand by then; for head_in, the hands where the plan has
        them and the torso leaning to HEAD_IN_LEAN and back on the same
        timing."""
        active, kind, start, reach, hold, tx, ty, tz, side = intrusion
        if not active or time < start:
            return right, left, 0.0
        tau = time - start
        if int(kind) == INTRUSION_KINDS.index("head_in"):
            # Out in `reach`, held, back in `reach` (minimum_jerk clips).
            blend = min(tau, 2 * reach + hold - tau, reach) / reach
            return right, left, float(minimum_jerk(0.0, HEAD_IN_LEAN, blend))
        target = np.array([tx, ty, tz])
        hands = {1.0: right, -1.0: left}
        movers = (1.0, -1.0) if int(kind) == INTRUSION_KINDS.index(
            "lean_in") else (side,)
        for hand in movers:
            goal = target * [1.0, hand * side, 1.0] if len(movers) == 2 \
                else target
            planned = hands[hand]
            if tau < reach:
                hands[hand] = minimum_jerk(planned, goal, tau / reach)
            elif tau < reach + hold:
                hands[hand] = goal
            else:
                hands[hand] = minimum_jerk(goal, planned,
                                           (tau - reach - hold) / reach)
        return hands[1.0], hands[-1.0], 0.0

    # Phase logic.

    def _Update(self, context, discrete_state):
        cycle, phase, start, waiting = context.get_discrete_state(
            self._state).value()
        t = context.get_time()
        self._update_intrusion(context, discrete_state,
                               (cycle, phase, start, waiting), t)
        occupied = self._sequential and self._zone.Eval(context)[0] > 0.5
        if phase < 0:
            if t < self._config.start_delay:
                return
            phase, start, waiting = 0, t, 1
        if waiting:
            if occupied and int(phase) in TAKE_STATIONS:
                return
            start, waiting = t, 0
        else:
            durations = self.cycle_plan(int(cycle))[0]
            end = start + durations[int(phase)]
            if t < end - 1e-9:
                return
            phase += 1
            if phase == len(HUMAN_PHASES):
                cycle, phase = cycle + 1, 0
            start = end
            if occupied and int(phase) in TAKE_STATIONS:
                waiting = 1
        discrete_state.set_value(self._state, [cycle, phase, start, waiting])

    # Motion.

    def _hand_targets(self, cycle, phase, waiting, tau):
        """Right and left hand positions at time tau into the phase."""
        work = self._work
        if phase < 0 or waiting:
            return work["right"], work["left"]
        durations, speed, offsets = self.cycle_plan(cycle)
        duration = durations[phase]
        station = TAKE_STATIONS.get(phase)
        if station is None:
            return (work["right"] + self._busy(tau, duration, 0.0),
                    work["left"] + self._busy(tau, duration, 1.3))
        # The hand on the station's side takes it (the operator's right is
        # +y); the jitter moves the grasp, not the choice of hand.
        side = "right" if self._targets[station][1] >= 0 else "left"
        target = self._targets[station] + offsets[station]
        distance = np.linalg.norm(target - work[side])
        reach = min(1.875 * distance / speed, 0.45 * duration)
        dwell = duration - 2 * reach
        if tau < reach:
            hand = minimum_jerk(work[side], target, tau / reach)
        elif tau < reach + dwell:
            hand = target
        else:
            hand = minimum_jerk(target, work[side],
                                (tau - reach - dwell) / reach)
        return (hand, work["left"]) if side == "right" else \
            (work["right"], hand)

    @staticmethod
    def _busy(tau, duration, phase_shift):
        """Small manipulation motions on the table (a few cm), faded in and
        out so that the hands rest at the phase boundaries."""
        fade = min(1.0, tau / 0.5, max(duration - tau, 0.0) / 0.5)
        w = 2 * math.pi * tau
        return 0.03 * fade * np.array([
            math.sin(w / 3.1 + phase_shift), math.sin(w / 2.3 + phase_shift),
            0.5 * math.sin(w / 1.7 + phase_shift)])

    def _standing_joints(self):
        """The 25 joints with the pelvis and the legs where they stand (they
        do not move during the task); skeleton_at fills in the rest."""
        body = self.body
        forward = np.array([-1.0, 0.0, 0.0])
        z = np.array([0.0, 0.0, 1.0])
        p = np.zeros((NUM_KINECT_JOINTS, 3))
        p[J.SpineBase] = self._pelvis
        for side, sign in (("Right", 1.0), ("Left", -1.0)):
            hip = self._pelvis + sign * body.hip_half_width * LATERAL \
                - 0.03 * z
            knee = hip - body.thigh * z + 0.02 * forward
            ankle = knee - body.shank * z - 0.02 * forward
            p[J[f"Hip{side}"]], p[J[f"Knee{side}"]] = hip, knee
            p[J[f"Ankle{side}"]] = ankle
            p[J[f"Foot{side}"]] = ankle + body.foot * forward - 0.02 * z
        return p

    def skeleton_at(self, phase_state, time, intrusion=np.zeros(9)):
        """The 25 joints (25, 3) in W for a phase state, a time and an
        intrusion state (the `intrusion` output's layout)."""
        right_hand, left_hand, lean = self._intrude(
            intrusion, time,
            *self._hand_targets(*self._plan_args(phase_state, time)))
        p = self._standing.copy()
        upper_body(p, self._pelvis, np.asarray(right_hand, dtype=float),
                    np.asarray(left_hand, dtype=float), self._lengths, lean)
        p = p @ self._R_WO.T
        if self._faults:
            p += walk_away(self._faults, time)
        return p

    def _CalcPose(self, context, value):
        t = context.get_time()
        skeleton = Skeleton(self.skeleton_at(
            context.get_discrete_state(self._state).value(), t,
            context.get_discrete_state(self._intrusion).value()), t)
        value.set_value((skeleton, body_capsules(skeleton.positions)))
