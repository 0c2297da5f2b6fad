"""The real UR3 as a Drake station (Drake's MakeHardwareStation symmetry):
the simulated station's ports, backed by ur_rtde over the network.

Every control period (62.5 Hz) the arm's measured joints are read from
RTDEReceiveInterface, and the joint velocity command goes out as
RTDEControlInterface.speedJ (speedStop once it falls to zero). The same
checks as the simulated servo run first: a non-finite command is replaced
by zero and counted; no new command_stamp for `command_timeout` and the
arm is stopped (a trip counted, as the station's watchdog); and UR's own
RTDE watchdog is set, so that the robot stops by itself when this process
stops sending. The robot's protective stop is read and counted (output
limit_stops, as the simulated station's joint-limit stop); its mode and
safety status are an output. A control program that stops under the
running cell (UR's watchdog, the pendant) ends the run: RobotProgramStopped.
The 2F-85 is not driven over RTDE (it has its own socket): gripper_opening
repeats the command."""

import logging
import math
import time
import weakref

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer, PassThrough

from cell.core.errors import CellInputError
from cell.core.rates import CONTROL_PERIOD
from cell.robot.kinematics import NUM_JOINTS, VELOCITY_LIMITS
from cell.robot.models import add_cell_models
from cell.robot.rtde_protocol import RUNTIME_PLAYING
from cell.robot.ur3_station import (
    RobotPose,
    fixed_boxes,
    make_control_plant,
    robot_capsules,
)

_log = logging.getLogger(__name__)
# The robot's state is read this long before each control instant, and the
# command sent this long after it (longer than the control step takes:
# docs/real-cell.md) [s].
READ_LEAD = 0.0005
SEND_DELAY = 0.003
# How long connect_ur3 waits for the robot's program to report playing [s].
PROGRAM_START_TIMEOUT = 2.0
# State vector layout of RtdeArm.
_Q, _QD = slice(0, 6), slice(6, 12)
(_REJECTED, _STAMP, _SEEN, _TRIPS, _STOPS, _PROTECTIVE, _MOVING, _MODE,
 _SAFETY, _RUNTIME, _WATCHED) = range(12, 23)
_SIZE = 23
# The robot connections this process has open (stop_robots stops them).
_OPEN = weakref.WeakSet()


