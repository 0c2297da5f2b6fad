"""The simulated UR3's stop, measured, and the SSM layer's model of it."""

import dataclasses
import unittest

import numpy as np

from cell.assembly.diagram import build_cell
from cell.assembly.scenario import Scenario
from cell.robot.kinematics import STANDSTILL_SPEED, ArmKinematics
from cell.robot.models import DEFAULT_DIRECTIVES
from cell.robot.stopping import least_margins, measure_stop, model_stop
from cell.robot.ur3_station import Ur3Station, make_control_plant


def station_at(acceleration):
    """(scenario, station, kinematics, home) with the speedj ramp at
    `acceleration` [rad/s^2]."""
    scenario = Scenario()
    scenario.robot = dataclasses.replace(scenario.robot,
                                         speedj_acceleration=acceleration)
    q0 = build_cell(scenario).q_home
    station = Ur3Station(scenario.robot, DEFAULT_DIRECTIVES, q0)
    return (scenario, station,
            ArmKinematics(make_control_plant(DEFAULT_DIRECTIVES)), q0)


class TestStoppingModel(unittest.TestCase):
    def test_model_bounds_the_simulated_stop(self):
        scenario, station, kinematics, q0 = station_at(3.0)
        for qdot in ([0.3, 0, 0, 0, 0, 0], [0, -0.6, 0.5, 0.2, 0, 0]):
            stop = measure_stop(station, kinematics, q0, qdot,
                                STANDSTILL_SPEED)
            model_time, model_distance = model_stop(
                scenario.safety, scenario.robot.speedj_acceleration, qdot,
                stop.tcp_speed)
            print(f"\n  stop from {qdot}: {stop.stop_time * 1e3:.0f} ms / "
                  f"{stop.stop_distance * 1e3:.1f} mm, model "
                  f"{model_time * 1e3:.0f} ms / {model_distance * 1e3:.1f} "
                  f"mm")
            self.assertGreater(stop.tcp_speed, 0.05)
            self.assertGreaterEqual(model_time, stop.stop_time)
            self.assertLess(model_time - stop.stop_time, 0.03)
            self.assertGreaterEqual(model_distance, stop.stop_distance)
            self.assertLess(model_distance, 1.25 * stop.stop_distance)

    def test_the_return_after_a_stop_is_measured_apart(self):
        # At 6 rad/s^2 from 0.55 rad/s the shoulder's PD servo overshoots
        # the ramp's end and comes back, faster than standstill, for tens
        # of milliseconds. The stop is where the joint's angle is
        # farthest (its own extremum, read from the plant's trace here),
        # within the model; the return is short and slow.
        scenario, station, kinematics, q0 = station_at(6.0)
        qdot = [0, 0.55, 0, 0, 0, 0]
        stop = measure_stop(station, kinematics, q0, qdot, STANDSTILL_SPEED)
        trace = shoulder_trace(station, q0, qdot)
        times, angles = trace[:, 0], trace[:, 1]
        farthest = times[np.argmax(angles)]
        self.assertLessEqual(abs(stop.stop_time - farthest),
                             1.5 * station.plant.time_step())
        self.assertGreater(stop.standstill_time, stop.stop_time + 0.04)
        self.assertGreater(stop.rebound_speed, STANDSTILL_SPEED)
        self.assertLess(stop.rebound_speed, 0.05)
        self.assertGreater(stop.rebound_distance, 0.0)
        self.assertLess(stop.rebound_distance, 1e-3)
        model_time, model_distance = model_stop(
            scenario.safety, 6.0, qdot, stop.tcp_speed)
        self.assertGreaterEqual(model_time, stop.stop_time)
        self.assertGreaterEqual(model_distance, stop.stop_distance)

    def test_least_margins_name_the_tightest_rows(self):
        def row(name, time, model_time, distance, model_distance, back):
            return dict(direction=name, stop_time=time,
                        model_stop_time=model_time, stop_distance=distance,
                        model_stop_distance=model_distance,
                        rebound_speed=back)
        rows = [row("a", 0.10, 0.12, 0.010, 0.011, 0.0),
                row("b", 0.10, 0.09, 0.010, 0.015, 0.02),
                row("c", 0.05, 0.09, 0.010, 0.010, 0.01)]
        time, distance, rebound = least_margins(rows)
        self.assertEqual((time["direction"], distance["direction"],
                          rebound["direction"]), ("b", "c", "b"))


def shoulder_trace(station, q0, qdot, cruise=0.6, seconds=0.3):
    """(time after the stop command [s], shoulder angle) at each servo
    step of the same stop as measure_stop's."""
    from pydrake.systems.analysis import Simulator

    from cell.robot.ur3_station import set_station_configuration
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    set_station_configuration(station, context, q0)
    station.GetInputPort("gripper_command").FixValue(context, [0.085])
    command = station.GetInputPort("qdot_command")
    command.FixValue(context, np.asarray(qdot, dtype=float))
    simulator.AdvanceTo(cruise)
    command.FixValue(context, np.zeros(6))
    rows, step = [], station.plant.time_step()
    for k in range(1, int(round(seconds / step)) + 1):
        simulator.AdvanceTo(cruise + k * step)
        rows.append((k * step, station.GetOutputPort("q").Eval(context)[1]))
    return np.array(rows)


if __name__ == "__main__":
    unittest.main()
