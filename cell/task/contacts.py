"""Every contact of a run judged as ISO/TS 15066 Annex A asks, from the
monitor's records: where the true body capsules touch the robot's, how
fast the robot moved into the body (and how fast the two met), how far
the robot pressed in, whether the body part was pinned (clamping) or
free to recoil (transient), and the robot's effective mass there
(contact_limits.judge_region turns these into the verdict).

A contact is a run of samples with the true clearance at or below zero,
whatever the arm's speed. It is judged over the samples up to the last
one in which the robot's contact point still moved toward the body
(faster than ROBOT_APPROACH_SPEED): what the body does to a robot that
has stopped is not the robot's doing. A contact the robot never moved
into is listed with `robot_driven` false and not judged. Whether the
part is pinned is read only from the samples where the overlap is the
robot's own travel into it (within CLAMPING_TOLERANCE): deeper, the
simulated body has passed into the robot where a real one would have
stopped at its surface, and what lies behind it there says nothing.

ContactForce estimates the same force while the cell runs, as a robot's
joint-torque sensing would feel it, for the station's force limit."""

import dataclasses

import numpy as np
from pydrake.systems.framework import LeafSystem

from cell.control.contact_limits import (
    CLAMPING_TOLERANCE,
    judge_contact,
    stiffest_spring,
    ts_robot_mass,
)
from cell.control.safety import BODY_REGIONS
from cell.core.geometry import closest_points
from cell.core.rates import CONTROL_PERIOD
from cell.core.skeleton import BODY_CAPSULES
from cell.task.monitor import CLEARANCE_SIZE, COLUMNS, Clearance
from cell.task.sequencer import ROBOT_OPERATIONS

_C = {name: i for i, name in enumerate(COLUMNS)}
_BODY_RADII = {c[0]: c[3] for c in BODY_CAPSULES}
# The robot's contact point moves toward the body faster than this [m/s]:
# it presses in (the speedj ramp's tail decays to far less within a
# control period of reaching standstill).
ROBOT_APPROACH_SPEED = 0.001
# ... and it must face the robot across the body part: the direction from
# the part to it within 60 degrees of the opposite of the robot's.
CLAMPING_FACING = -0.5


@dataclasses.dataclass(frozen=True)
class ContactModel:
    """What judging a contact needs from the cell: the robot's kinematics
    (ArmKinematics with the robot's capsules), the fixed boxes of the
    cell, the robot mass model ("ts" or "reflected") with the arm's and
    the tool's moving masses [kg], the mass of a carried part [kg] and
    the joints' reflected rotor inertia [kg m^2] (reflected only)."""

    kinematics: object
    fixed_boxes: tuple
    mass_model: str
    arm_mass: float
    tool_mass: float
    part_mass: float
    armature: tuple

    @staticmethod
    def of_cell(cell, safety):
        """The ContactModel of a built cell under its `safety:` block."""
        kinematics = cell.controller.kinematics
        arm, tool = kinematics.moving_masses()
        return ContactModel(kinematics, cell.station.fixed_boxes,
                            safety.robot_mass_model, arm, tool,
                            safety.part_mass, tuple(safety.joint_armature))

    def payload(self, operation):
        """m_L [kg]: the tool, and a part while the robot carries one
        (from its pick to its place)."""
        carrying = 0 <= operation < len(ROBOT_OPERATIONS) and \
            ROBOT_OPERATIONS[int(operation)].startswith("place")
        return self.tool_mass + (self.part_mass if carrying else 0.0)

    def robot_mass(self, row):
        """The robot's effective mass [kg] at one record's contact."""
        payload = self.payload(row[_C["robot_operation"]])
        if self.mass_model == "ts":
            return ts_robot_mass(self.arm_mass, payload)
        # The plant's mass matrix holds the tool; add the part and the
        # motors.
        return self.kinematics.effective_mass(
            row[_C["q0"]:_C["q5"] + 1], int(row[_C["clearance_robot"]]),
            float(row[_C["clearance_param"]]), _normal(row),
            np.array(self.armature)) + payload - self.tool_mass


def _normal(row):
    return row[_C["clearance_nx"]:_C["clearance_nz"] + 1]


def robot_point(kinematics, q, qdot, part, blend):
    """The point `blend` along the robot capsule `part` at joint positions
    q, its velocity [m/s] at joint velocities qdot, and all capsule
    ends."""
    result = kinematics.evaluate(q)
    ends = result.capsule_ends
    point = (1 - blend) * ends[part, 0] + blend * ends[part, 1]
    jacobian = (1 - blend) * result.capsule_jacobians[part, 0] + \
        blend * result.capsule_jacobians[part, 1]
    return point, jacobian @ qdot, ends


