"""A test rig: the operator, both Kinects and the fusion of a scenario,
with the robot frozen at one configuration (its capsules fixed), stepped
from sample instant to sample instant so that each frame can be compared
with the truth at the instant its sensor sampled it."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource

from cell.assembly.scenario import load_scenario
from cell.core.skeleton import UPPER_BODY_INDICES, Capsules
from cell.human.operator import OperatorModel
from cell.perception.fusion import SkeletonFusion
from cell.perception.wiring import (
    add_kinect_pair,
    perception_schedule,
    sensor_latencies,
)
from cell.robot.kinematics import ArmKinematics, solve_tcp_ik
from cell.robot.models import DEFAULT_DIRECTIVES, station_layout
from cell.robot.ur3_station import (
    RobotConfig,
    Ur3Station,
    make_control_plant,
    set_station_configuration,
)
from cell.task.sequencer import tool_down

SCENARIO = "diagrams/responsive.yaml"


def robot_capsules_at(tcp_position):
    """The robot's capsules with the TCP (tool down) at a position."""
    control_plant = make_control_plant(DEFAULT_DIRECTIVES)
    q = solve_tcp_ik(ArmKinematics(control_plant),
                     RigidTransform(tool_down(), tcp_position))
    station = Ur3Station(RobotConfig(), DEFAULT_DIRECTIVES, q)
    context = station.CreateDefaultContext()
    set_station_configuration(station, context, q)
    return station.GetOutputPort("robot_geometry").Eval(context)


class PerceptionRig:
    """Operator -> master, slave -> fusion, with a frozen robot."""

    def __init__(self, scenario=None, robot=None, collaboration="responsive"):
        scenario = scenario or load_scenario(SCENARIO)
        self.scenario = scenario
        layout = station_layout(make_control_plant(DEFAULT_DIRECTIVES))
        builder = DiagramBuilder()
        self.operator = builder.AddSystem(OperatorModel(
            scenario.operator, layout, collaboration, scenario.seed))
        self.clock, self.fusion_delay = perception_schedule(
            scenario.kinects, scenario.fusion, scenario.seed)
        robot = builder.AddSystem(ConstantValueSource(AbstractValue.Make(
            robot if robot is not None else Capsules.none())))
        self.kinects = add_kinect_pair(
            builder, scenario.kinects, seed=scenario.seed,
            operator=self.operator, robot_geometry=robot.get_output_port(),
            clock=self.clock)
        self.fusion = builder.AddSystem(SkeletonFusion(
            scenario.fusion, [k.X_WC for k in self.kinects],
            offset=self.clock.phase + self.fusion_delay,
            period=self.clock.period,
            latencies=sensor_latencies(scenario.kinects)))
        for i, kinect in enumerate(self.kinects):
            builder.Connect(kinect.GetOutputPort("body_frame"),
                            self.fusion.get_input_port(i))
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self._sub = {s: s.GetMyContextFromRoot(self.context)
                     for s in [self.operator, self.fusion, *self.kinects]}
        self.operator.GetInputPort("robot_in_zone").FixValue(
            self._sub[self.operator], [0.0])
        self._times, self._truth = [], []

    def run(self, duration, on_frame=None):
        """Steps through every sample instant of both sensors, recording
        the truth each samples there, and calls on_frame(rig, time) just
        after each fusion step (the master's ticks plus the fusion's
        delay)."""
        instants = {}
        for kinect in self.kinects:
            clock = kinect.clock
            for k in range(clock.frame_number(duration) + 1):
                instants[round(clock.phase + k * clock.period, 9)] = False
        clock = self.clock
        for k in range(clock.frame_number(duration - self.fusion_delay)):
            instants[round(clock.phase + k * clock.period +
                           self.fusion_delay + 1e-4, 9)] = True
        for t in sorted(instants):
            self.simulator.AdvanceTo(t)
            if instants[t]:
                if on_frame:
                    on_frame(self, t)
            else:
                self._times.append(t)
                self._truth.append(self.operator.GetOutputPort(
                    "skeleton").Eval(self._sub[self.operator]).positions)

    def frame(self, i):
        return self.kinects[i].GetOutputPort("body_frame").Eval(
            self._sub[self.kinects[i]])

    def fused(self):
        return self.fusion.GetOutputPort("fused").Eval(self._sub[self.fusion])

    def truth_at(self, time):
        """The 25 true joints at `time`, interpolated between the recorded
        sample instants."""
        times = np.array(self._times)
        k = int(np.clip(np.searchsorted(times, time), 1, len(times) - 1))
        s = float(np.clip((time - times[k - 1]) / (times[k] - times[k - 1]),
                          0.0, 1.0))
        return (1 - s) * self._truth[k - 1] + s * self._truth[k]

    def upper_truth_at(self, time):
        return self.truth_at(time)[UPPER_BODY_INDICES]

    def sampled_at(self, i, frame):
        """The instant sensor i really sampled a frame (its stamp carries
        the PC's timestamp error)."""
        clock = self.kinects[i].clock
        return clock.tick(frame.sample_time + clock.period / 2)

    def world(self, i, frame):
        """A frame's 25 joints mapped into W with the true pose."""
        return self.kinects[i].X_WC.multiply(frame.positions.T).T


def exact_tick_scenario(**kinect_changes):
    """The paper's scenario with the slave triggered without delay, so that
    both sensors sample on the same 30 Hz ticks from t = 0, with exact
    timestamps."""
    scenario = load_scenario(SCENARIO)
    for kinect in scenario.kinects:
        kinect.trigger_delay = 0.0
        kinect.phase = 0.0
        kinect.clock_drift_ppm = 0.0
        kinect.stamp_jitter = 0.0
        for key, value in kinect_changes.items():
            setattr(kinect, key, value)
    scenario.kinects[1].sync = "triggered"
    return scenario

