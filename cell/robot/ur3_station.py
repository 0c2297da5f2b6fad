"""The UR3 station: the arm and gripper in a discrete MultibodyPlant, driven
through UR's `speedj` interface (joint velocity commands, acceleration
limited) and tracked by the plant's PD actuators with gravity feed-forward.
"""

import dataclasses
import functools

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Capsule
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import PdControllerGains
from pydrake.symbolic import Variable
from pydrake.symbolic import max as sym_max
from pydrake.symbolic import min as sym_min
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import (
    Diagram,
    DiagramBuilder,
    LeafSystem,
    ValueProducer,
)
from pydrake.systems.primitives import (
    Demultiplexer,
    Multiplexer,
    SharedPointerSystem,
    SymbolicVectorSystem,
)

from cell.core.discrete import discrete_hold
from cell.core.rates import CB3_SERVO_PERIOD, CONTROL_PERIOD
from cell.core.skeleton import Capsules
from cell.robot.kinematics import (
    JOINT_NAMES,
    NUM_JOINTS,
    ArmKinematics,
    RobotCapsule,
)
from cell.robot.models import add_cell_models
from cell.robot.speedj import SpeedjServo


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
    # How far the speedj reference may lead a joint that something holds
    # back [rad] (the arm pressed onto the table or a part): the
    # reference waits there instead of winding up, so the joint does not
    # whip when it is let go (at 4 rad of lead, a wrist freed from the
    # table spun at 30 rad/s). Free motion tracks within a milliradian.
    max_tracking_lead: float = 0.05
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


class Gripper(Diagram):
    """The 2F-85's fingers: the opening [m] moves toward the commanded one
    (clipped to [0, open_width]) at the finger speed, every control
    period (62.5 Hz, the task's rate), in Drake's C++: a stateless
    SymbolicVectorSystem for the step and a discrete_hold for the
    opening. Input: command (1); output: opening (1)."""

    PERIOD = CONTROL_PERIOD

    def __init__(self, speed, open_width):
        super().__init__()
        opening, command = Variable("opening"), Variable("command")
        step = speed * self.PERIOD
        goal = sym_min(sym_max(command, 0.0), open_width)
        move = sym_min(sym_max(goal - opening, -step), step)
        builder = DiagramBuilder()
        finger_step = builder.AddNamedSystem(
            "gripper_step", SymbolicVectorSystem(
                input=[opening, command], output=[opening + move]))
        hold = builder.AddSystem(discrete_hold(self.PERIOD, [open_width],
                                               "gripper_opening"))
        inputs = builder.AddNamedSystem("gripper_inputs",
                                        Multiplexer([1, 1]))
        builder.Connect(hold.get_output_port(), inputs.get_input_port(0))
        builder.Connect(inputs.get_output_port(),
                        finger_step.get_input_port())
        builder.Connect(finger_step.get_output_port(),
                        hold.get_input_port())
        builder.ExportInput(inputs.get_input_port(1), "command")
        builder.ExportOutput(hold.get_output_port(), "opening")
        builder.BuildInto(self)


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
    held_back (the times a joint held the reference back),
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
                                  config.force_limit,
                                  max_lead=config.max_tracking_lead))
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
        builder.Connect(split.get_output_port(0),
                        servo.GetInputPort("measured_position"))
        pose = builder.AddNamedSystem(
            "robot_pose", RobotPose(control_plant,
                                    robot_capsules(plant, scene_graph)))
        builder.Connect(state, pose.get_input_port())
        gripper = builder.AddNamedSystem(
            "gripper", Gripper(config.gripper_speed, config.gripper_open_width))

        for name in ("qdot_command", "command_stamp", "contact_force"):
            builder.ExportInput(servo.GetInputPort(name), name)
        for name in ("watchdog_trips", "limit_stops", "force_stops",
                     "held_back"):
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
