"""Builds the whole cell Diagram from a Scenario: operator, two Kinects,
fusion, controller, UR3 station, task sequencer and monitor, at the 30 Hz
and 62.5 Hz rates of the paper. Each part is added by a keyword-only
`add_*` helper (the style of Drake's `ApplyVisualizationConfig`), so a
reader finds one component's wiring in one place."""

import dataclasses

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import SceneGraph
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import SharedPointerSystem

from cell.assembly.checks import check_control_points, check_reachable
from cell.assembly.scenario import sensor_extrinsics
from cell.assembly.station import make_station
from cell.control.controller import PotentialFieldController
from cell.human.operator import OperatorModel
from cell.logs.recording import McapRecorder
from cell.logs.replay import RecordedKinect, RecordedOperator
from cell.logs.visualization import add_cell_visualization
from cell.perception.fusion import SkeletonFusion
from cell.perception.human_motion import HumanMotionEstimator
from cell.perception.kinect import FrameClock
from cell.perception.network_kinect import NetworkKinect
from cell.perception.wiring import (
    FILTER_DELAY,
    add_kinect_pair,
    perception_schedule,
    sensor_latencies,
)
from cell.robot.kinematics import ArmKinematics
from cell.robot.models import station_layout
from cell.robot.ur3_station import make_control_plant, set_station_configuration
from cell.task.contacts import ContactForce
from cell.task.monitor import CycleMonitor, HumanRobotClearance
from cell.task.sequencer import TaskSequencer


@dataclasses.dataclass
class Cell:
    """A built cell: the Diagram and the systems a run needs to reach."""

    diagram: object
    station: object
    operator: object
    kinects: list
    fusion: object
    controller: object
    sequencer: object
    monitor: object
    layout: object
    q_home: np.ndarray
    drawer: object = None      # the Meshcat drawer, when drawing
    simulated: bool = True     # False: a robot over RTDE

    def initialize(self, context):
        """Puts the simulated robot at home, at rest, in a (root) context
        (a real one was checked to be there when it was connected)."""
        if self.simulated:
            set_station_configuration(self.station, context, self.q_home)
        self.monitor.reset_log(context)

    def continue_from(self, context, source, source_context):
        """Puts this cell's root `context` where the cell `source` stands
        in `source_context`: its time, every system's state and a copy of
        its records. For a cell of the same scenario but for faults and
        intrusions that start later (they are the systems' settings, not
        their state): its run goes on from a prefix simulated once for
        many. SceneGraph's state (its own geometry) is not copied: the
        same in both, but for the ids. Raises StateLayoutMismatch, and
        changes nothing, when a system keeps its state in another shape
        (a fault that needs more of it, e.g. a longer frame buffer)."""
        systems = list(leaf_systems(self.diagram))
        sources = list(leaf_systems(source.diagram))
        if len(systems) != len(sources):
            raise StateLayoutMismatch(
                f"{len(systems)} systems against the source's "
                f"{len(sources)}")
        pairs = list(zip(systems, sources))
        for system, other in pairs:
            own = _state_layout(system.GetMyContextFromRoot(context))
            theirs = _state_layout(other.GetMyContextFromRoot(
                source_context))
            if system.get_name() != other.get_name() or own != theirs:
                raise StateLayoutMismatch(
                    f"{system.get_name()} keeps its state as {own}, "
                    f"{other.get_name()} as {theirs}")
        context.SetTime(source_context.get_time())
        for system, other in pairs:
            if isinstance(system, SceneGraph):
                continue
            own = system.GetMyMutableContextFromRoot(context)
            theirs = other.GetMyContextFromRoot(source_context)
            for group in range(theirs.num_discrete_state_groups()):
                own.SetDiscreteState(
                    group, theirs.get_discrete_state(group).value())
            for index in range(theirs.num_abstract_states()):
                own.get_mutable_abstract_state(index).SetFrom(
                    theirs.get_abstract_state(index))
            if theirs.num_continuous_states():
                own.SetContinuousState(
                    theirs.get_continuous_state_vector().CopyToVector())
        self.monitor.reset_log(context,
                               source.monitor.log(source_context).copy())


class StateLayoutMismatch(ValueError):
    """Cell.continue_from between cells whose systems keep their state in
    different shapes."""


