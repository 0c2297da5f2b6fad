"""A simulated UR3 behind a UR controller's own interfaces, in real time:
RTDE on port 30004 (protocol 2, 125 Hz as a CB3), the dashboard server on
29999 and the script port 30003, enough for ur_rtde's RTDEReceiveInterface
and RTDEControlInterface (shared/reference/ur3-kinect-facts.md §3.5).

The arm is the cell's UR3 station (the MultibodyPlant with its PD servos),
stepped one 8 ms servo period per tick of a deadline loop. The emulator
does what ur_rtde's control script does on a real controller: it reads the
command register the client writes (input_int_register_0 and the double
registers), answers "ready" (1) and "done" (2) in output_int_register_0,
and carries out speedJ (UR's speedj: the leading axis ramps at the given
acceleration, the others scaled to arrive with it), speedStop, stopJ,
moveJ (a synchronized trapezoid), servoJ (tracking the target over its
time), the RTDE watchdog and stopScript. A command it does not emulate
stops the script with a logged error, as a URScript error stops a real
program. A joint that would pass its limit protective-stops the arm until
the dashboard's "unlock protective stop". A client whose connection drops
leaves the arm ramping to a stop (on a real UR, that needs ur_rtde's
setWatchdog; hrc-cell's RTDE station always sets it). A malformed packet
closes only its connection, logged."""

import dataclasses
import logging
import socket
import struct
import threading
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from cell.robot import rtde_protocol as rtde
from cell.robot.kinematics import (
    NUM_JOINTS,
    VELOCITY_LIMITS,
    ArmKinematics,
    rotation_vector,
)
from cell.robot.ur3_station import (
    Ur3Station,
    make_control_plant,
    set_station_configuration,
    synchronized_ramp,
)

_log = logging.getLogger(__name__)

RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT = 30004, 29999, 30003
# The controller version the emulator reports: a CB3 with PolyScope 3.15.
CONTROLLER_VERSION = (3, 15, 7, 0)
# UR's largest joint acceleration [rad/s^2]: the station's own ramp, so
# that the emulator's speedj ramp (at the client's acceleration) passes.
MAX_ACCELERATION = 40.0
# ur_rtde's command ids (rtde.h) that the emulator carries out, and those
# its control script treats as real-time (processed every tick, "ready"
# at once).
MOVEJ, SPEEDJ, SERVOJ, SPEED_STOP, SERVO_STOP = 1, 9, 11, 15, 16
STOPJ, SET_WATCHDOG, WATCHDOG, STOP_SCRIPT = 34, 35, 99, 255
REALTIME_COMMANDS = (9, 10, 11, 24, 25, 26, 27, 38, 58, 66, 67, 68, 69,
                     70, 71, 6)
READY, DONE = 1, 2
# A moveJ has arrived when every joint is this close to its target [rad].
_ARRIVED = 1e-3


class SimulatedUr3:
    """The UR3 station stepped one servo period at a time, driven by a
    joint velocity command."""

    def __init__(self, robot_config, directives, q0):
        config = dataclasses.replace(robot_config,
                                     speedj_acceleration=MAX_ACCELERATION)
        self.period = config.time_step
        self.station = Ur3Station(config, directives, q0)
        self.simulator = Simulator(self.station)
        self.context = self.simulator.get_mutable_context()
        set_station_configuration(self.station, self.context, q0)
        self.station.GetInputPort("gripper_command").FixValue(
            self.context, [config.gripper_open_width])
        self._command = self.station.GetInputPort("qdot_command")
        self._command.FixValue(self.context, np.zeros(NUM_JOINTS))
        self._kinematics = ArmKinematics(make_control_plant(directives))
        self.simulator.Initialize()

    def step(self, qdot):
        """Advances one servo period at the joint velocity command qdot;
        returns the new measured state (dict)."""
        self._command.FixValue(self.context, qdot)
        self.simulator.AdvanceTo(self.context.get_time() + self.period)
        return self.state()

    def state(self):
        def output(name):
            return self.station.GetOutputPort(name).Eval(self.context)
        q, qd = output("q").copy(), output("qdot").copy()
        result = self._kinematics.evaluate(q)
        X = result.X_WT
        return {"time": self.context.get_time(), "q": q, "qd": qd,
                "target_q": output("desired_state")[:NUM_JOINTS].copy(),
                "target_qd": output("desired_state")[NUM_JOINTS:].copy(),
                "tcp_pose": np.concatenate([X.translation(),
                                            rotation_vector(
                                                X.rotation().matrix())]),
                "tcp_speed": result.tcp_jacobian @ qd,
                "limit_stops": float(output("limit_stops")[0])}


