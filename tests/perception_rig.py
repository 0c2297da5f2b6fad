"""A test rig: the operator, both Kinects and the fusion of a scenario,
with the robot frozen at one configuration (its capsules fixed), stepped
frame by frame so that each frame can be compared with the truth at its
sample time."""

from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from cell.core.skeleton import UPPER_BODY_INDICES, Capsules
from cell.human.operator import OperatorModel
from cell.perception.fusion import SkeletonFusion
from cell.perception.kinect import KINECT_PERIOD, KinectSensor
from cell.robot.kinematics import ArmKinematics, solve_tcp_ik
from cell.robot.models import DEFAULT_DIRECTIVES, station_layout
from cell.robot.ur3_station import (
    RobotConfig,
    make_control_plant,
    make_ur3_station,
    set_station_configuration,
)
from cell.runs.scenario import load_scenario
from cell.task.sequencer import tool_down

SCENARIO = "diagrams/responsive.yaml"


def robot_capsules_at(tcp_position):
    """The robot's capsules with the TCP (tool down) at a position."""
    control_plant = make_control_plant(DEFAULT_DIRECTIVES)
    q = solve_tcp_ik(ArmKinematics(control_plant),
                     RigidTransform(tool_down(), tcp_position))
    station = make_ur3_station(RobotConfig(), DEFAULT_DIRECTIVES, q)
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
        self.kinects = [builder.AddSystem(KinectSensor(
            config, i, scenario.seed, master=(i == 0)))
            for i, config in enumerate(scenario.kinects)]
        self.fusion = builder.AddSystem(SkeletonFusion(
            scenario.fusion, [k.X_WC for k in self.kinects],
            offset=scenario.kinects[1].trigger_delay +
            scenario.fusion.processing_delay))
        for i, kinect in enumerate(self.kinects):
            builder.Connect(self.operator.GetOutputPort("skeleton"),
                            kinect.GetInputPort("skeleton"))
            builder.Connect(self.operator.GetOutputPort("body"),
                            kinect.GetInputPort("body"))
            builder.Connect(kinect.GetOutputPort("body_frame"),
                            self.fusion.get_input_port(i))
        builder.Connect(self.kinects[0].GetOutputPort("trigger"),
                        self.kinects[1].GetInputPort("trigger"))
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self._sub = {s: s.GetMyContextFromRoot(self.context)
                     for s in [self.operator, self.fusion, *self.kinects]}
        self.operator.GetInputPort("robot_in_zone").FixValue(
            self._sub[self.operator], [0.0])
        robot = robot if robot is not None else Capsules.none()
        for kinect in self.kinects:
            kinect.GetInputPort("robot_geometry").FixValue(self._sub[kinect],
                                                           robot)
        self.truth = {}

    def frame_number(self, time):
        return int(round(time / KINECT_PERIOD))

    def run(self, duration, on_frame=None):
        """Steps to every 30 Hz tick; records the truth each sensor will
        sample there; calls on_frame(rig, time) after the tick's updates
        were applied."""
        for k in range(int(duration / KINECT_PERIOD) + 1):
            t = k * KINECT_PERIOD
            self.simulator.AdvanceTo(t)
            self.truth[k] = self.operator.GetOutputPort("skeleton").Eval(
                self._sub[self.operator]).positions
            if on_frame and k > 0:
                on_frame(self, t)

    def frame(self, i):
        return self.kinects[i].GetOutputPort("body_frame").Eval(
            self._sub[self.kinects[i]])

    def fused(self):
        return self.fusion.GetOutputPort("fused").Eval(self._sub[self.fusion])

    def truth_at(self, time):
        """The 25 true joints at a sample time (a 30 Hz tick)."""
        return self.truth[self.frame_number(time)]

    def upper_truth_at(self, time):
        return self.truth_at(time)[UPPER_BODY_INDICES]

    def world(self, i, frame):
        """A frame's 25 joints mapped into W with the true pose."""
        return self.kinects[i].X_WC.multiply(frame.positions.T).T


def exact_tick_scenario(**kinect_changes):
    """The paper's scenario with the slave triggered without delay, so that
    both sensors sample on the same 30 Hz ticks."""
    scenario = load_scenario(SCENARIO)
    for kinect in scenario.kinects:
        kinect.trigger_delay = 0.0
        for key, value in kinect_changes.items():
            setattr(kinect, key, value)
    return scenario

