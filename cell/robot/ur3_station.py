"""The UR3 station: the arm and gripper in a discrete MultibodyPlant, driven
through UR's `speedj` interface (joint velocity commands, acceleration
limited) and tracked by the plant's PD actuators with gravity feed-forward.
"""

import dataclasses
import functools
import logging
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Capsule
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import PdControllerGains
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import (
    Diagram,
    DiagramBuilder,
    LeafSystem,
    ValueProducer,
)
from pydrake.systems.primitives import Demultiplexer, SharedPointerSystem

from cell.core.rates import CB3_SERVO_PERIOD, CONTROL_PERIOD
from cell.core.skeleton import Capsules
from cell.robot.kinematics import (
    JOINT_NAMES,
    NUM_JOINTS,
    VELOCITY_LIMITS,
    ArmKinematics,
    RobotCapsule,
)
from cell.robot.models import add_cell_models

_log = logging.getLogger(__name__)


@dataclasses.dataclass
class RobotConfig:
    """The UR3 station's parameters (the `robot:` block of a scenario)."""

    # Plant time step [s] = the UR controller's servo period: 8 ms for the
    # CB3 (125 Hz, the paper's UR3), 2 ms for an e-Series (500 Hz). Two CB3
    # steps make one 16 ms control period.
    time_step: float = CB3_SERVO_PERIOD
    # PD gains of the joint servos [N m/rad], [N m s/rad]: stiff enough
    # that the tracking error stays below a milliradian at the task speeds,
    # and stable in Drake's implicit (SAP) PD actuators at 8 ms and 2 ms.
    kp: list[float] = dataclasses.field(
        default_factory=lambda: [2000.0, 2000.0, 1000.0, 200.0, 200.0, 100.0])
    kd: list[float] = dataclasses.field(
        default_factory=lambda: [100.0, 100.0, 50.0, 10.0, 10.0, 5.0])
    # speedj acceleration of the leading axis [rad/s^2]. UR allows up to
    # 40; 3 rad/s^2 stops a joint moving at 0.3 rad/s within 0.1 s.
    speedj_acceleration: float = 3.0
    # The speedj watchdog: no new command for this long [s] (three 16 ms
    # control periods) and the arm ramps to a stop.
    command_timeout: float = 0.05
    # The safety configuration's force limit [N] (UR's default in normal
    # mode): a contact force above it makes a protective stop, held until
    # the robot no longer presses that hard (the simulated station reads
    # the force the robot presses into the operator with,
    # ContactForce in cell/task/contacts.py).
    force_limit: float = 150.0
    # Finger speed of the 2F-85 [m/s] (Robotiq: 20-150 mm/s).
    gripper_speed: float = 0.1
    # Opening of the open gripper [m] (the 2F-85's stroke).
    gripper_open_width: float = 0.085
    # "sim": the simulated station; "rtde": a real UR3 (or `hrc-cell
    # ur-emulator`) at `host`, driven over RTDE with ur_rtde
    # (cell/robot/rtde_station.py), in real time.
    interface: str = "sim"
    host: str = "127.0.0.1"
    # UR's RTDE watchdog, set by the RTDE station: the robot's program
    # stops when no command arrives within 1 / this [Hz], i.e. when the
    # master PC stalls or dies. 10 Hz (ur_rtde's examples use 10-100):
    # a Python control loop on a busy PC can miss 50 ms.
    rtde_watchdog_frequency: float = 10.0


def synchronized_ramp(v, goal, dv_max):
    """One step of UR's speedj ramp from joint velocities v toward goal:
    the leading axis changes by at most dv_max, the others in proportion,
    so that all arrive together."""
    dv = goal - v
    lead = np.abs(dv).max()
    if lead > dv_max:
        dv = dv * (dv_max / lead)
    return v + dv