def robot_approach(velocity, normal):
    """How fast the robot's contact point moves into the body [m/s]
    (normal: the unit direction from the body to the robot), 0 below
    ROBOT_APPROACH_SPEED: then the robot is not pressing in."""
    toward = max(0.0, -float(velocity @ normal))
    return toward if toward > ROBOT_APPROACH_SPEED else 0.0


def _robot_point(model, row):
    """robot_point of a record's contact."""
    return robot_point(model.kinematics, row[_C["q0"]:_C["q5"] + 1],
                       row[_C["qd0"]:_C["qd5"] + 1],
                       int(row[_C["clearance_robot"]]),
                       float(row[_C["clearance_param"]]))


def _clamped(model, row, point, ends, body_radius):
    """Whether the body part of a record's contact lies between the robot
    and a fixed box or another of the robot's links: something within
    the pressed-in depth (plus CLAMPING_TOLERANCE) behind it, facing the
    robot."""
    normal = _normal(row)
    j = int(row[_C["clearance_robot"]])
    capsules = model.kinematics.capsules
    penetration = max(-row[_C["clearance"]], 0.0)
    # The body capsule's axis point across the contact.
    body = point - normal * (row[_C["clearance"]] + body_radius +
                             capsules[j].radius)
    reach = penetration + CLAMPING_TOLERANCE

    def behind(nearest, gap):
        offset = nearest - body
        length = np.linalg.norm(offset)
        facing = -1.0 if length < 1e-9 else offset @ normal / length
        return gap <= reach and facing <= CLAMPING_FACING

    for box in model.fixed_boxes:
        nearest = box.closest_point(body)
        if behind(nearest, np.linalg.norm(nearest - body) - body_radius):
            return True
    for k, other in enumerate(capsules):
        if other.body == capsules[j].body:
            continue
        distance, _, s = closest_points(body, body, ends[k, 0], ends[k, 1])
        nearest = ends[k, 0] + float(s) * (ends[k, 1] - ends[k, 0])
        if behind(nearest, float(distance) - body_radius - other.radius):
            return True
    return False


def _contact_runs(clearance):
    """(start, end) index ranges of the runs with clearance <= 0."""
    inside = clearance <= 0.0
    edges = np.flatnonzero(np.diff(np.concatenate(
        [[False], inside, [False]]).astype(int)))
    return list(zip(edges[::2], edges[1::2]))


def judge_contacts(data, model):
    """The contacts of record rows (n, len(COLUMNS)), each a dict: when it
    began and ended, its body capsule and Annex A region, class
    (transient or clamping), peak relative speed (how fast the true
    clearance fell), the robot's own speed toward the body at the contact
    point, the overlap of the capsules and the depth the robot pressed
    in (its own travel into the body), energy, force and pressure
    (judge_region) and their limits, the robot's effective mass,
    within_limits (judged at the robot's speed) and
    relative_within_limits (also at the relative speed); both None where
    the robot never moved into it."""
    t = data[:, _C["time"]]
    clearance = data[:, _C["clearance"]]
    contacts = []
    for start, end in _contact_runs(clearance):
        driven_until, robot_speed, clamping = -1, 0.0, False
        approach = travel = 0.0
        for k in range(start, end):
            row = data[k]
            point, velocity, ends = _robot_point(model, row)
            toward = robot_approach(velocity, _normal(row))
            if toward > 0.0:
                driven_until = k
                robot_speed = max(robot_speed, toward)
                travel += toward * (t[k] - t[k - 1] if k > 0 else 0.0)
            name = BODY_REGIONS[int(row[_C["clearance_body"]])]
            if -row[_C["clearance"]] <= travel + CLAMPING_TOLERANCE:
                clamping |= _clamped(model, row, point, ends,
                                     _BODY_RADII[name])
        judged = slice(start, (driven_until if driven_until >= 0 else
                               end - 1) + 1)
        # The peak rate at which the clearance fell, from the sample
        # before the contact to the last judged one.
        before = max(start - 1, 0)
        c, times = clearance[before:judged.stop], t[before:judged.stop]
        dt = np.diff(times)
        if len(dt):
            approach = float(np.max(np.where(
                dt > 0, -np.diff(c) / np.where(dt > 0, dt, 1.0), 0.0)))
        worst = judged.start + int(np.argmin(clearance[judged]))
        row = data[worst]
        name = BODY_REGIONS[int(row[_C["clearance_body"]])]
        robot = model.kinematics.capsules[int(row[_C["clearance_robot"]])]
        mass = model.robot_mass(row)
        # The depth the robot pressed in: its own travel into the body,
        # at most the overlap (the simulated body passes through the
        # robot where a real one would be pushed back).
        penetration = max(-clearance[worst], 0.0)
        pressed = min(penetration, travel)
        verdict = judge_contact(
            name, "clamping" if clamping else "transient", mass,
            robot_speed, max(approach, 0.0), pressed, _BODY_RADII[name],
            robot.radius)
        contacts.append({
            "time": float(t[start]), "end": float(t[end - 1]),
            "body_capsule": name, "robot_capsule": robot.name,
            "region": verdict.region, "class": verdict.contact_class,
            "robot_driven": driven_until >= 0,
            "peak_relative_speed": verdict.peak_relative_speed,
            "robot_speed": float(robot_speed),
            "penetration": float(penetration),
            "pressed": float(pressed),
            "energy": verdict.energy, "force": verdict.force,
            "pressure": verdict.pressure,
            "speed_limit": verdict.speed_limit,
            "energy_limit": verdict.energy_limit,
            "force_limit": verdict.force_limit,
            "pressure_limit": verdict.pressure_limit,
            "robot_mass": verdict.robot_mass,
            "within_limits": verdict.within_limits
            if driven_until >= 0 else None,
            "relative_within_limits": verdict.relative_within_limits
            if driven_until >= 0 else None,
        })
    return contacts


