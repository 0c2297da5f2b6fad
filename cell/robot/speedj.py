"""UR's `speedj` servo: joint velocity commands to the joint servos'
desired state, in two parts at two rates. The ramp runs at the servo's
period (the plant's step) in Drake's own C++ (a SymbolicVectorSystem),
so no Python runs there; its guards (non-finite commands, the watchdog,
the joint limits, the counting and the log) run in Python where commands
change, at the control rate."""

import logging
import math

import numba
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.symbolic import (
    MakeVectorVariable,
    Variable,
    if_then_else,
)
from pydrake.symbolic import (
    abs as sym_abs,
)
from pydrake.symbolic import (
    max as sym_max,
)
from pydrake.symbolic import (
    min as sym_min,
)
from pydrake.systems.framework import (
    Diagram,
    DiagramBuilder,
    LeafSystem,
    ValueProducer,
)
from pydrake.systems.primitives import Multiplexer, SymbolicVectorSystem

from cell.core.discrete import discrete_hold
from cell.core.rates import CONTROL_PERIOD
from cell.robot.kinematics import JOINT_NAMES, NUM_JOINTS, VELOCITY_LIMITS

_log = logging.getLogger(__name__)


@numba.njit(cache=True)
def synchronized_ramp(v, goal, dv_max):
    """One step of UR's speedj ramp from joint velocities v toward goal:
    the leading axis changes by at most dv_max, the others in proportion,
    so that all arrive together."""
    dv = goal - v
    lead = np.abs(dv).max()
    if lead > dv_max:
        dv = dv * (dv_max / lead)
    return v + dv


@numba.njit(cache=True)
def ramp_travel(v, acceleration):
    """How far each joint turns [rad] while UR's synchronized speedj ramp
    brings joint velocities v to rest: the leading joint decelerating at
    `acceleration`, the others in proportion."""
    v = np.abs(v)
    return v * (v.max() / (2 * acceleration))


def make_ramp_step(time_step, acceleration, force_limit, max_lead=None):
    """One step of the ramp as a Drake SymbolicVectorSystem without state:
    input [q_d (6), v_d (6), goal (6), contact force (1)], output the
    next [q_d, v_d]: one synchronized_ramp step and its integration over
    `time_step`, toward rest instead while the force is above
    `force_limit` [N] (UR's protective stop). Its arithmetic is
    synchronized_ramp's, operation for operation (tests/unit/
    test_speedj.py compares the two bit for bit).

    max_lead [rad]: a further input, the measured joint positions (6),
    and q_d is kept within max_lead of them, so that a joint something
    holds back (the arm pressed onto the table) does not wind its
    reference up and whip when it is let go; within it the arithmetic is
    unchanged."""
    q = MakeVectorVariable(NUM_JOINTS, "q")
    v = MakeVectorVariable(NUM_JOINTS, "v")
    goal = MakeVectorVariable(NUM_JOINTS, "goal")
    force = Variable("force")
    dv_max = acceleration * time_step
    pressing = force > force_limit
    dv = [if_then_else(pressing, 0.0, goal[i]) - v[i]
          for i in range(NUM_JOINTS)]
    lead = sym_abs(dv[0])
    for i in range(1, NUM_JOINTS):
        lead = sym_max(lead, sym_abs(dv[i]))
    scale = if_then_else(lead > dv_max, dv_max / lead, 1.0)
    v_next = [v[i] + dv[i] * scale for i in range(NUM_JOINTS)]
    q_next = [q[i] + time_step * v_next[i] for i in range(NUM_JOINTS)]
    inputs = [q, v, goal, [force]]
    if max_lead is not None:
        measured = MakeVectorVariable(NUM_JOINTS, "measured")
        q_next = [sym_min(sym_max(q_next[i], measured[i] - max_lead),
                          measured[i] + max_lead)
                  for i in range(NUM_JOINTS)]
        inputs.append(measured)
    step = SymbolicVectorSystem(input=np.concatenate(inputs),
                                output=np.array(q_next + v_next))
    step.set_name("speedj_ramp_step")
    return step