def ramp_travel(v, acceleration):
    """How far each joint turns [rad] while UR's synchronized speedj ramp
    brings joint velocities v to rest: the leading joint decelerating at
    `acceleration`, the others in proportion."""
    v = np.abs(v)
    return v * (v.max() / (2 * acceleration))


# Where the speedj servo keeps each part of its state.
_Q, _V = slice(0, NUM_JOINTS), slice(NUM_JOINTS, 2 * NUM_JOINTS)
(_REJECTED, _STAMP, _SEEN, _TRIPS, _STOPS, _STOPPING, _FORCE_STOPS,
 _FORCE_STOPPING, _CENTRES) = range(2 * NUM_JOINTS, 2 * NUM_JOINTS + 9)


class SpeedjServo(LeafSystem):
    """UR `speedj`: commanded joint velocities -> the desired state of the
    joint servos, at the plant's rate.

    The velocity reference moves toward the command with the leading axis
    at the configured acceleration and the others scaled to arrive with it
    (UR's semantics); the command is clipped to the joint velocity limits.
    A command with a NaN or infinite entry is replaced by zero (the robot
    stops), counted in the state and logged.

    Watchdog (ur_rtde's RTDEControlInterface.setWatchdog): when the
    optional command_stamp input (the sender's time of its latest command)
    is connected and no new stamp has arrived for `command_timeout`, the
    command is taken as zero, the arm ramps to a stop, and the trip is
    counted and logged. `faults` (cell/core/faults.py): command_loss faults
    hide the sender's new commands from the servo.

    Joint limits (a UR's safety joint-position limits): a command under
    which a joint could not stop, at the synchronized ramp, before its
    limit (`lower`, `upper` [rad]) is replaced by zero, a protective stop
    counted (output limit_stops) and logged; a command away from the
    limit is obeyed. A joint_limit fault closes a joint's limits in to
    `angle` either side of where the joint is when the fault starts.

    Force limit: while the optional contact_force input (the force the
    robot presses into the operator with [N]) is above `force_limit`,
    the command is replaced by zero, a protective stop counted (output
    force_stops) and logged.
    """

    def __init__(self, time_step, acceleration, q0=np.zeros(NUM_JOINTS),
                 command_timeout=0.05, faults=(), lower=None, upper=None,
                 force_limit=np.inf):
        super().__init__()
        if not acceleration > 0:
            raise ValueError("speedj acceleration must be positive")
        self._h = time_step
        self._acceleration = acceleration
        self._dv_max = acceleration * time_step
        self._timeout = command_timeout
        self._force_limit = force_limit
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
        # [q_d (6), v_d (6), the counters and stamps named by _SERVO (the
        # rejected commands, the latest command stamp, when it arrived,
        # watchdog trips, limit stops, whether the last step was one), then
        # per joint_limit fault its joint's centre (NaN until it starts):
        # a length that depends on the faults, so no namedview]
        self._state = self.DeclareDiscreteState(self._initial(q0))
        self.DeclareVectorOutputPort(
            "desired_state", 2 * NUM_JOINTS, self._CalcDesiredState,
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        self.DeclareVectorOutputPort(
            "rejected_commands", 1, self._CalcRejected,
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        self.DeclareVectorOutputPort(
            "watchdog_trips", 1,
            lambda context, output: output.SetFromVector(
                context.get_discrete_state(self._state).value()[
                    _TRIPS:_TRIPS + 1]),
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        for name, index in (("limit_stops", _STOPS),
                            ("force_stops", _FORCE_STOPS)):
            self.DeclareVectorOutputPort(
                name, 1,
                lambda context, output, index=index: output.SetFromVector(
                    context.get_discrete_state(self._state).value()[
                        index:index + 1]),
                prerequisites_of_calc={
                    self.discrete_state_ticket(self._state)})
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self._Update)

    def _initial(self, q):
        return np.concatenate([q, np.zeros(NUM_JOINTS), [0.0, -np.inf, 0.0,
                                                          0.0, 0.0, 0.0,
                                                          0.0, 0.0],
                               np.full(len(self._limit_faults), np.nan)])

    def set_configuration(self, context, q):
        """Resets the reference to rest at q."""
        context.SetDiscreteState(self._state, self._initial(q))

    def _watchdog(self, context, x):
        """(command silent, latest stamp, when it arrived, trips)."""
        t = context.get_time()
        stamp, seen, trips = x[_STAMP], x[_SEEN], x[_TRIPS]
        if not self._stamp.HasValue(context):
            return False, stamp, seen, trips
        lost = any(f.active(t) for f in self._losses)
        new = self._stamp.Eval(context)[0]
        if not lost and new != stamp:
            return False, new, t, trips
        silent = t - seen > self._timeout
        if silent and t - self._h - seen <= self._timeout:
            trips += 1
            _log.warning("speedj: no new command for %.0f ms at t = %.3f s;"
                         " stopping", (t - seen) * 1e3, t)
        return silent, stamp, seen, trips

    def _Update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).value()
        command = self._command.Eval(context)
        silent, stamp, seen, trips = self._watchdog(context, x)
        if silent:
            command = np.zeros(NUM_JOINTS)
        if not all(map(math.isfinite, command)):
            if x[_REJECTED] == 0:
                _log.warning("speedj: non-finite command %s at t = %.3f s; "
                             "commanding zero velocity", command,
                             context.get_time())
            command = np.zeros(NUM_JOINTS)
            rejected = x[_REJECTED] + 1
        else:
            rejected = x[_REJECTED]
        pressing, force_stops = self._force_stop(context, x)
        if pressing:
            command = np.zeros(NUM_JOINTS)
        goal = np.minimum(np.maximum(command, -VELOCITY_LIMITS),
                          VELOCITY_LIMITS)
        centres, lower, upper = self._limits(context.get_time(), x)
        v = self._ramp(x[_V], goal)
        stops, was_stopping = x[_STOPS], x[_STOPPING]
        # Stopping until the command no longer drives a joint past its
        # limit (then a command away from it is obeyed).
        stopping = not self._can_stop(x[_Q] + self._h * v, v, lower, upper) \
            or (was_stopping and not self._can_stop(x[_Q], goal, lower,
                                                    upper))
        if stopping:
            v = self._ramp(x[_V], np.zeros(NUM_JOINTS))
            if not was_stopping:
                stops += 1
                _log.warning("speedj: a joint would pass its limit at t = "
                             "%.3f s (q = %s); protective stop",
                             context.get_time(), np.round(x[_Q], 3))
        next_state = x.copy()
        next_state[_V] = v
        next_state[_Q] = x[_Q] + self._h * v
        next_state[_REJECTED:_CENTRES] = (rejected, stamp, seen, trips, stops,
                                          stopping, force_stops, pressing)
        next_state[_CENTRES:] = centres
        discrete_state.set_value(self._state, next_state)

    def _force_stop(self, context, x):
        """(pressing harder than the force limit, force stops so far)."""
        if not self._force.HasValue(context):
            return False, x[_FORCE_STOPS]
        force = self._force.Eval(context)[0]
        pressing = force > self._force_limit
        stops = x[_FORCE_STOPS]
        if pressing and not x[_FORCE_STOPPING]:
            stops += 1
            _log.warning("speedj: contact force %.0f N above the %.0f N "
                         "limit at t = %.3f s; protective stop", force,
                         self._force_limit, context.get_time())
        return pressing, stops

    def _ramp(self, v, goal):
        return synchronized_ramp(v, goal, self._dv_max)

    def _can_stop(self, q, v, lower, upper):
        """Whether, from (q, v), the synchronized ramp to zero (the leading
        joint at the speedj acceleration) stops every joint within its
        limits (one more step of travel allowed for)."""
        if not np.any(v):
            return True
        travel = ramp_travel(v, self._acceleration) + np.abs(v) * self._h
        reach = q + np.sign(v) * travel
        return bool(np.all((reach >= lower) & (reach <= upper)))

    def _limits(self, time, x):
        """(the joint_limit faults' centres, lower, upper) at `time`."""
        centres = x[_CENTRES:].copy()
        lower, upper = self._lower.copy(), self._upper.copy()
        for k, fault in enumerate(self._limit_faults):
            if not fault.active(time):
                centres[k] = np.nan
                continue
            j = JOINT_NAMES.index(fault.robot_joint)
            if np.isnan(centres[k]):
                centres[k] = x[j]
            margin = math.radians(fault.angle)
            lower[j] = max(lower[j], centres[k] - margin)
            upper[j] = min(upper[j], centres[k] + margin)
        return centres, lower, upper

    def _CalcDesiredState(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._state)
                             .value()[:_REJECTED])

    def _CalcRejected(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._state)
                             .value()[_REJECTED:_REJECTED + 1])


