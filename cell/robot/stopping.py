"""The UR3's stopping behaviour: measured in the simulated station (a speedj
command held, then zero: the ramp down at the speedj acceleration) and the
model of it that the SSM layer uses for T_s and S_s."""

import numpy as np
from pydrake.systems.analysis import Simulator

from cell.robot.kinematics import STANDSTILL_SPEED, ArmKinematics
from cell.robot.ur3_station import (
    Ur3Station,
    make_control_plant,
    set_station_configuration,
)

# Directions of the measured stops: the base alone, the shoulder alone,
# the elbow alone, and all joints together (joint speeds relative to the
# leading one).
STOP_DIRECTIONS = {
    "base": [1.0, 0, 0, 0, 0, 0],
    "shoulder": [0, 1.0, 0, 0, 0, 0],
    "elbow": [0, 0, 1.0, 0, 0, 0],
    "all joints": [1.0, -0.6, 0.8, -0.5, 0.4, 0.3],
}


def model_stop(safety, acceleration, qdot, tcp_speed):
    """(T_s [s], S_s [m]) of the model: the leading joint's speed ramps to
    zero at `acceleration` after safety.stop_delay; a point moving at
    tcp_speed covers tcp_speed (stop_delay + ramp / 2)."""
    ramp = float(np.max(np.abs(qdot))) / acceleration
    return (safety.stop_delay + ramp,
            tcp_speed * (safety.stop_delay + ramp / 2))


def measure_stop(station, kinematics, q0, qdot, standstill_speed,
                 cruise=0.6, limit=3.0):
    """Commands qdot for `cruise` seconds from rest at q0, then zero, and
    measures the stop: (TCP speed when the stop is commanded [m/s], time
    to standstill [s], TCP distance travelled after the command [m])."""
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    set_station_configuration(station, context, q0)
    command = station.GetInputPort("qdot_command")
    station.GetInputPort("gripper_command").FixValue(context, [0.085])
    command.FixValue(context, np.asarray(qdot, dtype=float))
    simulator.AdvanceTo(cruise)
    station_state = station.GetOutputPort("state")
    x = station_state.Eval(context)
    start = kinematics.tcp_pose(x[:6]).translation()
    speed = float(np.linalg.norm(
        kinematics.evaluate(x[:6]).tcp_jacobian[:3] @ x[6:]))
    command.FixValue(context, np.zeros(6))
    step = station.plant.time_step()
    t = cruise
    while t < cruise + limit:
        t += step
        simulator.AdvanceTo(t)
        x = station_state.Eval(context)
        if np.max(np.abs(x[6:])) < standstill_speed:
            break
    end = kinematics.tcp_pose(x[:6]).translation()
    return speed, t - cruise, float(np.linalg.norm(end - start))


def stopping_table(scenario, q0, lead_speeds=(0.1, 0.2, 0.4, 0.8)):
    """The measured and modelled stops of the scenario's robot from q0:
    one row per direction and leading joint speed [rad/s]."""
    directives = scenario.resolve(scenario.model_directives)
    station = Ur3Station(scenario.robot, directives, q0)
    kinematics = ArmKinematics(make_control_plant(directives))
    acceleration = scenario.robot.speedj_acceleration
    rows = []
    for name, direction in STOP_DIRECTIONS.items():
        for lead in lead_speeds:
            qdot = lead * np.array(direction)
            speed, time, distance = measure_stop(
                station, kinematics, q0, qdot, STANDSTILL_SPEED)
            model_time, model_distance = model_stop(
                scenario.safety, acceleration, qdot, speed)
            rows.append(dict(direction=name, lead_speed=lead,
                             tcp_speed=speed, stop_time=time,
                             model_stop_time=model_time,
                             stop_distance=distance,
                             model_stop_distance=model_distance))
    return rows


def format_stopping_table(rows):
    lines = [f"{'direction':11s} {'joint':>7s} {'TCP':>7s} {'T_s sim':>8s} "
             f"{'model':>7s} {'S_s sim':>8s} {'model':>7s}",
             f"{'':11s} {'[rad/s]':>7s} {'[m/s]':>7s} {'[ms]':>8s} "
             f"{'[ms]':>7s} {'[mm]':>8s} {'[mm]':>7s}"]
    for r in rows:
        lines.append(
            f"{r['direction']:11s} {r['lead_speed']:7.2f} "
            f"{r['tcp_speed']:7.3f} {r['stop_time'] * 1e3:8.1f} "
            f"{r['model_stop_time'] * 1e3:7.1f} "
            f"{r['stop_distance'] * 1e3:8.1f} "
            f"{r['model_stop_distance'] * 1e3:7.1f}")
    return "\n".join(lines)