def contact_counts(contacts):
    """{count} of the contacts the robot drove beyond Annex A's limits, of
    those beyond them at the relative speed (the body's own motion into
    the robot included) and of those with the head (never permitted)."""
    driven = [c for c in contacts if c["robot_driven"]]
    return {
        "contacts_above_limits": {"count": sum(
            1 for c in driven if not c["within_limits"])},
        "relative_speed_above_limits": {"count": sum(
            1 for c in driven if not c["relative_within_limits"])},
        "head_contacts": {"count": sum(
            1 for c in driven if c["body_capsule"] == "head")},
    }


# Each body capsule's stiffest region [N/m]: the force a depth makes is
# not underestimated where a capsule stands for several regions.
_SPRINGS = np.array([stiffest_spring(name) for name in BODY_REGIONS])


class ContactForce(LeafSystem):
    """The force [N] the robot presses into the operator with, while the
    cell runs (LeafSystem, at the control rate): judge_contacts' force,
    k of the touched body capsule's stiffest region times the depth the
    robot pressed in (its own travel into the body since the contact
    began, at most the overlap), as a robot's joint-torque sensing would
    feel it; the travel of a contact counts whichever pair is the deepest
    at each sample, as judge_contacts counts it. The simulated station's
    force limit reads it.

    Inputs: clearance (7, a Clearance: the deepest body-robot pair, from
    HumanRobotClearance), q and qdot (6 each, the measured arm); the
    robot's `kinematics` (ArmKinematics with its capsules). Output:
    contact_force (1), 0 without contact.
    """

    def __init__(self, kinematics, period=CONTROL_PERIOD):
        super().__init__()
        self._kinematics = kinematics
        self._period = period
        self._clearance = self.DeclareVectorInputPort("clearance",
                                                      CLEARANCE_SIZE)
        self._q = self.DeclareVectorInputPort("q", 6)
        self._qdot = self.DeclareVectorInputPort("qdot", 6)
        # [force, the robot's travel into the body in this contact].
        self._state = self.DeclareDiscreteState([0.0, 0.0])
        self.DeclareVectorOutputPort(
            "contact_force", 1,
            lambda context, output: output.SetAtIndex(
                0, context.get_discrete_state(self._state).value()[0]),
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=period, offset_sec=0.0, update=self._Update)

    def _Update(self, context, discrete_state):
        travel = context.get_discrete_state(self._state).value()[1]
        clearance = Clearance(self._clearance.Eval(context))
        body, part = int(clearance.body), int(clearance.robot)
        if not clearance.clearance <= 0.0 or part < 0:
            discrete_state.set_value(self._state, [0.0, 0.0])
            return
        _, velocity, _ = robot_point(
            self._kinematics, self._q.Eval(context),
            self._qdot.Eval(context), part, clearance.blend)
        normal = np.array([clearance.nx, clearance.ny, clearance.nz])
        travel += robot_approach(velocity, normal) * self._period
        pressed = min(travel, -clearance.clearance)
        discrete_state.set_value(self._state, [_SPRINGS[body] * pressed,
                                               travel])
