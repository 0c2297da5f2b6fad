"""Replay: the controller and the robot driven by the body-tracker frames
recorded in an MCAP log (an open-loop operator), so that a recording from
a real Kinect or Azure Kinect in the documented schema can drive the
simulated robot."""

import bisect
import dataclasses
import logging
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from cell.core.errors import CellInputError
from cell.core.skeleton import (
    NUM_KINECT_JOINTS,
    BodyFrame,
    Capsules,
    Skeleton,
    body_capsules,
)
from cell.human.operator import HUMAN_PHASES
from cell.logs.mcap_file import log_is_complete, read_log
from cell.task.monitor import COLUMNS

_log = logging.getLogger(__name__)


class _Playback(LeafSystem):
    """Holds time-stamped values and outputs the latest one at or before
    the context time."""

    def __init__(self, times, values):
        super().__init__()
        self._times = list(times)
        self._values = list(values)

    def latest(self, time, default):
        i = bisect.bisect_right(self._times, time + 1e-9) - 1
        return self._values[i] if i >= 0 else default


class RecordedKinect(_Playback):
    """A Kinect played back: output body_frame (BodyFrame) as delivered in
    the recording. A frame that cannot be used (a wrong shape, a missing
    field, an unknown tracking state: a real tracker's stream has such
    frames) is dropped, counted in `dropped` and logged once; the replay
    goes on with the frames around it."""

    def __init__(self, messages, sensor):
        times, frames = [], []
        self.dropped = 0
        self.first_problem = None
        for t, message in messages:
            try:
                frame = BodyFrame.from_dict(nulls_to(message, -np.inf)
                                            if isinstance(message, dict)
                                            else message)
            except ValueError as e:
                self.dropped += 1
                if self.first_problem is None:
                    self.first_problem = f"t = {t:.3f} s: {e}"
                    _log.warning("%s: dropping an unusable body frame at "
                                 "%s", sensor, self.first_problem)
                continue
            times.append(t)
            frames.append(dataclasses.replace(frame, delivery_time=t))
        super().__init__(times, frames)
        empty = BodyFrame.empty(sensor)
        self.DeclareAbstractOutputPort(
            "body_frame", lambda: AbstractValue.Make(empty),
            lambda context, output: output.set_value(
                self.latest(context.get_time(), empty)),
            prerequisites_of_calc={self.time_ticket()})


class RecordedOperator(_Playback):
    """The operator played back: skeleton and body from the recorded truth
    (when the log has it; a real tracker's log has none, then the body is
    unknown and the clearance is not measured), and phase from the
    recorded operator events. The robot_in_zone input is ignored: the
    operator is open-loop."""

    def __init__(self, skeletons, events):
        super().__init__([t for t, _ in skeletons],
                         [np.array(m["positions"]) for _, m in skeletons])
        phases = [(e["time"], [e["cycle"], HUMAN_PHASES.index(e["name"])
                               if e["name"] in HUMAN_PHASES else -1,
                               e["time"], float(e["kind"] == "wait")])
                  for _, e in events if e["agent"] == "human"]
        self._phase_times = [t for t, _ in phases]
        self._phases = [p for _, p in phases]
        self.DeclareVectorInputPort("robot_in_zone", 1)
        self._skeleton_port = self.DeclareAbstractOutputPort(
            "skeleton", lambda: AbstractValue.Make(
                Skeleton(np.zeros((NUM_KINECT_JOINTS, 3)))),
            self._CalcSkeleton, prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort(
            "phase", 4, self._CalcPhase,
            prerequisites_of_calc={self.time_ticket()})
        self.DeclareAbstractOutputPort(
            "body", lambda: AbstractValue.Make(Capsules.none()),
            self._CalcBody, prerequisites_of_calc={self.time_ticket()})
        self.has_truth = bool(skeletons)

    def _CalcSkeleton(self, context, output):
        t = context.get_time()
        positions = self.latest(t, None)
        output.set_value(Skeleton(
            positions if positions is not None else
            np.full((NUM_KINECT_JOINTS, 3), 1e3), t))

    def _CalcPhase(self, context, output):
        i = bisect.bisect_right(self._phase_times,
                                context.get_time() + 1e-9) - 1
        output.SetFromVector(self._phases[i] if i >= 0 else [0, -1, 0, 0])

    def _CalcBody(self, context, output):
        if not self.has_truth:
            output.set_value(Capsules.none())
            return
        output.set_value(body_capsules(
            self._skeleton_port.Eval(context).positions))

    def skeleton_at(self, phase_state, time):
        """The recorded truth at `time` (for the Meshcat drawer)."""
        positions = self.latest(time, None)
        return positions if positions is not None else \
            np.zeros((NUM_KINECT_JOINTS, 3))


def nulls_to(message, value):
    """JSON null (a non-finite number when recorded) back to a number."""
    return {k: value if v is None else v for k, v in message.items()}


@dataclasses.dataclass
class Recording:
    """What a replay needs from a log."""

    messages: dict
    scenario_yaml: str
    duration: float
    # The log was cut (no footer): it holds data up to this time [s].
    truncated_after: float = None


def load_recording(path):
    """Reads a log for replay; raises CellInputError if it is missing or
    has no body frames."""
    if not Path(path).is_file():
        raise CellInputError(path, "log file not found")
    with open(path, "rb") as stream:
        if stream.read(1) == b"{":
            raise CellInputError(path, "this is a --json summary; replay "
                                 "and plot need the .mcap log of "
                                 "`hrc-cell simulate --log`")
    messages, metadata = read_log(path)
    for topic in ("/kinect/master/body", "/kinect/slave/body"):
        if not messages.get(topic):
            raise CellInputError(path, f"no messages on {topic}: nothing "
                                 "to replay (see docs/log-schema.md)")
    duration = max(t for topic in ("/kinect/master/body",
                                   "/kinect/slave/body")
                   for t, _ in messages[topic][-1:])
    truncated = None
    if not log_is_complete(path):
        truncated = max(t for topic in messages.values() for t, _ in
                        topic[-1:])
        _log.warning("%s: truncated after t = %.3f s (no footer): replaying "
                     "what it holds", path, truncated)
    return Recording(messages, metadata.get("scenario", {}).get("yaml", ""),
                     duration, truncated)


def compare_tcp(recording, monitor_log):
    """Largest and RMS distance between the recorded and the replayed TCP
    at the same control instants [m] (None without a recorded TCP)."""
    recorded = {round(t, 4): m["actual"]
                for t, m in recording.messages.get("/robot/tcp", [])}
    if not recorded:
        return None
    data = monitor_log.array()
    C = {name: i for i, name in enumerate(COLUMNS)}
    errors = []
    for row in data:
        key = round(row[C["time"]], 4)
        if key in recorded:
            errors.append(np.linalg.norm(
                row[C["tcp_x"]:C["tcp_z"] + 1] - recorded[key]))
    errors = np.array(errors)
    return {"samples": len(errors), "max": float(errors.max()),
            "rms": float(np.sqrt(np.mean(errors**2)))}