def _state_layout(context):
    """A leaf context's state shape: its discrete groups' sizes, its
    continuous size, and each abstract value's type (a Python tuple's
    length too)."""
    abstract = []
    for index in range(context.num_abstract_states()):
        held = context.get_abstract_state(index)
        if not isinstance(held, Value[object]):    # a C++ value
            abstract.append(type(held).__name__)
            continue
        value = held.get_value()
        abstract.append((type(value).__name__, len(value))
                        if isinstance(value, tuple) else
                        type(value).__name__)
    return ([context.get_discrete_state(group).size()
             for group in range(context.num_discrete_state_groups())],
            context.num_continuous_states(), abstract)


def leaf_systems(diagram):
    """The leaf systems of a diagram, its nested diagrams' included, in
    the order they were added."""
    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            yield from leaf_systems(system)
        else:
            yield system


def add_perception(*, builder, scenario, layout, station, clock):
    """The simulated operator and the two Kinects (on the master's
    `clock`); returns (operator, kinects)."""
    operator = builder.AddNamedSystem("operator", OperatorModel(
        scenario.operator, layout, scenario.collaboration, scenario.seed,
        scenario.faults))
    kinects = add_kinect_pair(
        builder, scenario.kinects, seed=scenario.seed, operator=operator,
        robot_geometry=station.GetOutputPort("robot_geometry"), clock=clock,
        faults=scenario.faults)
    builder.Connect(station.GetOutputPort("tcp_pose"),
                    operator.GetInputPort("tcp_pose"))
    return operator, kinects


def add_playback(*, builder, scenario, recording):
    """The operator and the Kinects played back from a recording; returns
    (operator, kinects)."""
    messages = recording.messages
    operator = builder.AddNamedSystem("operator", RecordedOperator(
        messages.get("/operator/skeleton", []), messages.get("/events", [])))
    kinects = [builder.AddNamedSystem(
        f"kinect_{config.name}",
        RecordedKinect(messages[f"/kinect/{role}/body"], config.name))
        for role, config in zip(("master", "slave"), scenario.kinects)]
    return operator, kinects


def add_network_perception(*, builder, receivers, clock):
    """Kinects on other computers (a FrameReceiver each, in the scenario's
    order), read on `clock`; the operator is unknown (no truth to measure
    the clearance with, no phases). Returns (operator, kinects)."""
    operator = builder.AddNamedSystem("operator", RecordedOperator([], []))
    kinects = [builder.AddNamedSystem(
        f"kinect_{receiver.sensor}",
        NetworkKinect(receiver, clock.period, clock.phase))
        for receiver in receivers]
    return operator, kinects


def add_fusion(*, builder, scenario, kinects, fusion_clock):
    """The skeleton fusion on `fusion_clock` (the master's frame clock,
    delayed), fed by the Kinects, and the human-motion filter just after
    each of its steps; returns (fusion, human_motion)."""
    fusion = builder.AddNamedSystem("fusion", SkeletonFusion(
        scenario.fusion, sensor_extrinsics(scenario),
        offset=fusion_clock.phase, period=fusion_clock.period,
        latencies=sensor_latencies(scenario.kinects)))
    for i, kinect in enumerate(kinects):
        builder.Connect(kinect.GetOutputPort("body_frame"),
                        fusion.get_input_port(i))
    human = builder.AddNamedSystem("human_motion", HumanMotionEstimator(
        scenario.safety.kalman_acceleration_noise,
        offset=fusion_clock.phase + FILTER_DELAY,
        period=fusion_clock.period))
    builder.Connect(fusion.GetOutputPort("fused"),
                    human.GetInputPort("fused"))
    return fusion, human