@dataclasses.dataclass
class Motion:
    """What the arm is doing: idle, speed (speedj), stop (to rest at a
    deceleration), move (moveJ to a target), servo (servoJ)."""

    kind: str = "idle"
    target: np.ndarray = None      # speed: qd; move and servo: q
    acceleration: float = 1.4
    speed: float = 1.05            # move: the leading axis's top speed
    servo_time: float = 0.008
    blocking: bool = False         # a moveJ the client waits for


class EmulatedController:
    """The controller: registers, ur_rtde's script protocol, the motion
    and the safety state, one tick per servo period (thread-safe)."""

    def __init__(self, robot, stop_acceleration):
        self.robot = robot
        self._stop_acceleration = stop_acceleration
        self.lock = threading.Lock()
        self.ticked = threading.Condition(self.lock)
        self.inputs = {}               # input field -> value
        self.input_times = {}          # input field -> monotonic time
        self.owners = {}               # input field -> session
        self.registers = {}            # output register -> value
        self.runtime_state = rtde.RUNTIME_STOPPED
        self.protective_stop = False
        self.ticks = 0
        self.started = time.monotonic()
        self._executing = False
        self._motion = Motion()
        self._velocity = np.zeros(NUM_JOINTS)
        self._watchdog = 0.0           # minimum input frequency [Hz]
        self._state = robot.state()
        self._stops_seen = self._state["limit_stops"]

    # --- called by the sessions (under the lock) ---

    def write_inputs(self, values):
        now = time.monotonic()
        for name, value in values.items():
            self.inputs[name] = value
            self.input_times[name] = now

    def start_script(self):
        """The control script arrived on the script port: it runs."""
        self.runtime_state = rtde.RUNTIME_PLAYING
        self.registers["output_int_register_0"] = READY
        self._executing = False
        self._watchdog = 0.0
        _log.info("ur-emulator: control script running")

    def stop_script(self, reason):
        """The program ends (stopScript, dashboard stop, an error): the
        arm ramps to a stop."""
        if self.runtime_state == rtde.RUNTIME_PLAYING:
            _log.info("ur-emulator: control script stopped (%s)", reason)
        self.runtime_state = rtde.RUNTIME_STOPPED
        self._stop()

    def client_gone(self, session):
        """A session closed: its inputs are free and cleared (the script
        sees no command); if it was the one commanding the arm, the arm
        ramps to a stop."""
        owned = [name for name, owner in self.owners.items()
                 if owner is session]
        for name in owned:
            del self.owners[name]
            self.inputs.pop(name, None)
        if "input_int_register_0" in owned and self._motion.kind != "idle":
            _log.warning("ur-emulator: the commanding RTDE client is gone; "
                         "stopping the arm")
            self._stop()

    def unlock_protective_stop(self):
        self.protective_stop = False
        self._stops_seen = self._state["limit_stops"]

    # --- the control loop ---

    def tick(self):
        """One servo period: the script's step, the motion, the arm."""
        with self.lock:
            self._script_step()
            self._watchdog_step()
            velocity = self._next_velocity(self._state)
        state = self.robot.step(velocity)
        with self.lock:
            self._velocity = velocity
            self._state = state
            if state["limit_stops"] > self._stops_seen and \
                    not self.protective_stop:
                self.protective_stop = True
                _log.warning("ur-emulator: a joint would pass its limit at "
                             "q = %s: protective stop",
                             np.round(state["q"], 3))
                self._stop()
            self._finish_move(state)
            self.ticks += 1
            self.ticked.notify_all()

    def _script_step(self):
        """What ur_rtde's control script does in one pass of its loop."""
        if self.runtime_state != rtde.RUNTIME_PLAYING:
            return
        cmd = int(self.inputs.get("input_int_register_0", 0))
        if cmd in REALTIME_COMMANDS:
            self._process(cmd)
            if self.runtime_state == rtde.RUNTIME_PLAYING:
                self.registers["output_int_register_0"] = READY
        elif cmd == 0:
            self._executing = False
            if not self._motion.blocking:
                self.registers["output_int_register_0"] = READY
        elif not self._executing:
            self._executing = True
            self._process(cmd)

    def _double(self, i):
        return float(self.inputs.get(f"input_double_register_{i}", 0.0))

    def _doubles(self, first):
        return np.array([self._double(first + i) for i in range(NUM_JOINTS)])

    def _process(self, cmd):
        """Carries out one command (the script's process_cmd)."""
        if self.protective_stop and cmd not in (STOP_SCRIPT,):
            return                   # ur_rtde sees the stop and gives up
        done = True
        if cmd == SPEEDJ:
            self._motion = Motion("speed", self._doubles(0),
                                  self._positive(self._double(6)))
        elif cmd == SERVOJ:
            self._motion = Motion("servo", self._doubles(0),
                                  MAX_ACCELERATION,
                                  servo_time=max(self._double(8),
                                                 self.robot.period))
        elif cmd == MOVEJ:
            asynchronous = int(self.inputs.get("input_int_register_1", 0))
            self._motion = Motion("move", self._doubles(0),
                                  self._positive(self._double(7)),
                                  speed=self._positive(self._double(6)),
                                  blocking=not asynchronous)
            done = asynchronous == 1
        elif cmd in (SPEED_STOP, SERVO_STOP, STOPJ):
            self._stop(self._positive(self._double(0)))
        elif cmd == SET_WATCHDOG:
            self._watchdog = max(self._double(0), 0.0)
        elif cmd == WATCHDOG:
            pass                     # the package itself kicks it
        elif cmd == STOP_SCRIPT:
            self.stop_script("stopScript")
            return
        else:
            _log.error("ur-emulator: command %d is not emulated; the "
                       "control script stops", cmd)
            self.stop_script(f"command {cmd} not emulated")
            return
        if done and cmd not in REALTIME_COMMANDS:
            self.registers["output_int_register_0"] = DONE

    def _positive(self, value):
        return value if value > 0 else self._stop_acceleration

    def _stop(self, deceleration=None):
        self._motion = Motion("stop", None,
                              deceleration or self._stop_acceleration)

    def _watchdog_step(self):
        """rtde_set_watchdog("input_int_register_0", f, "stop")."""
        if self._watchdog <= 0 or \
                self.runtime_state != rtde.RUNTIME_PLAYING:
            return
        last = self.input_times.get("input_int_register_0", self.started)
        if time.monotonic() - last > 1.0 / self._watchdog:
            _log.warning("ur-emulator: RTDE watchdog: no input for %.0f ms",
                         (time.monotonic() - last) * 1e3)
            self.stop_script("RTDE watchdog")

    def _next_velocity(self, state):
        """The joint velocity command of the next servo period."""
        motion, period = self._motion, self.robot.period
        if motion.kind == "speed":
            goal = motion.target
        elif motion.kind == "servo":
            goal = (motion.target - state["target_q"]) / motion.servo_time
        elif motion.kind == "move":
            # The synchronized trapezoid: the leading joint at the top
            # speed until it must brake at the acceleration.
            remaining = motion.target - state["target_q"]
            lead = float(np.max(np.abs(remaining)))
            speed = min(motion.speed, np.sqrt(2 * motion.acceleration *
                                              lead))
            goal = remaining / lead * speed if lead > _ARRIVED / 10 else \
                np.zeros(NUM_JOINTS)
        else:
            goal = np.zeros(NUM_JOINTS)
        goal = np.clip(np.nan_to_num(goal), -VELOCITY_LIMITS,
                       VELOCITY_LIMITS)
        # From the servo's own reference: after a protective stop it is
        # at rest, whatever was commanded.
        velocity = synchronized_ramp(state["target_qd"], goal,
                                     motion.acceleration * period)
        if motion.kind == "stop" and not np.any(velocity):
            self._motion = Motion()
        return velocity

    def _finish_move(self, state):
        """A moveJ ends at its target at rest: "done" for the client."""
        motion = self._motion
        if motion.kind != "move":
            return
        if np.max(np.abs(motion.target - state["target_q"])) < _ARRIVED \
                and not np.any(self._velocity):
            if motion.blocking:
                self.registers["output_int_register_0"] = DONE
            self._motion = Motion()

    def outputs(self):
        """The output fields' values now (under the lock)."""
        s = self._state
        playing = self.runtime_state == rtde.RUNTIME_PLAYING
        safety = rtde.SAFETY_MODE_PROTECTIVE_STOP if self.protective_stop \
            else rtde.SAFETY_MODE_NORMAL
        values = {
            "timestamp": s["time"], "actual_q": s["q"], "actual_qd": s["qd"],
            "target_q": s["target_q"], "target_qd": self._velocity,
            "actual_TCP_pose": s["tcp_pose"], "target_TCP_pose":
            s["tcp_pose"], "actual_TCP_speed": s["tcp_speed"],
            "target_TCP_speed": s["tcp_speed"],
            "robot_mode": rtde.ROBOT_MODE_RUNNING, "safety_mode": safety,
            "joint_mode": (rtde.JOINT_MODE_RUNNING,) * NUM_JOINTS,
            "runtime_state": self.runtime_state,
            "robot_status_bits": rtde.ROBOT_STATUS_POWER_ON |
            (rtde.ROBOT_STATUS_PROGRAM_RUNNING if playing else 0),
            "safety_status_bits": rtde.SAFETY_STATUS_PROTECTIVE_STOPPED
            if self.protective_stop else rtde.SAFETY_STATUS_NORMAL,
            "speed_scaling": 1.0, "target_speed_fraction": 1.0,
            "joint_temperatures": (25.0,) * NUM_JOINTS,
            "actual_main_voltage": 48.0, "actual_robot_voltage": 48.0,
            "actual_joint_voltage": (48.0,) * NUM_JOINTS,
        }
        values.update(self.inputs)
        values.update(self.registers)
        return values