@numba.njit(cache=True)
def can_stop(q, v, acceleration, time_step, lower, upper):
    """Whether, from (q, v), the synchronized ramp to zero (the leading
    joint at `acceleration`) stops every joint within [lower, upper]
    (one more step of travel allowed for)."""
    if not np.any(v):
        return True
    travel = ramp_travel(v, acceleration) + np.abs(v) * time_step
    reach = q + np.sign(v) * travel
    return np.all((reach >= lower) & (reach <= upper))


@numba.njit(cache=True)
def must_stop(q, v, goal, stopping, lower, upper, acceleration, time_step,
              steps):
    """Whether `goal` would drive a joint past its limit: from the ramp at
    (q, v), at any of the next `steps` servo steps; while `stopping`,
    until the goal no longer drives a joint past its limit from q."""
    if stopping and not can_stop(q, goal, acceleration, time_step, lower,
                                 upper):
        return True
    dv_max = acceleration * time_step
    for _ in range(steps):
        v = synchronized_ramp(v, goal, dv_max)
        q = q + time_step * v
        if not can_stop(q, v, acceleration, time_step, lower, upper):
            return True
    return False


# Where the guard keeps each part of its state.
(_STAMP, _SEEN, _SILENT, _LOST, _TRIPS, _REJECTED, _STOPS, _STOPPING,
 _FORCE_STOPS, _FORCE_STOPPING, _HOLDS, _HELD) = range(12)
_RAMP = slice(12, 12 + 2 * NUM_JOINTS)     # the ramp, one step on
_LOWER = slice(_RAMP.stop, _RAMP.stop + NUM_JOINTS)
_UPPER = slice(_LOWER.stop, _LOWER.stop + NUM_JOINTS)
_CENTRES = _UPPER.stop
# Where the guard's decision keeps its parts.
_DECISION_GOAL = slice(0, NUM_JOINTS)
_DECISION_NONFINITE, _DECISION_STOPPING = range(NUM_JOINTS,
                                                NUM_JOINTS + 2)


