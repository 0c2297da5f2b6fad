"""Builds the whole cell Diagram from a Scenario: operator, two Kinects,
fusion, controller, UR3 station, task sequencer and monitor, at the 30 Hz
and 62.5 Hz rates of the paper."""

import dataclasses

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import SharedPointerSystem

from cell.assembly.scenario import sensor_extrinsics
from cell.control.controller import PotentialFieldController
from cell.core.errors import CellInputError
from cell.core.rates import CONTROL_PERIOD, KINECT_PERIOD
from cell.human.operator import OperatorModel
from cell.logs.recording import McapRecorder
from cell.logs.replay import RecordedKinect, RecordedOperator
from cell.logs.visualization import add_cell_visualization
from cell.perception.fusion import SkeletonFusion
from cell.perception.human_motion import HumanMotionEstimator
from cell.perception.kinect import (
    FrameClock,
    KinectSensor,
    slave_handover_delay,
)
from cell.perception.network_kinect import NetworkKinect
from cell.robot.kinematics import ArmKinematics, solve_tcp_ik
from cell.robot.models import station_layout
from cell.robot.rtde_station import make_rtde_station
from cell.robot.ur3_station import (
    make_control_plant,
    make_ur3_station,
    set_station_configuration,
)
from cell.task.monitor import CycleMonitor, HumanRobotClearance
from cell.task.sequencer import TaskSequencer, tool_down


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


# The human-motion filter runs this long after each fusion step [s].
FILTER_DELAY = 0.0005
# Networked sensors: the streams are read this long before each control
# instant, and the fusion runs FILTER_DELAY after that [s].
NETWORK_LEAD = 0.004


def perception_schedule(scenario, networked=False):
    """(the clock the fusion runs on, how long after its ticks [s]).
    Simulated Kinects: the master's frame clock, once the slave's frame has
    reached the master PC. Networked ones (their own free-running clocks,
    unknown here): every control period, just before the control tick, so
    that a frame waits at most one control period for the controller."""
    if networked:
        return (FrameClock(CONTROL_PERIOD, CONTROL_PERIOD - NETWORK_LEAD),
                FILTER_DELAY)
    return (FrameClock.of(scenario.kinects[0], 0, scenario.seed),
            scenario.kinects[1].trigger_delay +
            scenario.fusion.processing_delay)


def sensor_latencies(scenario):
    """Each Kinect's sampling-to-delivery time [s]: the least age its
    frames can have at the fusion."""
    return [k.latency_frames * KINECT_PERIOD for k in scenario.kinects]


def _add_perception(builder, scenario, layout, station, clock):
    """The simulated operator and the two Kinects (on the master's
    `clock`)."""
    operator = builder.AddNamedSystem("operator", OperatorModel(
        scenario.operator, layout, scenario.collaboration, scenario.seed,
        scenario.faults))
    kinects = []
    for i, config in enumerate(scenario.kinects):
        kinect = builder.AddNamedSystem(
            f"kinect_{config.name}",
            KinectSensor(config, i, scenario.seed, master=(i == 0),
                         faults=scenario.faults, master_clock=clock))
        builder.Connect(operator.GetOutputPort("skeleton"),
                        kinect.GetInputPort("skeleton"))
        builder.Connect(operator.GetOutputPort("body"),
                        kinect.GetInputPort("body"))
        builder.Connect(station.GetOutputPort("robot_geometry"),
                        kinect.GetInputPort("robot_geometry"))
        kinects.append(kinect)
    builder.Connect(kinects[0].GetOutputPort("trigger"),
                    kinects[1].GetInputPort("trigger"))
    builder.Connect(station.GetOutputPort("tcp_pose"),
                    operator.GetInputPort("tcp_pose"))
    return operator, kinects


def _add_playback(builder, scenario, recording):
    """The operator and the Kinects played back from a recording."""
    messages = recording.messages
    operator = builder.AddNamedSystem("operator", RecordedOperator(
        messages.get("/operator/skeleton", []), messages.get("/events", [])))
    kinects = [builder.AddNamedSystem(
        f"kinect_{config.name}",
        RecordedKinect(messages[f"/kinect/{role}/body"], config.name))
        for role, config in zip(("master", "slave"), scenario.kinects)]
    return operator, kinects


def _add_network_perception(builder, receivers, clock):
    """Kinects on other computers (a FrameReceiver each, in the scenario's
    order), read on `clock`; the operator is unknown (no truth to measure
    the clearance with, no phases)."""
    operator = builder.AddNamedSystem("operator", RecordedOperator([], []))
    kinects = [builder.AddNamedSystem(
        f"kinect_{receiver.sensor}",
        NetworkKinect(receiver, clock.period, clock.phase))
        for receiver in receivers]
    return operator, kinects