def _value(kind, value):
    """A field's value (or the type's zero when None) as struct wants."""
    if value is None:
        if kind.startswith("VECTOR"):
            return (0,) * int(rtde.TYPE_CODES[kind][:-1])
        return False if kind == "BOOL" else 0
    if kind.startswith("VECTOR"):
        return tuple(float(v) if kind.endswith("D") else int(v)
                     for v in value)
    if kind == "DOUBLE":
        return float(value)
    return bool(value) if kind == "BOOL" else int(value)


class RtdeSession:
    """One RTDE client connection (a thread), and the thread that streams
    its output recipe at its frequency, newest state first."""

    def __init__(self, connection, controller, period):
        self._socket = connection
        self._controller = controller
        self._period = period
        self._output = None             # (names, types, struct, every)
        self._inputs = {}               # recipe id -> (names, types, struct)
        self._streaming = False
        self._closed = threading.Event()
        self._send_lock = threading.Lock()

    def serve(self):
        try:
            while True:
                packet = rtde.read_packet(self._socket)
                if packet is None:
                    break
                self._handle(*packet)
        except (rtde.ProtocolError, struct.error, OSError) as e:
            _log.warning("ur-emulator: RTDE client dropped: %s", e)
        finally:
            self._closed.set()
            with self._controller.lock:
                self._controller.client_gone(self)
            self._socket.close()

    def alive(self):
        """Whether the client is still connected (a client that just
        closed may not have been noticed by serve() yet)."""
        if self._closed.is_set():
            return False
        try:
            return self._socket.recv(
                1, socket.MSG_PEEK | socket.MSG_DONTWAIT) != b""
        except BlockingIOError:
            return True
        except OSError:
            return False

    def _send(self, package_type, payload=b""):
        with self._send_lock:
            self._socket.sendall(rtde.pack(package_type, payload))

    def _handle(self, package_type, payload):
        if package_type == rtde.REQUEST_PROTOCOL_VERSION:
            if len(payload) != 2:
                raise rtde.ProtocolError("bad protocol version request")
            (version,) = struct.unpack(">H", payload)
            self._send(package_type, struct.pack(
                ">B", version == rtde.PROTOCOL_VERSION))
        elif package_type == rtde.GET_URCONTROL_VERSION:
            self._send(package_type, struct.pack(">IIII",
                                                 *CONTROLLER_VERSION))
        elif package_type == rtde.CONTROL_PACKAGE_SETUP_OUTPUTS:
            self._setup_outputs(payload)
        elif package_type == rtde.CONTROL_PACKAGE_SETUP_INPUTS:
            self._setup_inputs(payload)
        elif package_type == rtde.CONTROL_PACKAGE_START:
            self._streaming = self._output is not None
            self._send(package_type, struct.pack(">B", self._streaming))
            if self._streaming:
                threading.Thread(target=self._stream, daemon=True).start()
        elif package_type == rtde.CONTROL_PACKAGE_PAUSE:
            self._streaming = False
            self._send(package_type, struct.pack(">B", 1))
        elif package_type == rtde.DATA_PACKAGE:
            self._data(payload)
        # TEXT_MESSAGE from a client: nothing to do.

    def _setup_outputs(self, payload):
        if len(payload) < 9:
            raise rtde.ProtocolError("output setup without a frequency")
        (frequency,) = struct.unpack(">d", payload[:8])
        names = rtde.parse_names(payload[8:])
        types = [rtde.OUTPUT_TYPES.get(n, rtde.NOT_FOUND) for n in names]
        if rtde.NOT_FOUND in types:
            _log.warning("ur-emulator: unknown output fields %s",
                         [n for n, t in zip(names, types)
                          if t == rtde.NOT_FOUND])
            self._output = None
        else:
            ticks = max(1, round(1.0 / (self._period * max(frequency,
                                                           1e-3))))
            self._output = (names, types, rtde.field_struct(types), ticks)
        self._send(rtde.CONTROL_PACKAGE_SETUP_OUTPUTS,
                   struct.pack(">B", 1) + ",".join(types).encode())

    def _setup_inputs(self, payload):
        names = rtde.parse_names(payload)
        controller = self._controller
        with controller.lock:
            types = []
            for name in names:
                owner = controller.owners.get(name)
                if name not in rtde.INPUT_TYPES:
                    types.append(rtde.NOT_FOUND)
                elif owner is not None and owner is not self and \
                        owner.alive():
                    types.append(rtde.IN_USE)
                else:
                    types.append(rtde.INPUT_TYPES[name])
            usable = all(t in rtde.TYPE_CODES for t in types)
            recipe = len(self._inputs) + 1 if usable else 0
            if usable:
                for name in names:
                    controller.owners[name] = self
                self._inputs[recipe] = (names, types,
                                        rtde.field_struct(types))
        self._send(rtde.CONTROL_PACKAGE_SETUP_INPUTS,
                   struct.pack(">B", recipe) + ",".join(types).encode())

    def _data(self, payload):
        if not payload:
            raise rtde.ProtocolError("empty data package")
        recipe = self._inputs.get(payload[0])
        if recipe is None:
            raise rtde.ProtocolError(f"data package for recipe {payload[0]}"
                                     " that was not set up")
        names, types, layout = recipe
        if len(payload) - 1 != layout.size:
            raise rtde.ProtocolError(
                f"data package of {len(payload) - 1} bytes for a recipe of "
                f"{layout.size}")
        values = rtde.unflatten(types, layout.unpack(payload[1:]))
        with self._controller.lock:
            self._controller.write_inputs(dict(zip(names, values)))

    def _stream(self):
        names, types, layout, every = self._output
        controller, last = self._controller, -1
        try:
            while self._streaming and not self._closed.is_set():
                with controller.lock:
                    controller.ticked.wait_for(
                        lambda: controller.ticks >= last + every or
                        self._closed.is_set(), timeout=1.0)
                    if self._closed.is_set():
                        return
                    last = controller.ticks
                    values = controller.outputs()
                row = [_value(t, values.get(n)) for n, t in zip(names, types)]
                self._send(rtde.DATA_PACKAGE, struct.pack(">B", 1) +
                           layout.pack(*rtde.flatten(types, row)))
        except OSError:
            self._closed.set()


