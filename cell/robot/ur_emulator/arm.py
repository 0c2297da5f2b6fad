"""The emulator's arm: the cell's simulated UR3 station stepped one servo
period at a time, and the motions (speedj ramps, moveJ trapezoids,
servoJ tracking) it carries out."""

import dataclasses
import logging

import numpy as np
from pydrake.systems.analysis import Simulator

from cell.robot.kinematics import (
    NUM_JOINTS,
    ArmKinematics,
    rotation_vector,
)
from cell.robot.ur3_station import (
    Ur3Station,
    make_control_plant,
    set_station_configuration,
)

_log = logging.getLogger(__name__)

# UR's largest joint acceleration [rad/s^2]: the station's own ramp, so
# that the emulator's speedj ramp (at the client's acceleration) passes.
MAX_ACCELERATION = 40.0
# A moveJ has arrived when every joint is this close to its target [rad].
ARRIVED = 1e-3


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
