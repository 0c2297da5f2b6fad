"""The emulated UR controller: the command registers ur_rtde's control
script reads and answers, the watchdog, protective stops and the
script's state."""

import logging
import threading
import time

import numpy as np

from cell.robot import rtde_protocol as rtde
from cell.robot.kinematics import (
    NUM_JOINTS,
    VELOCITY_LIMITS,
)
from cell.robot.speedj import synchronized_ramp
from cell.robot.ur_emulator.arm import (
    ARRIVED,
    MAX_ACCELERATION,
    Motion,
)

_log = logging.getLogger(__name__)

# The controller version the emulator reports: a CB3 with PolyScope 3.15.
CONTROLLER_VERSION = (3, 15, 7, 0)
# ur_rtde's command ids (rtde.h) that the emulator carries out, and those
# its control script treats as real-time (processed every tick, "ready"
# at once).
MOVEJ, SPEEDJ, SERVOJ, SPEED_STOP, SERVO_STOP = 1, 9, 11, 15, 16
STOPJ, SET_WATCHDOG, WATCHDOG, STOP_SCRIPT = 34, 35, 99, 255
REALTIME_COMMANDS = (9, 10, 11, 24, 25, 26, 27, 38, 58, 66, 67, 68, 69,
                     70, 71, 6)
READY, DONE = 1, 2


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
            goal = remaining / lead * speed if lead > ARRIVED / 10 else \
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
        if np.max(np.abs(motion.target - state["target_q"])) < ARRIVED \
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
