"""A body-tracker PC of the paper's cell (`hrc-cell kinect-node`): one
sensor's body frames, simulated or replayed from a log, sent over the
network (body_stream.FramePublisher) at the wall-clock times they are
delivered."""

import itertools
import logging
import math
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from cell.core.errors import CellInputError
from cell.core.rates import KINECT_PERIOD
from cell.core.skeleton import BodyFrame, Capsules
from cell.human.operator import OperatorModel
from cell.logs.replay import load_recording, nulls_to
from cell.perception.wiring import add_kinect
from cell.robot.models import station_layout
from cell.robot.ur3_station import make_control_plant

_log = logging.getLogger(__name__)
ROLES = ("master", "slave")


def sensor_index(scenario, name):
    """The index of the scenario's Kinect `name`; CellInputError naming the
    sensors there are otherwise."""
    names = [k.name for k in scenario.kinects]
    if name not in names:
        raise CellInputError(scenario.source or "<scenario>",
                             f"no sensor {name!r} in kinects (the sensors: "
                             f"{names})")
    return names.index(name)


def simulated_frames(scenario, index):
    """(delivery time [s after the operator's start], BodyFrame) of the
    scenario's operator as its Kinect `index` alone sees it, on its own
    free-running clock; a frame the sensor lost is not sent again. This
    PC has no robot: the operator is open-loop and the arm hides nothing
    (a real sensor sees the real arm)."""
    builder = DiagramBuilder()
    directives = scenario.resolve(scenario.model_directives)
    layout = station_layout(make_control_plant(directives))
    operator = builder.AddNamedSystem("operator", OperatorModel(
        scenario.operator, layout, scenario.collaboration, scenario.seed,
        scenario.faults))
    no_robot = builder.AddNamedSystem("no_robot", ConstantValueSource(
        AbstractValue.Make(Capsules.none())))
    kinect = add_kinect(builder, scenario.kinects[index], index,
                        seed=scenario.seed, operator=operator,
                        robot_geometry=no_robot.get_output_port(),
                        faults=scenario.faults)
    outside = builder.AddNamedSystem("robot_outside",
                                     ConstantVectorSource([0.0]))
    builder.Connect(outside.get_output_port(),
                    operator.GetInputPort("robot_in_zone"))
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    context = kinect.GetMyContextFromRoot(simulator.get_context())
    port = kinect.GetOutputPort("body_frame")
    last = -math.inf
    for k in itertools.count():
        tick = kinect.clock.phase + k * kinect.clock.period
        simulator.AdvanceTo(tick + 1e-6)
        frame = port.Eval(context)
        if frame.sample_time > last:
            last = frame.sample_time
            yield frame.delivery_time, frame


def replayed_frames(path, scenario, index):
    """(delivery time [s after the log's start], BodyFrame) of the sensor's
    channel in an MCAP log, each sample once (the log repeats a frame the
    sensor lost, or one handed over twice), from its first sample on. A
    frame that cannot be used is skipped, counted and logged once (as
    `replay` does)."""
    name = scenario.kinects[index].name
    messages = load_recording(path).messages[f"/kinect/{ROLES[index]}/body"]
    skipped = 0
    last = -math.inf
    for t, message in messages:
        try:
            frame = BodyFrame.from_dict(nulls_to(message, -np.inf))
        except ValueError as e:
            skipped += 1
            if skipped == 1:
                _log.warning("%s: skipping an unusable frame at t = %.3f "
                             "s: %s", path, t, e)
            continue
        if frame.sensor != name:
            raise CellInputError(path, f"/kinect/{ROLES[index]}/body holds "
                                 f"{frame.sensor!r} frames, not {name!r}'s")
        if frame.sample_time > last:
            last = frame.sample_time
            yield t, frame


def stream(frames, publisher, epoch, duration=None, stop_requested=None):
    """Sends each (delivery time, frame) at Unix time epoch + its delivery
    time, the frame's times moved by the epoch; stops after `duration`
    [s], or when stop_requested() says so. A frame more than a frame period
    overdue (the node started after the epoch, or fell behind) is skipped,
    not sent late. Returns (sent, skipped)."""
    def stopped():
        return stop_requested is not None and stop_requested()
    skipped = 0
    for t, frame in frames:
        if duration is not None and t > duration:
            break
        wait = epoch + t - time.time()
        if wait < -KINECT_PERIOD:
            skipped += 1
            continue
        # In slices, so that a stop is seen while waiting for the epoch.
        while wait > 0 and not stopped():
            time.sleep(min(wait, 0.1))
            wait = epoch + t - time.time()
        if stopped():
            break
        publisher.send(frame, time.time(), epoch)
    return publisher.sent, skipped