class Gripper(LeafSystem):
    """The 2F-85's fingers: the opening [m] moves toward the commanded one
    at the finger speed (62.5 Hz, the task's rate)."""

    PERIOD = CONTROL_PERIOD

    def __init__(self, speed, open_width):
        super().__init__()
        self._step = speed * self.PERIOD
        self._open_width = open_width
        self._command = self.DeclareVectorInputPort("command", 1)
        self._opening = self.DeclareDiscreteState([open_width])
        self.DeclareStateOutputPort("opening", self._opening)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self.PERIOD, offset_sec=0.0, update=self._Update)

    def _Update(self, context, discrete_state):
        opening = context.get_discrete_state(self._opening).value()[0]
        goal = float(np.clip(self._command.Eval(context)[0], 0.0,
                             self._open_width))
        step = float(np.clip(goal - opening, -self._step, self._step))
        discrete_state.set_value(self._opening, [opening + step])


def robot_capsules(plant, scene_graph):
    """The robot's collision capsules (arm and gripper) as RobotCapsules
    fixed to their bodies, read from the scene graph's inspector."""
    inspector = scene_graph.model_inspector()
    capsules = []
    for instance in (plant.GetModelInstanceByName("ur3"),
                     plant.GetModelInstanceByName("gripper")):
        for body_index in plant.GetBodyIndices(instance):
            body = plant.get_body(body_index)
            for geometry in plant.GetCollisionGeometriesForBody(body):
                shape = inspector.GetShape(geometry)
                if isinstance(shape, Capsule):
                    half = np.array([0.0, 0.0, shape.length() / 2])
                    X_BG = inspector.GetPoseInFrame(geometry)
                    capsules.append(RobotCapsule(
                        plant.GetModelInstanceName(instance), body.name(),
                        tuple(float(v) for v in X_BG.multiply(-half)),
                        tuple(float(v) for v in X_BG.multiply(half)),
                        shape.radius(), inspector.GetName(geometry)))
    return tuple(capsules)