def _reachable_field(scenario, point):
    """The scenario field that put a task point where it is."""
    task = scenario.task
    if np.allclose(point[:2], task.home) and point[2] == task.path_height:
        return "task.home"
    if np.allclose(point[:2], task.gate) and point[2] == task.path_height:
        return "task.gate"
    if point[2] == task.path_height:
        return "task.path_height"
    return "model_directives"          # a grasp point on a modelled cube


def home_configuration(scenario):
    """The UR3's joint positions at the task's home (tool down at
    task.home, path_height); raises CellInputError when out of reach."""
    control_plant = make_control_plant(
        scenario.resolve(scenario.model_directives))
    return _check_reachable(scenario, ArmKinematics(control_plant), [])


def _check_reachable(scenario, kinematics, plan):
    """Every point of the task's path is reachable with the tool down (the
    IK converges); returns the joint positions at home. Raises
    CellInputError naming the field that put a point out of reach."""
    task = scenario.task
    home = np.array([*task.home, task.path_height])
    points = [home] + [p for operation in plan for segment in operation
                       for p in (segment.start, segment.end)]
    solved = {}
    for point in points:
        key = tuple(np.round(point, 9))
        if key in solved:
            continue
        try:
            solved[key] = solve_tcp_ik(kinematics,
                                       RigidTransform(tool_down(), point))
        except ValueError:
            raise CellInputError(
                scenario.source or "<scenario>",
                f"{_reachable_field(scenario, point)}: the UR3 cannot put "
                f"its TCP at {np.round(point, 3).tolist()} with the tool "
                "down (out of reach)") from None
    return solved[tuple(np.round(home, 9))]


def _check_control_points(scenario, control_plant):
    """Every control point is on a frame of the robot model; raises
    CellInputError naming the field otherwise."""
    for i, point in enumerate(scenario.avoidance.control_points):
        if not control_plant.HasFrameNamed(point.body):
            robot = control_plant.GetModelInstanceByName("ur3")
            frames = sorted(
                control_plant.get_body(b).name()
                for b in control_plant.GetBodyIndices(robot))
            raise CellInputError(
                scenario.source or "<scenario>",
                f"avoidance.control_points[{i}].body: the robot model has "
                f"no frame {point.body!r} (its links: {frames})")