def add_controller(*, builder, scenario, control_plant, station, fusion,
                   human, sequencer):
    """The potential-field controller of equations (1)-(4) (with the SSM
    layer) between the perception, the task and the station; returns
    it."""
    sensor_latency = min(sensor_latencies(scenario.kinects)) + \
        scenario.fusion.processing_delay
    controller = builder.AddNamedSystem(
        "avoidance", PotentialFieldController(
            scenario.avoidance, control_plant, scenario.safety,
            station.capsules, scenario.robot.speedj_acceleration,
            sensor_latency, scenario.faults, station.fixed_boxes,
            scenario.robot.force_limit))
    builder.Connect(human.GetOutputPort("human"),
                    controller.GetInputPort("human"))
    builder.Connect(fusion.GetOutputPort("fused"),
                    controller.GetInputPort("fused"))
    builder.Connect(station.GetOutputPort("q"), controller.GetInputPort("q"))
    builder.Connect(station.GetOutputPort("qdot"),
                    controller.GetInputPort("qdot"))
    builder.Connect(sequencer.GetOutputPort("reference"),
                    controller.GetInputPort("reference"))
    builder.Connect(controller.GetOutputPort("qdot_command"),
                    station.GetInputPort("qdot_command"))
    builder.Connect(controller.GetOutputPort("command_stamp"),
                    station.GetInputPort("command_stamp"))
    if station.HasInputPort("data_stamp"):
        builder.Connect(controller.GetOutputPort("data_stamp"),
                        station.GetInputPort("data_stamp"))
    return controller


def connect_task(*, builder, sequencer, station, operator, fusion,
                 controller):
    """The task sequencer's inputs and outputs: the TCP, the fused
    skeleton, the controller's status, the human's phase, the gripper and
    the robot's zone occupancy."""
    builder.Connect(fusion.GetOutputPort("fused"),
                    sequencer.GetInputPort("fused"))
    builder.Connect(sequencer.GetOutputPort("gripper_command"),
                    station.GetInputPort("gripper_command"))
    builder.Connect(station.GetOutputPort("tcp_pose"),
                    sequencer.GetInputPort("tcp_pose"))
    builder.Connect(controller.GetOutputPort("status"),
                    sequencer.GetInputPort("controller_status"))
    builder.Connect(operator.GetOutputPort("phase"),
                    sequencer.GetInputPort("human_phase"))
    builder.Connect(sequencer.GetOutputPort("robot_in_zone"),
                    operator.GetInputPort("robot_in_zone"))


def add_monitor(*, builder, scenario, sequencer, station, operator,
                controller):
    """The true human-robot clearance, the force the robot presses into
    the operator with (for the simulated station's force limit; a real
    UR senses its own), and the cycle monitor that samples everything at
    the control instants; returns (monitor, clearance)."""
    monitor = builder.AddNamedSystem(
        "monitor", CycleMonitor(sequencer.plan))
    clearance = builder.AddNamedSystem("clearance", HumanRobotClearance())
    builder.Connect(operator.GetOutputPort("body"),
                    clearance.GetInputPort("body"))
    builder.Connect(station.GetOutputPort("robot_geometry"),
                    clearance.GetInputPort("robot_geometry"))
    if station.HasInputPort("contact_force"):
        force = builder.AddNamedSystem("contact_force",
                                       ContactForce(controller.kinematics))
        builder.Connect(clearance.GetOutputPort("clearance"),
                        force.GetInputPort("clearance"))
        for name in ("q", "qdot"):
            builder.Connect(station.GetOutputPort(name),
                            force.GetInputPort(name))
        builder.Connect(force.GetOutputPort("contact_force"),
                        station.GetInputPort("contact_force"))
    for source, name in (
            (operator.GetOutputPort("phase"), "human_phase"),
            (sequencer.GetOutputPort("status"), "robot_status"),
            (controller.GetOutputPort("status"), "controller_status"),
            (controller.GetOutputPort("diagnostics"), "diagnostics"),
            (station.GetOutputPort("tcp_pose"), "tcp_pose"),
            (sequencer.GetOutputPort("reference"), "reference"),
            (clearance.GetOutputPort("clearance"), "clearance"),
            (clearance.GetOutputPort("pair_separations"),
             "pair_separations"),
            (station.GetOutputPort("q"), "q"),
            (station.GetOutputPort("qdot"), "qdot")):
        builder.Connect(source, monitor.GetInputPort(name))
    return monitor, clearance