@dataclasses.dataclass(frozen=True)
class FixedBox:
    """A box of the cell that does not move (the table, a station's
    plate): a surface a body part could be pinned against. R_WB (3, 3),
    p_WB (3,) its centre, half_size (3,) [m]."""

    name: str
    R_WB: np.ndarray
    p_WB: np.ndarray
    half_size: np.ndarray

    def closest_point(self, p_W):
        """The point of the box nearest p_W (p_W itself inside it)."""
        local = self.R_WB.T @ (np.asarray(p_W) - self.p_WB)
        return self.p_WB + self.R_WB @ np.clip(local, -self.half_size,
                                               self.half_size)


def fixed_boxes(plant, scene_graph):
    """The collision boxes of the bodies welded to the world, in W."""
    inspector = scene_graph.model_inspector()
    context = plant.CreateDefaultContext()
    boxes = []
    for body in plant.GetBodiesWeldedTo(plant.world_body()):
        X_WB = plant.EvalBodyPoseInWorld(context, body)
        for geometry in plant.GetCollisionGeometriesForBody(body):
            shape = inspector.GetShape(geometry)
            if isinstance(shape, Box):
                X_WG = X_WB @ inspector.GetPoseInFrame(geometry)
                boxes.append(FixedBox(
                    inspector.GetName(geometry), X_WG.rotation().matrix(),
                    X_WG.translation(), np.array(shape.size()) / 2))
    return tuple(boxes)


