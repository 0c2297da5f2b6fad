"""A Kinect on another computer, as a Drake system: the newest body frame
its stream (body_stream.FrameReceiver) delivered, its times moved from
Unix seconds to the Diagram's clock (paced in real time). A stream that
stalls leaves the last frame to age, so the fusion turns stale and the
robot fails closed."""

import dataclasses
import time

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from cell.core.skeleton import BodyFrame


class NetworkKinect(LeafSystem):
    """A networked body tracker (LeafSystem, `period`, `offset`).

    Output: body_frame (BodyFrame, the sensor's camera frame, as the
    simulated KinectSensor's), the newest frame received by each update.
    """

    def __init__(self, receiver, period, offset):
        super().__init__()
        self.receiver = receiver
        empty = BodyFrame.empty(receiver.sensor)
        self._frame = self.DeclareAbstractState(AbstractValue.Make(empty))
        self.DeclareAbstractOutputPort(
            "body_frame", lambda: AbstractValue.Make(empty),
            lambda context, output: output.set_value(
                context.get_abstract_state(self._frame).get_value()),
            prerequisites_of_calc={self.abstract_state_ticket(self._frame)})
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=period, offset_sec=offset, update=self._Update)

    def _Update(self, context, state):
        # The Unix time of the Diagram's time zero, as of now: a run paced
        # in real time that fell behind (a stalled process) sees frames as
        # old as they are by the wall clock, not younger.
        epoch = time.time() - context.get_time()
        frame = self.receiver.newest(epoch)
        held = context.get_abstract_state(self._frame).get_value()
        if frame is None or frame.sample_time <= held.sample_time:
            frame = held
        # Read now: the newest frame reaches the fusion at this update.
        state.get_mutable_abstract_state(self._frame).set_value(
            dataclasses.replace(frame, delivery_time=context.get_time()))
