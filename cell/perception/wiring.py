"""When the perception systems run and how they are wired: the fusion's
clock and delay, each Kinect's latency, and the operator-to-Kinect
connections that the cell's Diagram, the body-tracker node and the test
rigs all build the same way."""

from cell.core.rates import CONTROL_PERIOD, KINECT_PERIOD
from cell.perception.kinect import FrameClock, KinectSensor

# The human-motion filter runs this long after each fusion step [s].
FILTER_DELAY = 0.0005
# Networked sensors: the streams are read this long before each control
# instant, and the fusion runs FILTER_DELAY after that [s].
NETWORK_LEAD = 0.004


def perception_schedule(kinects, fusion, seed, networked=False):
    """(the clock the fusion runs on, how long after its ticks [s]), for
    the scenario's `kinects` and `fusion` configs. Simulated Kinects: the
    master's frame clock, once the slave's frame has reached the master
    PC. Networked ones (their own free-running clocks, unknown here):
    every control period, just before the control tick, so that a frame
    waits at most one control period for the controller."""
    if networked:
        return (FrameClock(CONTROL_PERIOD, CONTROL_PERIOD - NETWORK_LEAD),
                FILTER_DELAY)
    return (FrameClock.of(kinects[0], 0, seed),
            kinects[1].trigger_delay + fusion.processing_delay)


def sensor_latencies(kinects):
    """Each Kinect's sampling-to-delivery time [s]: the least age its
    frames can have at the fusion."""
    return [k.latency_frames * KINECT_PERIOD for k in kinects]


def add_kinect(builder, config, index, *, seed, operator, robot_geometry,
               master=True, faults=(), master_clock=None):
    """Adds the Kinect `config` (the scenario's `index`-th) as the system
    "kinect_NAME", looking at `operator` (its skeleton and body outputs)
    with the robot's capsules from the output port `robot_geometry` in
    the way; returns it."""
    kinect = builder.AddNamedSystem(
        f"kinect_{config.name}",
        KinectSensor(config, index, seed, master=master, faults=faults,
                     master_clock=master_clock))
    builder.Connect(operator.GetOutputPort("skeleton"),
                    kinect.GetInputPort("skeleton"))
    builder.Connect(operator.GetOutputPort("body"),
                    kinect.GetInputPort("body"))
    builder.Connect(robot_geometry, kinect.GetInputPort("robot_geometry"))
    return kinect


def add_kinect_pair(builder, configs, *, seed, operator, robot_geometry,
                    clock, faults=()):
    """Adds the paper's two Kinects (`configs`: master, slave), the slave
    triggered by the master running on `clock`; returns [master, slave]."""
    kinects = [add_kinect(builder, config, i, seed=seed, operator=operator,
                          robot_geometry=robot_geometry, master=(i == 0),
                          faults=faults, master_clock=clock)
               for i, config in enumerate(configs)]
    builder.Connect(kinects[0].GetOutputPort("trigger"),
                    kinects[1].GetInputPort("trigger"))
    return kinects