class RobotPose(LeafSystem):
    """Where the robot is, from the measured joint positions, in one
    kinematics pass per plant step that both outputs share: tcp_pose
    (X_WT, RigidTransform) and robot_geometry (the robot's capsules in W,
    Capsules), which the Kinects' lines of sight, the true clearance and
    the operator read."""

    def __init__(self, control_plant, capsules):
        super().__init__()
        self.capsules = tuple(capsules)
        self._kinematics = ArmKinematics(control_plant,
                                         capsules=self.capsules)
        self._radii = np.array([c.radius for c in self.capsules])
        self._names = tuple(c.name for c in self.capsules)
        self._state = self.DeclareVectorInputPort("state", 2 * NUM_JOINTS)
        self._pose = self.DeclareCacheEntry(
            "pose", ValueProducer(
                allocate=AbstractValue.Make((RigidTransform(),
                                             Capsules.none())).Clone,
                calc=self._CalcPose),
            {self.input_port_ticket(self._state.get_index())})
        self.DeclareAbstractOutputPort(
            "tcp_pose", lambda: AbstractValue.Make(RigidTransform()),
            lambda context, output: output.set_value(
                self._pose.Eval(context)[0]),
            {self._pose.ticket()})
        self.DeclareAbstractOutputPort(
            "robot_geometry", lambda: AbstractValue.Make(Capsules.none()),
            lambda context, output: output.set_value(
                self._pose.Eval(context)[1]),
            {self._pose.ticket()})

    def _CalcPose(self, context, value):
        X_WT, ends = self._kinematics.locate(
            self._state.Eval(context)[:NUM_JOINTS])
        value.set_value((X_WT, Capsules(ends[:, 0], ends[:, 1], self._radii,
                                        self._names)))


@functools.lru_cache(maxsize=8)
def make_control_plant(directives):
    """A continuous plant of the same models, for gravity feed-forward and
    for the controllers' kinematics (no SceneGraph).

    One per directives file and process: a finalized plant is read-only
    and every user keeps its own context, so the builds of a study share
    it instead of parsing the models again (a third of a cell's build)."""
    plant = MultibodyPlant(0.0)
    add_cell_models(plant, directives)
    plant.Finalize()
    return plant