def cell_geometry(directives):
    """The robot's collision capsules and the cell's fixed boxes (as the
    simulated station's), read from the models with a scene graph."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_cell_models(plant, directives)
    plant.Finalize()
    return robot_capsules(plant, scene_graph), fixed_boxes(plant, scene_graph)


class RobotProgramStopped(RuntimeError):
    """The robot's control program stopped under a running cell: the arm
    no longer takes commands, so the run ends."""


class RtdeArm(LeafSystem):
    """The UR3 over ur_rtde (LeafSystem, 62.5 Hz).

    Inputs: qdot_command (6), command_stamp (1, optional), as the
    simulated station's; data_stamp (1, optional): the sample time of the
    skeleton data behind the command (the controller's), for the latency.
    Outputs: state (q, qdot measured), rejected_commands, watchdog_trips,
    limit_stops (protective stops seen), robot_status (robot mode, safety
    status bits, runtime state). The state is read READ_LEAD before each
    control instant; the command goes out SEND_DELAY after it.
    `receive` and `control`: connected RTDEReceiveInterface and
    RTDEControlInterface. UR's RTDE watchdog (the program stops when no
    input arrives for 1 / watchdog_frequency) is set at the first read,
    so that building the diagram does not trip it.
    """

    def __init__(self, receive, control, acceleration, command_timeout,
                 watchdog_frequency=10.0):
        super().__init__()
        self._receive, self._control = receive, control
        self._watchdog = watchdog_frequency
        self._acceleration = acceleration
        self._timeout = command_timeout
        # The wall-clock time of every update, and each speedJ's age of the
        # skeleton data behind it (a hardware system: the control loop's
        # jitter and latency are measured, not simulated).
        self.update_times = []
        self.latencies = []
        self._last_sample = None
        _OPEN.add(self)
        self._command = self.DeclareVectorInputPort("qdot_command",
                                                    NUM_JOINTS)
        self._stamp = self.DeclareVectorInputPort("command_stamp", 1)
        self._data_stamp = self.DeclareVectorInputPort("data_stamp", 1)
        initial = np.zeros(_SIZE)
        initial[_Q] = receive.getActualQ()
        initial[_MODE] = receive.getRobotMode()
        initial[_SAFETY] = receive.getSafetyStatusBits()
        initial[_RUNTIME] = receive.getRuntimeState()
        initial[_STAMP] = -np.inf
        self._state = self.DeclareDiscreteState(initial)
        ticket = {self.discrete_state_ticket(self._state)}

        def output(name, start, size):
            self.DeclareVectorOutputPort(
                name, size, lambda context, out: out.SetFromVector(
                    context.get_discrete_state(self._state).value()[
                        start:start + size]),
                prerequisites_of_calc=ticket)
        output("state", 0, 2 * NUM_JOINTS)
        output("rejected_commands", _REJECTED, 1)
        output("watchdog_trips", _TRIPS, 1)
        output("limit_stops", _STOPS, 1)
        output("robot_status", _MODE, 3)
        # Two events a control period: the robot's state is read just
        # before the control instant, for the controller's step, and that
        # step's command is sent SEND_DELAY after it, at a wall-clock time
        # that does not depend on how long the step took (the jitter).
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=CONTROL_PERIOD, offset_sec=CONTROL_PERIOD - READ_LEAD,
            update=self._Read)
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=CONTROL_PERIOD, offset_sec=SEND_DELAY,
            update=self._Send)

    def _Read(self, context, state):
        x = context.get_discrete_state(self._state).value().copy()
        if not x[_WATCHED]:
            # Not a real-time command either: set before the first step.
            self._control.setWatchdog(self._watchdog)
            x[_WATCHED] = 1
        receive = self._receive
        x[_Q], x[_QD] = receive.getActualQ(), receive.getActualQd()
        x[_MODE] = receive.getRobotMode()
        x[_SAFETY] = receive.getSafetyStatusBits()
        x[_RUNTIME] = receive.getRuntimeState()
        protective = receive.isProtectiveStopped()
        if protective and not x[_PROTECTIVE]:
            x[_STOPS] += 1
            _log.warning("rtde: the robot protective-stopped at t = %.3f s",
                         context.get_time())
        x[_PROTECTIVE] = protective
        state.get_mutable_discrete_state(self._state).set_value(x)

    def _Send(self, context, state):
        self.update_times.append(time.perf_counter())
        x = context.get_discrete_state(self._state).value().copy()
        t = context.get_time()
        protective = bool(x[_PROTECTIVE])
        if not protective and x[_RUNTIME] != RUNTIME_PLAYING:
            raise RobotProgramStopped(
                f"the robot's control program is not running (RTDE runtime "
                f"state {x[_RUNTIME]:.0f}) at t = {t:.3f} s: UR's watchdog "
                f"stopped it after no command for "
                f"{1e3 / self._watchdog:.0f} ms (this PC stalled), or it "
                "was stopped on the pendant or the dashboard. The arm is "
                "stopped; start the run again")
        command = np.array(self._command.Eval(context), dtype=float)
        if self._stamp.HasValue(context):
            stamp = self._stamp.Eval(context)[0]
            if stamp != x[_STAMP]:
                x[_STAMP], x[_SEEN] = stamp, t
            elif t - x[_SEEN] > self._timeout:
                if x[_MOVING]:
                    x[_TRIPS] += 1
                    _log.warning("rtde: no new command for %.0f ms at t = "
                                 "%.3f s; stopping", (t - x[_SEEN]) * 1e3,
                                 t)
                command = np.zeros(NUM_JOINTS)
        if not np.all(np.isfinite(command)):
            _log.warning("rtde: non-finite command %s at t = %.3f s; "
                         "stopping", command, t)
            x[_REJECTED] += 1
            command = np.zeros(NUM_JOINTS)
        command = np.clip(command, -VELOCITY_LIMITS, VELOCITY_LIMITS)
        moving = bool(np.any(command)) and not protective
        if moving:
            self._control.speedJ(command.tolist(), self._acceleration,
                                 CONTROL_PERIOD)
            if self._data_stamp.HasValue(context):
                # The first command that uses a frame (the next ones reuse
                # it, up to one frame period older, until the next fusion).
                sample = self._data_stamp.Eval(context)[0]
                if sample != self._last_sample:
                    self.latencies.append(t - sample)
                    self._last_sample = sample
        elif x[_MOVING]:
            self._control.speedStop(self._acceleration)
        elif not protective:
            # At rest: zero speed keeps UR's watchdog fed. (kickWatchdog is
            # not a real-time command: ur_rtde waits for the script's next
            # cycle, up to 8 ms, and the control loop with it.)
            self._control.speedJ([0.0] * NUM_JOINTS, self._acceleration,
                                 CONTROL_PERIOD)
        else:
            self._control.kickWatchdog()
        x[_MOVING] = moving
        state.get_mutable_discrete_state(self._state).set_value(x)


    def jitter(self):
        """|wall-clock interval between updates - CONTROL_PERIOD| [s], one
        per interval."""
        return np.abs(np.diff(self.update_times) - CONTROL_PERIOD)

    def stop(self):
        """speedStop, then close both connections (idempotent)."""
        if self._control.isConnected():
            self._control.speedStop(self._acceleration)
            self._control.disconnect()
        if self._receive.isConnected():
            self._receive.disconnect()


def stop_robots():
    """Stops every robot this process drives (Ctrl-C, SIGTERM, errors)."""
    for arm in list(_OPEN):
        arm.stop()


def connect_ur3(host, q_home, go_home=False, tolerance=0.01):
    """(receive, control) ur_rtde interfaces to the robot at `host`, its
    program running, the arm at q_home. Raises
    CellInputError when the robot cannot be reached or is not at home
    (unless go_home: then a slow moveJ takes it there)."""
    import rtde_control
    import rtde_receive
    try:
        receive = rtde_receive.RTDEReceiveInterface(host)
        control = rtde_control.RTDEControlInterface(host)
    except RuntimeError as e:
        raise CellInputError(f"robot.host {host}", f"no UR controller "
                             f"reached over RTDE: {e}") from None
    # The control interface has started its script; the receive
    # interface's state lags by a packet or two. The station's first
    # command judges the program by that state, so wait for it (a run
    # test saw "stopped" from the program before).
    deadline = time.monotonic() + PROGRAM_START_TIMEOUT
    while receive.getRuntimeState() != RUNTIME_PLAYING:
        if time.monotonic() > deadline:
            control.disconnect()
            receive.disconnect()
            raise CellInputError(
                f"robot.host {host}", "the robot's control program did not "
                f"start within {PROGRAM_START_TIMEOUT:.0f} s (RTDE runtime "
                f"state {receive.getRuntimeState()}); is the robot in "
                "remote control, brakes released?")
        time.sleep(0.002)
    q = np.array(receive.getActualQ())
    off = np.abs(q - q_home)
    if off.max() > tolerance:
        if not go_home:
            control.disconnect()
            receive.disconnect()
            joint = int(np.argmax(off))
            raise CellInputError(
                f"robot.host {host}",
                f"the robot is not at the scenario's home (joint {joint} at "
                f"{q[joint]:.3f} rad, home {q_home[joint]:.3f} rad); move "
                "it there, or pass --go-home for a slow moveJ")
        _log.warning("rtde: moving the robot home (moveJ at 0.2 rad/s)")
        if not control.moveJ(list(q_home), 0.2, 0.5):
            raise CellInputError(f"robot.host {host}",
                                 "the moveJ home was refused (protective "
                                 "stop? program not running?)")
    return receive, control


class RtdeStation(Diagram):
    """The RTDE station Diagram, with the simulated station's ports:
    inputs qdot_command, command_stamp, gripper_command (and data_stamp,
    for the frame-to-command latency); outputs q, qdot,
    state, tcp_pose, robot_geometry (from the measured q), gripper_opening
    (the command), rejected_commands, watchdog_trips, limit_stops,
    robot_status. `connection`: (receive, control) already connected
    (default: connect_ur3)."""

    def __init__(self, config, directives, q_home, host, go_home=False,
                 connection=None):
        super().__init__()
        receive, control = connection or connect_ur3(host, q_home, go_home)
        builder = DiagramBuilder()
        arm = builder.AddNamedSystem("rtde_arm", RtdeArm(
            receive, control, config.speedj_acceleration,
            config.command_timeout, config.rtde_watchdog_frequency))
        control_plant = make_control_plant(directives)
        capsules, self.fixed_boxes = cell_geometry(directives)
        pose = builder.AddNamedSystem(
            "robot_pose", RobotPose(control_plant, capsules))
        builder.Connect(arm.GetOutputPort("state"), pose.get_input_port())
        split = builder.AddNamedSystem("state_split",
                                       Demultiplexer([NUM_JOINTS, NUM_JOINTS]))
        builder.Connect(arm.GetOutputPort("state"), split.get_input_port())
        gripper = builder.AddNamedSystem("gripper", PassThrough(1))
        builder.ExportInput(arm.GetInputPort("qdot_command"), "qdot_command")
        builder.ExportInput(arm.GetInputPort("command_stamp"), "command_stamp")
        builder.ExportInput(arm.GetInputPort("data_stamp"), "data_stamp")
        builder.ExportInput(gripper.get_input_port(), "gripper_command")
        builder.ExportOutput(split.get_output_port(0), "q")
        builder.ExportOutput(split.get_output_port(1), "qdot")
        builder.ExportOutput(arm.GetOutputPort("state"), "state")
        builder.ExportOutput(pose.GetOutputPort("tcp_pose"), "tcp_pose")
        builder.ExportOutput(pose.GetOutputPort("robot_geometry"),
                             "robot_geometry")
        builder.ExportOutput(gripper.get_output_port(), "gripper_opening")
        for name in ("rejected_commands", "watchdog_trips", "limit_stops",
                     "robot_status"):
            builder.ExportOutput(arm.GetOutputPort(name), name)
        builder.BuildInto(self)
        self.set_name("rtde_station")
        self.capsules = pose.capsules
        self._arm = arm

    def control_loop(self):
        """The control loop's timing over the run: the wall-clock jitter of
        its periods and the frame-sample-to-speedJ latency of its commands,
        as {"jitter": {...}, "latency": {...}}, each with p99, median [s]
        and count (NaN without samples)."""
        def statistics(values):
            values = np.asarray(values, dtype=float)
            p99, median = (np.percentile(values, [99, 50]) if len(values)
                           else (math.nan, math.nan))
            return {"p99": float(p99), "median": float(median),
                    "count": len(values)}
        return {"jitter": statistics(self._arm.jitter()),
                "latency": statistics(self._arm.latencies)}