def build_cell(scenario, log=None, meshcat=None, recording=None,
               go_home=False, skeletons=None):
    """The cell Diagram of a Scenario (see README.md, "How the cell is
    built"). `log`: an McapLog to record into; `meshcat`: a Meshcat to draw
    the cell in; `recording`: a replay.Recording whose body frames (and
    operator events) replace the simulated operator and Kinects; go_home:
    with robot.interface rtde, move a robot that is not at home there
    (else it is refused); skeletons: body_stream.FrameReceivers, one per
    scenario Kinect, whose frames replace the simulated Kinects (a run in
    real time)."""
    builder = DiagramBuilder()
    directives = scenario.resolve(scenario.model_directives)
    control_plant = make_control_plant(directives)
    builder.AddNamedSystem("control_plant_keep_alive",
                           SharedPointerSystem(control_plant))
    layout = station_layout(control_plant)
    _check_control_points(scenario, control_plant)
    # The task first: its plan is what must be reachable before the
    # station is built at home.
    task = TaskSequencer(scenario.task, layout, scenario.collaboration,
                         scenario.robot.gripper_open_width)
    q_home = _check_reachable(scenario, ArmKinematics(control_plant),
                              task.plan)

    simulated = scenario.robot.interface == "sim"
    if simulated:
        station = make_ur3_station(scenario.robot, directives, q_home,
                                   scenario.faults)
    elif meshcat is not None:
        raise CellInputError(scenario.source or "<scenario>",
                             "robot.interface rtde: Meshcat draws the "
                             "simulated station; log the run (--log) and "
                             "open it in Foxglove")
    else:
        station = make_rtde_station(scenario.robot, directives, q_home,
                                    scenario.robot.host, go_home)
    station = builder.AddNamedSystem("ur3_station", station)
    networked = skeletons is not None
    clock, fusion_delay = perception_schedule(scenario, networked)
    if networked:
        operator, kinects = _add_network_perception(builder, skeletons,
                                                    clock)
    elif recording is None:
        operator, kinects = _add_perception(builder, scenario, layout,
                                            station, clock)
    else:
        operator, kinects = _add_playback(builder, scenario, recording)
    # Fusion runs on the master's frame clock.
    fusion_offset = clock.phase + fusion_delay
    fusion = builder.AddNamedSystem("fusion", SkeletonFusion(
        scenario.fusion, sensor_extrinsics(scenario), offset=fusion_offset,
        period=clock.period, latencies=sensor_latencies(scenario)))
    for i, kinect in enumerate(kinects):
        builder.Connect(kinect.GetOutputPort("body_frame"),
                        fusion.get_input_port(i))

    # The human-motion filter runs just after each fusion step.
    human = builder.AddNamedSystem("human_motion", HumanMotionEstimator(
        scenario.safety.kalman_acceleration_noise,
        offset=fusion_offset + FILTER_DELAY, period=clock.period))
    builder.Connect(fusion.GetOutputPort("fused"),
                    human.GetInputPort("fused"))
    sensor_latency = min(sensor_latencies(scenario)) + \
        scenario.fusion.processing_delay
    controller = builder.AddNamedSystem(
        "avoidance", PotentialFieldController(
            scenario.avoidance, control_plant, scenario.safety,
            station.GetSubsystemByName("robot_pose").capsules,
            scenario.robot.speedj_acceleration, sensor_latency,
            scenario.faults))
    builder.Connect(human.GetOutputPort("human"),
                    controller.GetInputPort("human"))
    sequencer = builder.AddNamedSystem("task", task)
    monitor = builder.AddNamedSystem(
        "monitor", CycleMonitor(sequencer.plan, scenario.monitor.period))
    clearance = builder.AddNamedSystem("clearance", HumanRobotClearance())
    builder.Connect(operator.GetOutputPort("body"),
                    clearance.GetInputPort("body"))
    builder.Connect(station.GetOutputPort("robot_geometry"),
                    clearance.GetInputPort("robot_geometry"))

    fused = fusion.GetOutputPort("fused")
    builder.Connect(fused, controller.GetInputPort("fused"))
    builder.Connect(fused, sequencer.GetInputPort("fused"))
    builder.Connect(station.GetOutputPort("q"), controller.GetInputPort("q"))
    builder.Connect(station.GetOutputPort("qdot"),
                    controller.GetInputPort("qdot"))
    builder.Connect(sequencer.GetOutputPort("reference"),
                    controller.GetInputPort("reference"))
    builder.Connect(controller.GetOutputPort("qdot_command"),
                    station.GetInputPort("qdot_command"))
    builder.Connect(controller.GetOutputPort("command_stamp"),
                    station.GetInputPort("command_stamp"))
    if not simulated:
        builder.Connect(controller.GetOutputPort("data_stamp"),
                        station.GetInputPort("data_stamp"))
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

    builder.Connect(operator.GetOutputPort("phase"),
                    monitor.GetInputPort("human_phase"))
    builder.Connect(sequencer.GetOutputPort("status"),
                    monitor.GetInputPort("robot_status"))
    builder.Connect(controller.GetOutputPort("status"),
                    monitor.GetInputPort("controller_status"))
    builder.Connect(controller.GetOutputPort("diagnostics"),
                    monitor.GetInputPort("diagnostics"))
    builder.Connect(station.GetOutputPort("tcp_pose"),
                    monitor.GetInputPort("tcp_pose"))
    builder.Connect(sequencer.GetOutputPort("reference"),
                    monitor.GetInputPort("reference"))
    builder.Connect(clearance.get_output_port(),
                    monitor.GetInputPort("clearance"))
    builder.Connect(station.GetOutputPort("q"), monitor.GetInputPort("q"))
    builder.Connect(station.GetOutputPort("qdot"),
                    monitor.GetInputPort("qdot"))

    if log is not None:
        recorder = builder.AddNamedSystem("recorder", McapRecorder(
            log, sequencer.plan, clock, fusion_delay,
            0.0 if networked else slave_handover_delay(scenario.kinects[1]),
            scenario.safety.mode,
            [c.name for c in controller.kinematics.capsules]))
        sources = {
            "skeleton": operator.GetOutputPort("skeleton"),
            "body_frame_master": kinects[0].GetOutputPort("body_frame"),
            "body_frame_slave": kinects[1].GetOutputPort("body_frame"),
            "fused": fused,
            "diagnostics": controller.GetOutputPort("diagnostics"),
            "tcp_pose": station.GetOutputPort("tcp_pose"),
            "clearance": clearance.get_output_port(),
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
    drawer = None
    if meshcat is not None:
        drawer = add_cell_visualization(builder, meshcat, scenario, layout,
                                        station, operator, fusion,
                                        controller, sequencer)

    diagram = builder.Build()
    diagram.set_name(f"hrc_cell_{scenario.collaboration}")
    return Cell(diagram, station, operator, kinects, fusion, controller,
                sequencer, monitor, layout, q_home, drawer, simulated)