class Ur3Station(Diagram):
    """The simulated station Diagram.

    Inputs: qdot_command (6, rad/s), gripper_command (1, opening in m),
    command_stamp (1, optional: the sender's time of its latest command,
    for the speedj watchdog), contact_force (1, optional: the force the
    robot presses into the operator with [N], for the force limit).
    Outputs: q, qdot, state (measured), tcp_pose (RigidTransform),
    gripper_opening, desired_state (the servo reference),
    rejected_commands, watchdog_trips, limit_stops, force_stops,
    robot_geometry (Capsules in W), query_object (the SceneGraph's).
    Subsystems a caller may need: `plant` (its scene graph is named
    "scene_graph"), `servo` (the speedj servo), `capsules` (the robot's
    collision capsules).
    """

    def __init__(self, config, directives, q0, faults=()):
        super().__init__()
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder,
                                                         config.time_step)
        models = add_cell_models(plant, directives)
        for name, kp, kd in zip(JOINT_NAMES, config.kp, config.kd):
            motor = plant.GetJointActuatorByName(
                name.replace("_joint", "_motor"), models.ur3)
            motor.set_controller_gains(PdControllerGains(p=kp, d=kd))
        plant.Finalize()
        plant.SetDefaultPositions(models.ur3, q0)
        control_plant = make_control_plant(directives)
        builder.AddNamedSystem("control_plant_keep_alive",
                               SharedPointerSystem(control_plant))

        servo = builder.AddNamedSystem(
            "speedj", SpeedjServo(config.time_step, config.speedj_acceleration,
                                  q0, config.command_timeout, faults,
                                  control_plant.GetPositionLowerLimits(),
                                  control_plant.GetPositionUpperLimits(),
                                  config.force_limit))
        builder.Connect(servo.GetOutputPort("desired_state"),
                        plant.get_desired_state_input_port(models.ur3))
        gravity = builder.AddNamedSystem(
            "gravity_feedforward",
            InverseDynamics(control_plant,
                            InverseDynamics.InverseDynamicsMode
                            .kGravityCompensation))
        state = plant.get_state_output_port(models.ur3)
        builder.Connect(state, gravity.get_input_port())
        builder.Connect(gravity.get_output_port(),
                        plant.get_actuation_input_port(models.ur3))
        split = builder.AddNamedSystem("state_split",
                                       Demultiplexer([NUM_JOINTS, NUM_JOINTS]))
        builder.Connect(state, split.get_input_port())
        pose = builder.AddNamedSystem(
            "robot_pose", RobotPose(control_plant,
                                    robot_capsules(plant, scene_graph)))
        builder.Connect(state, pose.get_input_port())
        gripper = builder.AddNamedSystem(
            "gripper", Gripper(config.gripper_speed, config.gripper_open_width))

        for name in ("qdot_command", "command_stamp", "contact_force"):
            builder.ExportInput(servo.GetInputPort(name), name)
        for name in ("watchdog_trips", "limit_stops", "force_stops"):
            builder.ExportOutput(servo.GetOutputPort(name), name)
        builder.ExportInput(gripper.get_input_port(), "gripper_command")
        builder.ExportOutput(split.get_output_port(0), "q")
        builder.ExportOutput(split.get_output_port(1), "qdot")
        builder.ExportOutput(state, "state")
        builder.ExportOutput(pose.GetOutputPort("tcp_pose"), "tcp_pose")
        builder.ExportOutput(gripper.get_output_port(), "gripper_opening")
        builder.ExportOutput(servo.GetOutputPort("desired_state"),
                             "desired_state")
        builder.ExportOutput(servo.GetOutputPort("rejected_commands"),
                             "rejected_commands")
        builder.ExportOutput(pose.GetOutputPort("robot_geometry"),
                             "robot_geometry")
        builder.ExportOutput(scene_graph.get_query_output_port(),
                             "query_object")
        builder.BuildInto(self)
        self.set_name("ur3_station")
        self.plant = plant
        self.servo = servo
        self.capsules = pose.capsules
        self.fixed_boxes = fixed_boxes(plant, scene_graph)

    def control_loop(self):
        """The control loop's timing statistics (a real robot's only): the
        simulated station runs on the Diagram's clock, so there is none."""
        return None


def set_station_configuration(station, context, q):
    """Puts the arm at rest at q: plant positions, velocities and the speedj
    reference together (they must agree, or the servos jump). `context` is
    the root context (of the station or of a diagram containing it)."""
    q = np.asarray(q, dtype=float)
    if q.shape != (NUM_JOINTS,) or not np.all(np.isfinite(q)):
        raise ValueError(f"q must be 6 finite joint positions: {q}")
    plant = station.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    ur3 = plant.GetModelInstanceByName("ur3")
    plant.SetPositions(plant_context, ur3, q)
    plant.SetVelocities(plant_context, ur3, np.zeros(NUM_JOINTS))
    servo = station.servo
    servo.set_configuration(servo.GetMyMutableContextFromRoot(context), q)