class DashboardSession:
    """The dashboard server's line protocol (the commands ur_rtde and a
    lab's scripts send; others answer as a UR does)."""

    def __init__(self, connection, controller):
        self._socket = connection
        self._controller = controller

    def serve(self):
        stream = self._socket.makefile("rwb", buffering=0)
        try:
            stream.write(b"Connected: Universal Robots Dashboard Server\n")
            for line in stream:
                command = line.decode("ascii", "replace").strip()
                reply, close = self._answer(command)
                stream.write(reply.encode() + b"\n")
                if close:
                    break
        except OSError:
            pass
        finally:
            self._socket.close()

    def _answer(self, command):
        controller = self._controller
        with controller.lock:
            playing = controller.runtime_state == rtde.RUNTIME_PLAYING
            if command == "quit":
                return "Disconnected", True
            if command == "stop":
                controller.stop_script("dashboard stop")
                return "Stopped", False
            if command == "unlock protective stop":
                controller.unlock_protective_stop()
                return "Protective stop releasing", False
            answers = {
                "PolyscopeVersion": "URSoftware 3.15.7.106331 (hrc-cell "
                                    "ur-emulator)",
                "get serial number": "20180000000",
                "is in remote control": "true",
                "robotmode": "Robotmode: RUNNING",
                "safetymode": "Safetymode: " + (
                    "PROTECTIVE_STOP" if controller.protective_stop
                    else "NORMAL"),
                "safetystatus": "Safetystatus: " + (
                    "PROTECTIVE_STOP" if controller.protective_stop
                    else "NORMAL"),
                "running": f"Program running: {str(playing).lower()}",
                "programState": ("PLAYING" if playing else "STOPPED") +
                                " rtde_control",
                "close popup": "closing popup",
                "close safety popup": "closing safety popup",
            }
        return answers.get(command,
                           f"could not understand: '{command}'"), False


