"""The operator's motion as the safety layer needs it: each fused joint's
velocity from a constant-velocity Kalman filter, and how long each joint
has gone without a sensor tracking it (its uncertainty then grows at the
human's maximum speed: a joint no sensor sees, or one the sensors only
infer, is not trusted where it was last tracked)."""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from cell.core.rates import KINECT_PERIOD
from cell.core.skeleton import UPPER_BODY, FusedSkeleton, ImmutableValue

_N = len(UPPER_BODY)


@dataclasses.dataclass(frozen=True, eq=False)
class HumanState(ImmutableValue):
    """The operator's upper body (UPPER_BODY order, W) at `stamp`.

    positions (15, 3) [m]: the fused joints; a joint no sensor sees stays
    where it was last seen. velocities (15, 3) [m/s] and velocity_sigma
    (15,) [m/s, per axis]: the Kalman filter's estimate. position_sigma
    (15,) [m, per axis]: the fusion's uncertainty when last seen.
    untracked (15,) [s]: how long before `stamp` a sensor last tracked
    each joint (0 for a joint tracked in the newest frame; inf for one
    never tracked): an Inferred joint is the sensor's guess, so it counts
    as untracked though the filter uses it. valid: False when the fused
    skeleton is invalid.
    """

    positions: np.ndarray
    velocities: np.ndarray
    position_sigma: np.ndarray
    velocity_sigma: np.ndarray
    untracked: np.ndarray
    stamp: float
    valid: bool

    @staticmethod
    def invalid(stamp=-np.inf):
        zeros = np.zeros((_N, 3))
        return HumanState(zeros, zeros, np.zeros(_N), np.zeros(_N),
                          np.zeros(_N), stamp, False)

    def age(self, time):
        return time - self.stamp


@dataclasses.dataclass(frozen=True, eq=False)
class FilterState(ImmutableValue):
    """The Kalman filter between frames: position and velocity per joint
    and axis, one 2 x 2 covariance per joint (the same for its three axes,
    whose noises are alike), and when a sensor last tracked each joint."""

    human: HumanState
    covariance: np.ndarray        # (15, 2, 2)
    last_tracked: np.ndarray      # (15,) sample time [s]


def kalman_step(state, fused, acceleration_noise, initial_speed_sigma,
                restart_after):
    """One filter step for a new fused skeleton; returns the new
    FilterState. Constant-velocity model with white acceleration noise
    (sigma `acceleration_noise` [m/s^2]); the measurement noise of a joint
    is the fusion's own uncertainty for it."""
    if not fused.valid:
        return dataclasses.replace(
            state, human=dataclasses.replace(state.human, valid=False))
    z = np.asarray(fused.positions)
    seen = (np.asarray(fused.confidence) > 0) & \
        (np.asarray(fused.uncertainty) > 0)
    tracked = seen & np.asarray(fused.tracked)
    R = np.square(np.maximum(fused.uncertainty, 1e-4))
    previous = state.human
    dt = fused.stamp - previous.stamp
    if not np.isfinite(dt) or dt > restart_after or \
            not np.any(np.isfinite(state.last_tracked)):
        # (Re)start: positions as measured, velocities unknown.
        P = np.zeros((_N, 2, 2))
        P[:, 0, 0] = R
        P[:, 1, 1] = initial_speed_sigma ** 2
        last_tracked = np.where(tracked, fused.stamp, -np.inf)
        human = HumanState(z, np.zeros((_N, 3)), np.sqrt(R),
                           np.full(_N, initial_speed_sigma),
                           np.where(tracked, 0.0, np.inf), fused.stamp, True)
        return FilterState(human, P, last_tracked)
    if dt <= 0:
        return state
    x = previous.positions + previous.velocities * dt
    v = previous.velocities.copy()
    F = np.array([[1.0, dt], [0.0, 1.0]])
    q = acceleration_noise ** 2
    Q = q * np.array([[dt ** 4 / 4, dt ** 3 / 2], [dt ** 3 / 2, dt ** 2]])
    P = F @ state.covariance @ F.T + Q
    # Update the joints a sensor sees; the others are not trusted to move
    # as predicted: they stay where they were last seen.
    innovation = z - x
    S = P[:, 0, 0] + R
    gain = P[:, :, 0] / S[:, None]                       # (15, 2)
    x_new = np.where(seen[:, None], x + gain[:, :1] * innovation,
                     previous.positions)
    v_new = np.where(seen[:, None], v + gain[:, 1:] * innovation, v)
    updated = P - gain[:, :, None] * P[:, None, 0, :]
    P = np.where(seen[:, None, None], updated, P)
    last_tracked = np.where(tracked, fused.stamp, state.last_tracked)
    human = HumanState(
        x_new, v_new,
        np.where(seen, np.sqrt(np.maximum(P[:, 0, 0], 0.0)),
                 previous.position_sigma),
        np.sqrt(np.maximum(P[:, 1, 1], 0.0)),
        fused.stamp - last_tracked, fused.stamp, True)
    return FilterState(human, P, last_tracked)


class HumanMotionEstimator(LeafSystem):
    """The Kalman filter on the fused skeleton (LeafSystem, 30 Hz, just
    after the fusion).

    Input: fused (FusedSkeleton). Output: human (HumanState).
    """

    def __init__(self, acceleration_noise=10.0, initial_speed_sigma=1.0,
                 restart_after=0.5, offset=0.0, period=KINECT_PERIOD):
        super().__init__()
        self._parameters = (acceleration_noise, initial_speed_sigma,
                            restart_after)
        self._fused = self.DeclareAbstractInputPort(
            "fused", AbstractValue.Make(FusedSkeleton.invalid()))
        initial = FilterState(HumanState.invalid(), np.zeros((_N, 2, 2)),
                              np.full(_N, -np.inf))
        self._state = self.DeclareAbstractState(AbstractValue.Make(initial))
        self.DeclareAbstractOutputPort(
            "human", lambda: AbstractValue.Make(HumanState.invalid()),
            lambda context, output: output.set_value(
                context.get_abstract_state(self._state).get_value().human),
            prerequisites_of_calc={self.abstract_state_ticket(self._state)})
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=period, offset_sec=offset, update=self._Update)

    def _Update(self, context, state):
        previous = context.get_abstract_state(self._state).get_value()
        fused = self._fused.Eval(context)
        if fused.valid and fused.stamp == previous.human.stamp:
            return
        state.get_mutable_abstract_state(self._state).set_value(
            kalman_step(previous, fused, *self._parameters))