def add_recorder(*, builder, log, scenario, fusion_clock, operator, kinects,
                 fusion, controller, station, sequencer, clearance):
    """The MCAP recorder of every channel of the log schema."""
    recorder = builder.AddNamedSystem("recorder", McapRecorder(
        log, sequencer.plan, fusion_clock=fusion_clock,
        safety_mode=scenario.safety.mode,
        robot_parts=[c.name for c in controller.kinematics.capsules]))
    sources = {
        "skeleton": operator.GetOutputPort("skeleton"),
        "body_frame_master": kinects[0].GetOutputPort("body_frame"),
        "body_frame_slave": kinects[1].GetOutputPort("body_frame"),
        "fused": fusion.GetOutputPort("fused"),
        "diagnostics": controller.GetOutputPort("diagnostics"),
        "tcp_pose": station.GetOutputPort("tcp_pose"),
        "clearance": clearance.GetOutputPort("clearance"),
        "robot_geometry": station.GetOutputPort("robot_geometry"),
        "q": station.GetOutputPort("q"),
        "qdot": station.GetOutputPort("qdot"),
        "qdot_command": controller.GetOutputPort("qdot_command"),
        "gripper_opening": station.GetOutputPort("gripper_opening"),
        "reference": sequencer.GetOutputPort("reference"),
        "human_phase": operator.GetOutputPort("phase"),
        "robot_status": sequencer.GetOutputPort("status"),
    }
    for name, port in sources.items():
        builder.Connect(port, recorder.GetInputPort(name))


def build_cell(scenario, *, log=None, meshcat=None, recording=None,
               go_home=False, skeletons=None):
    """The cell Diagram of a Scenario (see docs/architecture.md). `log`: an
    McapLog to record into; `meshcat`: a Meshcat to draw the cell in;
    `recording`: a replay.Recording whose body frames (and operator
    events) replace the simulated operator and Kinects; go_home: with
    robot.interface rtde, move a robot that is not at home there (else it
    is refused); skeletons: body_stream.FrameReceivers, one per scenario
    Kinect, whose frames replace the simulated Kinects (a run in real
    time)."""
    builder = DiagramBuilder()
    control_plant = make_control_plant(
        scenario.resolve(scenario.model_directives))
    builder.AddNamedSystem("control_plant_keep_alive",
                           SharedPointerSystem(control_plant))
    layout = station_layout(control_plant)
    check_control_points(scenario, control_plant)
    # The task first: its plan is what must be reachable before the
    # station is built at home.
    sequencer = TaskSequencer(scenario.task, layout, scenario.collaboration,
                              scenario.robot.gripper_open_width)
    q_home = check_reachable(scenario, ArmKinematics(control_plant),
                             sequencer.plan)
    simulated = scenario.robot.interface == "sim"
    station = builder.AddNamedSystem("ur3_station", make_station(
        scenario, q_home, hardware=not simulated, go_home=go_home,
        meshcat=meshcat))

    networked = skeletons is not None
    clock, fusion_delay = perception_schedule(
        scenario.kinects, scenario.fusion, scenario.seed, networked)
    if networked:
        operator, kinects = add_network_perception(
            builder=builder, receivers=skeletons, clock=clock)
    elif recording is None:
        operator, kinects = add_perception(
            builder=builder, scenario=scenario, layout=layout,
            station=station, clock=clock)
    else:
        operator, kinects = add_playback(builder=builder, scenario=scenario,
                                         recording=recording)
    fusion_clock = FrameClock(clock.period, clock.phase + fusion_delay)
    fusion, human = add_fusion(builder=builder, scenario=scenario,
                               kinects=kinects, fusion_clock=fusion_clock)
    builder.AddNamedSystem("task", sequencer)
    controller = add_controller(
        builder=builder, scenario=scenario, control_plant=control_plant,
        station=station, fusion=fusion, human=human, sequencer=sequencer)
    connect_task(builder=builder, sequencer=sequencer, station=station,
                 operator=operator, fusion=fusion, controller=controller)
    monitor, clearance = add_monitor(
        builder=builder, scenario=scenario, sequencer=sequencer,
        station=station, operator=operator, controller=controller)
    if log is not None:
        add_recorder(builder=builder, log=log, scenario=scenario,
                     fusion_clock=fusion_clock, operator=operator,
                     kinects=kinects, fusion=fusion, controller=controller,
                     station=station, sequencer=sequencer,
                     clearance=clearance)
    drawer = None
    if meshcat is not None:
        drawer = add_cell_visualization(builder, meshcat, scenario, layout,
                                        station, operator, fusion,
                                        controller, sequencer)
    diagram = builder.Build()
    diagram.set_name(f"hrc_cell_{scenario.collaboration}")
    return Cell(diagram, station, operator, kinects, fusion, controller,
                sequencer, monitor, layout, q_home, drawer, simulated)