class SpeedjGuard(LeafSystem):
    """The speedj servo's guards: the command -> the goal the ramp follows.

    The goal (output `goal`) is decided when the command changes (the
    sender's rate) or the guard's state does, never at the servo's
    period: the clipped command, or zero when the command is not finite,
    when the watchdog finds the sender silent, or when a joint could not
    stop before its limit. The bookkeeping (what the watchdog saw, the
    counters, the log, the ramp's state ahead) is updated once every
    `period`, at the last servo step before each command instant, so
    that it never delays the goal of a new command, and the decision
    starts from the ramp's state at the command instant (exactly when the
    plant's step divides `period`, as UR's 8 ms and 2 ms do).

    Watchdog (ur_rtde's RTDEControlInterface.setWatchdog): when the
    optional command_stamp input is connected and its stamp has not
    changed for `command_timeout` (checked at `period`), the goal is zero
    until a new stamp arrives; each trip counted and logged. command_loss
    faults hide new stamps.

    Joint limits (a UR's safety joint-position limits): a goal under which
    a joint could not stop, at the synchronized ramp, before its limit,
    at any servo step until the next decision, is replaced by zero (a
    protective stop, counted and logged); a goal away from the limit is
    obeyed. A joint_limit fault closes a joint's limits in to `angle`
    either side of where it is when the fault starts.

    contact_force (optional, [N]): passed through to the ramp (output
    `force`, 0 when unconnected); each push above `force_limit` counted
    and logged.

    measured_position (optional): with `max_lead`, each time the ramp's
    reference reaches max_lead from a measured joint (the arm held back)
    is counted (output `held_back`) and logged.
    """

    def __init__(self, time_step, acceleration, q0, command_timeout=0.05,
                 faults=(), lower=None, upper=None, force_limit=np.inf,
                 period=CONTROL_PERIOD, max_lead=None):
        super().__init__()
        self._max_lead = max_lead
        self._h = time_step
        self._acceleration = acceleration
        self._dv_max = acceleration * time_step
        self._timeout = command_timeout
        self._force_limit = force_limit
        # The ramp steps between two decisions; the update runs this long
        # after a command instant.
        self._steps_ahead = max(1, math.ceil(period / time_step - 1e-9))
        self._offset = max(period - time_step, 0.0)
        self._to_next = period - self._offset
        self._losses = [f for f in faults if f.kind == "command_loss"]
        self._limit_faults = [f for f in faults if f.kind == "joint_limit"]
        self._lower = np.full(NUM_JOINTS, -np.inf) if lower is None \
            else np.asarray(lower, float)
        self._upper = np.full(NUM_JOINTS, np.inf) if upper is None \
            else np.asarray(upper, float)
        self._command = self.DeclareVectorInputPort("qdot_command",
                                                    NUM_JOINTS)
        self._stamp = self.DeclareVectorInputPort("command_stamp", 1)
        self._force = self.DeclareVectorInputPort("contact_force", 1)
        self._ramp_next = self.DeclareVectorInputPort("ramp_next",
                                                      2 * NUM_JOINTS)
        self._measured = self.DeclareVectorInputPort("measured_position",
                                                     NUM_JOINTS)
        # [the named entries above, the ramp's state
        # one step after the update, lower and upper limits, then per
        # joint_limit fault its joint's centre (NaN until it starts)]
        self._state = self.DeclareDiscreteState(self._initial(q0))
        self._decision = self.DeclareCacheEntry(
            "decision", ValueProducer(
                allocate=AbstractValue.Make(np.zeros(NUM_JOINTS + 2)).Clone,
                calc=self._CalcDecision),
            {self.input_port_ticket(self._command.get_index()),
             self.input_port_ticket(self._stamp.get_index()),
             self.discrete_state_ticket(self._state)})
        self.DeclareVectorOutputPort(
            "goal", NUM_JOINTS,
            lambda context, output: output.SetFromVector(
                self._decision.Eval(context)[_DECISION_GOAL]),
            {self._decision.ticket()})
        self.DeclareVectorOutputPort(
            "force", 1, self._CalcForce,
            {self.input_port_ticket(self._force.get_index())})
        for name, index in (("rejected_commands", _REJECTED),
                            ("watchdog_trips", _TRIPS),
                            ("limit_stops", _STOPS),
                            ("force_stops", _FORCE_STOPS),
                            ("held_back", _HOLDS)):
            self.DeclareVectorOutputPort(
                name, 1,
                lambda context, output, index=index: output.SetAtIndex(
                    0, context.get_discrete_state(self._state).value()[
                        index]),
                {self.discrete_state_ticket(self._state)})
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=period, offset_sec=self._offset, update=self._Update)

    def _initial(self, q):
        x = np.zeros(_CENTRES + len(self._limit_faults))
        x[_STAMP] = -np.inf
        x[_RAMP] = np.concatenate([q, np.zeros(NUM_JOINTS)])
        x[_LOWER], x[_UPPER] = self._lower, self._upper
        x[_CENTRES:] = np.nan
        return x

    def set_configuration(self, context, q):
        """Resets the guard to a ramp at rest at q."""
        context.SetDiscreteState(self._state, self._initial(q))

    def _CalcForce(self, context, output):
        output.SetAtIndex(0, self._force.Eval(context)[0]
                          if self._force.HasValue(context) else 0.0)

    def _CalcDecision(self, context, decision):
        x = context.get_discrete_state(self._state).value()
        command = self._command.Eval(context)
        silent = False
        if self._stamp.HasValue(context):
            fresh = (not x[_LOST]
                     and self._stamp.Eval(context)[0] != x[_STAMP])
            silent = bool(x[_SILENT]) and not fresh
        nonfinite = not all(map(math.isfinite, command))
        if silent or nonfinite:
            goal = np.zeros(NUM_JOINTS)
        else:
            goal = np.minimum(np.maximum(command, -VELOCITY_LIMITS),
                              VELOCITY_LIMITS)
        stopping = must_stop(
            x[_RAMP][:NUM_JOINTS], x[_RAMP][NUM_JOINTS:], goal,
            bool(x[_STOPPING]), x[_LOWER], x[_UPPER], self._acceleration,
            self._h, self._steps_ahead)
        if stopping:
            goal = np.zeros(NUM_JOINTS)
        decision.set_value(np.concatenate([goal, [nonfinite, stopping]]))

    def _Update(self, context, discrete_state):
        t = context.get_time()
        x = context.get_discrete_state(self._state).value().copy()
        decision = self._decision.Eval(context)
        self._watch(context, t, x)
        if decision[_DECISION_NONFINITE]:
            if x[_REJECTED] == 0:
                _log.warning("speedj: non-finite command %s at t = %.3f s; "
                             "commanding zero velocity",
                             self._command.Eval(context), t)
            x[_REJECTED] += 1
        stopping = decision[_DECISION_STOPPING]
        if stopping and not x[_STOPPING]:
            x[_STOPS] += 1
            _log.warning("speedj: a joint would pass its limit at t = "
                         "%.3f s (q = %s); protective stop", t,
                         np.round(x[_RAMP][:NUM_JOINTS], 3))
        x[_STOPPING] = stopping
        force = self._force.Eval(context)[0] \
            if self._force.HasValue(context) else 0.0
        pressing = force > self._force_limit
        if pressing and not x[_FORCE_STOPPING]:
            x[_FORCE_STOPS] += 1
            _log.warning("speedj: contact force %.0f N above the %.0f N "
                         "limit at t = %.3f s; protective stop", force,
                         self._force_limit, t)
        x[_FORCE_STOPPING] = pressing
        # The ramp one step on, as its C++ step computes it now (the hold
        # takes it at this instant): at the next command instant, where
        # the next decision starts from.
        x[_RAMP] = self._ramp_next.Eval(context)
        self._held(t, x, context)
        self._limits(t, x)
        discrete_state.set_value(self._state, x)

    def _watch(self, context, t, x):
        """The watchdog's part of the update: a new stamp is seen (it came
        with the command instant's command), and whether the sender will
        be silent at the next command instant."""
        if not self._stamp.HasValue(context):
            return
        x[_LOST] = any(f.active(t) for f in self._losses)
        new = self._stamp.Eval(context)[0]
        if not x[_LOST] and new != x[_STAMP]:
            x[_STAMP], x[_SEEN] = new, t - self._offset
        next_instant = t + self._to_next
        silent = next_instant - x[_SEEN] > self._timeout
        if silent and not x[_SILENT]:
            x[_TRIPS] += 1
            _log.warning("speedj: no new command for %.0f ms at t = %.3f s;"
                         " stopping", (next_instant - x[_SEEN]) * 1e3,
                         next_instant)
        x[_SILENT] = silent

    def _held(self, t, x, context):
        """Whether the ramp's reference is max_lead from a measured joint:
        something holds the arm back; counted and logged as it begins."""
        if self._max_lead is None or not self._measured.HasValue(context):
            return
        lead = np.abs(x[_RAMP][:NUM_JOINTS] - self._measured.Eval(context))
        held = bool(lead.max() >= self._max_lead * (1 - 1e-9))
        if held and not x[_HELD]:
            x[_HOLDS] += 1
            _log.warning("speedj: joint %s %.0f mrad behind its "
                         "reference at t = %.3f s (held back, or asked "
                         "for more than its servo follows); the "
                         "reference waits for it",
                         JOINT_NAMES[int(np.argmax(lead))],
                         lead.max() * 1e3, t)
        x[_HELD] = held

    def _limits(self, time, x):
        """The joint_limit faults' centres and the limits at `time`."""
        x[_LOWER], x[_UPPER] = self._lower, self._upper
        for k, fault in enumerate(self._limit_faults):
            if not fault.active(time):
                x[_CENTRES + k] = np.nan
                continue
            j = JOINT_NAMES.index(fault.robot_joint)
            if np.isnan(x[_CENTRES + k]):
                x[_CENTRES + k] = x[_RAMP][j]
            margin = math.radians(fault.angle)
            x[_LOWER][j] = max(x[_LOWER][j], x[_CENTRES + k] - margin)
            x[_UPPER][j] = min(x[_UPPER][j], x[_CENTRES + k] + margin)


