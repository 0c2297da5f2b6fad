"""The UR3's stopping behaviour: measured in the simulated station (a speedj
command held, then zero: the ramp down at the speedj acceleration) and the
model of it that the SSM layer uses for T_s and S_s."""

import typing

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
# The leading joint's speeds of the table [rad/s], and of a sweep (every
# 0.01 rad/s: the PD servo's lag and return after a stop depend on where
# the ramp's last step falls, so a few speeds can miss the worst).
LEAD_SPEEDS = (0.1, 0.2, 0.4, 0.8)
SWEEP_SPEEDS = tuple(round(0.01 * k, 2) for k in range(1, 101))


def model_stop(safety, acceleration, qdot, tcp_speed):
    """(T_s [s], S_s [m]) of the model: the leading joint's speed ramps to
    zero at `acceleration` after safety.stop_delay; a point moving at
    tcp_speed covers tcp_speed (stop_delay + ramp / 2)."""
    ramp = float(np.max(np.abs(qdot))) / acceleration
    return (safety.stop_delay + ramp,
            tcp_speed * (safety.stop_delay + ramp / 2))


class MeasuredStop(typing.NamedTuple):
    """One simulated stop (measure_stop)."""

    tcp_speed: float         # when the stop is commanded [m/s]
    stop_time: float         # until the TCP is farthest on [s]
    stop_distance: float     # the TCP's farthest from where it was [m]
    standstill_time: float   # until every joint is below standstill [s]
    rebound_speed: float     # the fastest joint speed back, after [rad/s]
    rebound_distance: float  # how far the TCP comes back [m]


def measure_stop(station, kinematics, q0, qdot, standstill_speed,
                 cruise=0.6, limit=3.0):
    """Commands qdot for `cruise` seconds from rest at q0, then zero, and
    measures the stop (MeasuredStop). The simulated joints' PD servo
    overshoots the ramp's end and comes back: the stop is where the TCP
    is farthest from where the stop was commanded (the motion on ends
    there), and what follows, up to standstill (every joint below
    standstill_speed), is measured apart as the return."""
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
    # (time after the command, TCP distance from start, fastest joint).
    trace = []
    t = cruise
    while t < cruise + limit:
        t += step
        simulator.AdvanceTo(t)
        x = station_state.Eval(context)
        trace.append((t - cruise, float(np.linalg.norm(
            kinematics.tcp_pose(x[:6]).translation() - start)),
            float(np.max(np.abs(x[6:])))))
        if trace[-1][2] < standstill_speed:
            break
    times, travel, fastest = np.array(trace).T
    end = int(np.argmax(travel))
    after = slice(end + 1, None)
    return MeasuredStop(
        speed, float(times[end]), float(travel[end]), float(times[-1]),
        float(np.max(fastest[after], initial=0.0)),
        float(travel[end] - np.min(travel[after], initial=travel[end])))


def stopping_table(scenario, q0, lead_speeds=LEAD_SPEEDS):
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
            stop = measure_stop(station, kinematics, q0, qdot,
                                STANDSTILL_SPEED)
            model_time, model_distance = model_stop(
                scenario.safety, acceleration, qdot, stop.tcp_speed)
            rows.append(dict(direction=name, lead_speed=float(lead),
                             **stop._asdict(),
                             model_stop_time=model_time,
                             model_stop_distance=model_distance))
    return rows


def least_margins(rows):
    """The rows where the model's T_s and S_s exceed the measured stop the
    least, and the one with the fastest return: (row, row, row)."""
    return (min(rows, key=lambda r: r["model_stop_time"] - r["stop_time"]),
            min(rows, key=lambda r: r["model_stop_distance"] -
                r["stop_distance"]),
            max(rows, key=lambda r: r["rebound_speed"]))


def format_stopping_table(rows):
    """The table, then where the model's margins are least."""
    lines = [f"{'direction':11s} {'joint':>7s} {'TCP':>7s} {'T_s sim':>8s} "
             f"{'model':>7s} {'S_s sim':>8s} {'model':>7s} {'back':>7s} "
             f"{'still':>6s}",
             f"{'':11s} {'[rad/s]':>7s} {'[m/s]':>7s} {'[ms]':>8s} "
             f"{'[ms]':>7s} {'[mm]':>8s} {'[mm]':>7s} {'[rad/s]':>7s} "
             f"{'[ms]':>6s}"]
    for r in rows:
        lines.append(
            f"{r['direction']:11s} {r['lead_speed']:7.2f} "
            f"{r['tcp_speed']:7.3f} {r['stop_time'] * 1e3:8.1f} "
            f"{r['model_stop_time'] * 1e3:7.1f} "
            f"{r['stop_distance'] * 1e3:8.1f} "
            f"{r['model_stop_distance'] * 1e3:7.1f} "
            f"{r['rebound_speed']:7.3f} {r['standstill_time'] * 1e3:6.0f}")
    time, distance, rebound = least_margins(rows)

    def where(row):
        return f"{row['direction']} at {row['lead_speed']:.2f} rad/s"
    time_margin = time["model_stop_time"] - time["stop_time"]
    distance_margin = distance["model_stop_distance"] - \
        distance["stop_distance"]
    lines.append(
        f"least margins: T_s {time_margin * 1e3:+.1f} ms ({where(time)}), "
        f"S_s {distance_margin * 1e3:+.1f} mm ({where(distance)}); the "
        f"fastest return {rebound['rebound_speed']:.3f} rad/s, "
        f"{rebound['rebound_distance'] * 1e3:.2f} mm back "
        f"({where(rebound)})")
    return "\n".join(lines)