class ScriptSession:
    """The script port: a URScript program (ur_rtde's control script) or a
    one-line command."""

    def __init__(self, connection, controller):
        self._socket = connection
        self._controller = controller

    def serve(self):
        text = ""
        try:
            while True:
                chunk = self._socket.recv(65536)
                if not chunk:
                    break
                text += chunk.decode("utf-8", "replace")
                text = self._run(text)
        except OSError:
            pass
        finally:
            self._socket.close()

    def _run(self, text):
        """Runs what is complete in `text`; returns the rest."""
        stripped = text.lstrip()
        if stripped.startswith("def "):
            if not stripped.rstrip().endswith("\nend"):
                return text                  # the program is still coming
            name = stripped[4:stripped.find("(")]
            with self._controller.lock:
                if name == "rtde_control":
                    self._controller.start_script()
                else:
                    _log.warning("ur-emulator: program %r not emulated "
                                 "(only ur_rtde's rtde_control)", name)
            return ""
        if "\n" not in text:
            return text
        line, rest = text.split("\n", 1)
        with self._controller.lock:
            if line.strip().startswith(("stopj", "stopl", "halt")):
                self._controller.stop_script(line.strip())
            elif line.strip():
                _log.warning("ur-emulator: script line %r not emulated",
                             line.strip())
        return self._run(rest)