class SpeedjServo(Diagram):
    """UR `speedj`: commanded joint velocities -> the desired state of the
    joint servos, at the plant's rate.

    The velocity reference moves toward the command with the leading axis
    at the configured acceleration and the others scaled to arrive with it
    (UR's semantics), in Drake's C++ (make_ramp_step, discrete_hold);
    the command is clipped to the joint velocity limits and guarded
    (SpeedjGuard) where it changes.

    Inputs: qdot_command (6), command_stamp (1, optional), contact_force
    (1, optional), measured_position (6, with max_lead: the reference
    is kept within max_lead [rad] of it, make_ramp_step). Outputs:
    desired_state (12), rejected_commands, watchdog_trips, limit_stops,
    force_stops, held_back (1 each).
    """

    def __init__(self, time_step, acceleration, q0=np.zeros(NUM_JOINTS),
                 command_timeout=0.05, faults=(), lower=None, upper=None,
                 force_limit=np.inf, max_lead=None):
        super().__init__()
        if not acceleration > 0:
            raise ValueError("speedj acceleration must be positive")
        builder = DiagramBuilder()
        self.guard = builder.AddNamedSystem("speedj_guard", SpeedjGuard(
            time_step, acceleration, q0, command_timeout, faults, lower,
            upper, force_limit, max_lead=max_lead))
        step = builder.AddSystem(make_ramp_step(time_step, acceleration,
                                                force_limit, max_lead))
        self.ramp = builder.AddSystem(discrete_hold(
            time_step, np.concatenate([q0, np.zeros(NUM_JOINTS)]),
            "speedj_ramp"))
        sizes = [2 * NUM_JOINTS, NUM_JOINTS, 1]
        if max_lead is not None:
            sizes.append(NUM_JOINTS)
        inputs = builder.AddNamedSystem("speedj_inputs", Multiplexer(sizes))
        builder.Connect(self.ramp.get_output_port(), inputs.get_input_port(0))
        builder.Connect(self.guard.GetOutputPort("goal"),
                        inputs.get_input_port(1))
        builder.Connect(self.guard.GetOutputPort("force"),
                        inputs.get_input_port(2))
        builder.Connect(inputs.get_output_port(), step.get_input_port())
        builder.Connect(step.get_output_port(), self.ramp.get_input_port())
        builder.Connect(step.get_output_port(),
                        self.guard.GetInputPort("ramp_next"))
        for name in ("qdot_command", "command_stamp", "contact_force"):
            builder.ExportInput(self.guard.GetInputPort(name), name)
        if max_lead is not None:
            builder.ExportInput(inputs.get_input_port(3), "measured_position")
            builder.ConnectInput("measured_position",
                                 self.guard.GetInputPort("measured_position"))
        builder.ExportOutput(self.ramp.get_output_port(), "desired_state")
        for name in ("rejected_commands", "watchdog_trips", "limit_stops",
                     "force_stops", "held_back"):
            builder.ExportOutput(self.guard.GetOutputPort(name), name)
        builder.BuildInto(self)

    def set_configuration(self, context, q):
        """Resets the reference to rest at q (`context`: this servo's)."""
        q = np.asarray(q, float)
        self.GetMutableSubsystemContext(self.ramp, context).SetDiscreteState(
            np.concatenate([q, np.zeros(NUM_JOINTS)]))
        self.guard.set_configuration(
            self.GetMutableSubsystemContext(self.guard, context), q)