class UrEmulator:
    """The emulator: the controller's tick loop and the three servers, on
    `host` (a loopback address for tests)."""

    def __init__(self, robot_config, directives, q0, host="127.0.0.1"):
        self.robot = SimulatedUr3(robot_config, directives, q0)
        self.controller = EmulatedController(
            self.robot, robot_config.speedj_acceleration)
        self.host = host
        self._stop = threading.Event()
        self._servers = []

    def start(self):
        """Binds the three ports (raises OSError when one is taken) and
        starts the loop and the servers."""
        sessions = ((RTDE_PORT, lambda c: RtdeSession(
            c, self.controller, self.robot.period)),
            (DASHBOARD_PORT, lambda c: DashboardSession(c, self.controller)),
            (SCRIPT_PORT, lambda c: ScriptSession(c, self.controller)))
        for port, session in sessions:
            server = socket.create_server((self.host, port),
                                          reuse_port=False)
            server.settimeout(0.2)
            self._servers.append(server)
            threading.Thread(target=self._accept, args=(server, session),
                             daemon=True).start()
        threading.Thread(target=self._loop, daemon=True).start()

    def _accept(self, server, session):
        while not self._stop.is_set():
            try:
                connection, _ = server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            connection.settimeout(None)
            connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            threading.Thread(target=session(connection).serve,
                             daemon=True).start()

    def _loop(self):
        """The controller's ticks on a deadline (no drift)."""
        period = self.robot.period
        start, k = time.monotonic(), 0
        while not self._stop.is_set():
            k += 1
            self.controller.tick()
            delay = start + k * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -10 * period:
                start, k = time.monotonic(), 0     # fell behind: resync

    def stop(self):
        self._stop.set()
        for server in self._servers:
            server.close()
