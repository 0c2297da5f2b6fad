"""The robot's task (paper §2-3, Figures 3 and 5): seven pick-and-place
operations as planar TCP paths at z = 0.3 m between strategic nodes, with
vertical paths to grasp and release, a timing law that waits for the robot
when the avoidance holds it back, and the collaboration rules."""

import dataclasses
import functools
import math

import numpy as np
from pydrake.common.containers import namedview
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from cell.control.controller import ControllerStatus
from cell.control.equations import make_reference
from cell.core.rates import CONTROL_PERIOD
from cell.core.skeleton import HAND_JOINTS_UPPER, FusedSkeleton
from cell.human.operator import TAKE_STATIONS, HumanPhase

ROBOT_OPERATIONS = ("pick_a", "place_a_A", "pick_b", "place_b_B", "pick_c",
                    "place_c_C", "home")
STATION_ORDER = ("a", "b", "c", "A", "B", "C")
# The sequencer's discrete state. operation -1: idle at home; progress and
# speed: along the current segment [m, m/s]; dwell: time spent in a dwell
# segment [s]; pending: a hand entry seen, start when idle; the last human
# phase and cycle: to notice a take ending; then the cubes at each station.
TaskState = namedview("TaskState", [
    "cycle", "operation", "segment", "progress", "speed", "dwell",
    "running", "waiting", "pending", "hand_was_in", "gripper",
    "last_human_phase", "last_human_cycle",
    *(f"cubes_{s}" for s in STATION_ORDER)])
_INVENTORY = slice(TaskState.get_fields().index("cubes_a"), None)
# The status output: the cycle, the operation (-1 idle), the segment,
# whether the robot waits at the gate, runs, is in the collaborative zone,
# and whether a start is pending (0/1 each).
RobotStatus = namedview("RobotStatus", [
    "cycle", "operation", "segment", "waiting", "running", "in_zone",
    "pending"])


@dataclasses.dataclass
class TaskConfig:
    """The robot's task (the `task:` block of a scenario)."""

    # Height of the planar paths above the table [m] (the paper's value).
    path_height: float = 0.3
    # Strategic nodes on the plan, x-y in W [m]: where the robot rests
    # between cycles, and the gate between the pick zone and p_C (the
    # robot is in the collaborative zone from leaving the gate until it
    # is back at it).
    home: list[float] = dataclasses.field(default_factory=lambda: [0.0, -0.22])
    gate: list[float] = dataclasses.field(default_factory=lambda: [0.12, -0.2])
    # Timing law: cruise speed of the TCP in the pick zone and in the
    # collaborative zone [m/s] (slower where the operator may be), and the
    # path acceleration [m/s^2]; the TCP stops at every strategic node.
    pick_zone_speed: float = 0.15
    collaborative_zone_speed: float = 0.05
    acceleration: float = 0.3
    # Gripper dwell at a grasp and at a release [s].
    grasp_dwell: float = 1.0
    release_dwell: float = 1.0
    # The reference slows from full speed at lag_start to a stop at
    # lag_stop of TCP lag [m], so it waits for a robot held back.
    lag_start: float = 0.01
    lag_stop: float = 0.03
    # The collaborative zone: the box around stations A, B, C grown by
    # zone_margin in x and y, from the table up to zone_height [m]. The
    # operator's hand counts as in it hand_margin earlier.
    zone_margin: float = 0.1
    zone_height: float = 0.6
    hand_margin: float = 0.05
    # Cubes in stock at each pick station at the start.
    stock: int = 20


@dataclasses.dataclass(frozen=True)
class Segment:
    """One piece of the TCP path. A dwell has start == end and a duration.

    gripper: the opening commanded when the segment begins (None: keep).
    in_zone: the robot occupies the collaborative zone during it.
    gate: in sequential mode, wait before it while the operator is in the
    zone. event: inventory change when it begins ("grasp:a", "release:A").
    """

    start: np.ndarray
    end: np.ndarray
    speed: float = 0.0
    dwell: float = 0.0
    gripper: float = None
    in_zone: bool = False
    gate: bool = False
    event: str = ""

    @functools.cached_property
    def length(self):
        """The segment's length [m] (asked for several times a control
        period: computed once)."""
        return float(np.linalg.norm(self.end - self.start))


@dataclasses.dataclass(frozen=True)
class Zone:
    """An axis-aligned box in W."""

    low: np.ndarray
    high: np.ndarray

    def contains(self, points, margin=0.0):
        points = np.atleast_2d(points)
        return np.all((points >= self.low - margin) &
                      (points <= self.high + margin), axis=1)


def collaborative_zone(layout, config):
    """The box around stations A, B, C (grown by zone_margin in x, y)."""
    slots = np.array([layout.slots[s] for s in "ABC"])
    margin = np.array([config.zone_margin, config.zone_margin, 0.0])
    low = slots.min(axis=0) - margin
    high = slots.max(axis=0) + margin
    low[2], high[2] = -0.05, config.zone_height
    return Zone(low, high)


def make_task_plan(layout, config, open_width=0.085):
    """The seven operations as lists of Segments (the planned path)."""
    z = config.path_height
    home = np.array([*config.home, z])
    gate = np.array([*config.gate, z])

    def node(station):
        return np.array([*layout.slots[station][:2], z])

    def grasp(station):
        edge = layout.cube_edges[station.upper()]
        return layout.slots[station] + [0.0, 0.0, edge / 2]

    def move(a, b, in_zone=False, **kw):
        speed = (config.collaborative_zone_speed if in_zone
                 else config.pick_zone_speed)
        return Segment(np.array(a), np.array(b), speed=speed,
                       in_zone=in_zone, **kw)

    def pick(station, start):
        edge = layout.cube_edges[station.upper()]
        return [move(start, node(station)),
                move(node(station), grasp(station)),
                Segment(grasp(station), grasp(station),
                        dwell=config.grasp_dwell,
                        gripper=max(edge - 0.004, 0.0),
                        event=f"grasp:{station}"),
                move(grasp(station), node(station))]

    def place(source, target):
        row = {"C": ["C"], "B": ["C", "B"], "A": ["C", "B", "A"]}[target]
        nodes = [node(s) for s in row]
        forward = [move(gate, nodes[0], in_zone=True, gate=True)]
        forward += [move(a, b, in_zone=True) for a, b in
                    zip(nodes[:-1], nodes[1:])]
        back = [move(b, a, in_zone=True) for a, b in
                zip(nodes[:-1], nodes[1:])][::-1]
        return ([move(node(source), gate)] + forward +
                [move(nodes[-1], grasp(target), in_zone=True),
                 Segment(grasp(target), grasp(target),
                         dwell=config.release_dwell, gripper=open_width,
                         in_zone=True, event=f"release:{target}"),
                 move(grasp(target), nodes[-1], in_zone=True)] +
                back + [move(nodes[0], gate, in_zone=True)])

    return (
        pick("a", home), place("a", "A"),
        pick("b", gate), place("b", "B"),
        pick("c", gate), place("c", "C"),
        [move(gate, home)],
    )


def tool_down(yaw=0.0):
    """The TCP orientation of the task: gripper vertical, pointing down."""
    return RotationMatrix.MakeZRotation(yaw) @ \
        RotationMatrix.MakeXRotation(math.pi)


class TaskSequencer(LeafSystem):
    """The robot's task (LeafSystem, 62.5 Hz).

    Inputs: tcp_pose (RigidTransform), fused (FusedSkeleton),
    controller_status (3, a ControllerStatus), human_phase (4, a
    HumanPhase: used only to book the cubes the operator
    takes off stations A, B, C).
    Outputs: reference (13, for the controller), gripper_command (1),
    robot_in_zone (1), status (7, a RobotStatus), inventory (6: cubes at
    a, b, c, A, B, C).

    The task starts when the operator's hand (from the fused skeleton)
    enters the collaborative zone while the robot is idle or homing.
    Sequential mode: the robot does not pass the gate toward p_C while the
    operator's hand is in the zone, or while it cannot see the operator.
    """

    def __init__(self, config, layout, collaboration="responsive",
                 open_width=0.085):
        super().__init__()
        self._config = config
        self._sequential = collaboration == "sequential"
        self._plan = make_task_plan(layout, config, open_width)
        self._zone = collaborative_zone(layout, config)
        self._rotation = tool_down()
        self._open_width = open_width
        self._tcp = self.DeclareAbstractInputPort(
            "tcp_pose", AbstractValue.Make(RigidTransform()))
        self._fused = self.DeclareAbstractInputPort(
            "fused", AbstractValue.Make(FusedSkeleton.invalid()))
        self._controller = self.DeclareVectorInputPort("controller_status", 3)
        self._human = self.DeclareVectorInputPort("human_phase", 4)
        initial = TaskState(np.zeros(len(TaskState.get_fields())))
        initial.operation = -1
        initial.gripper = open_width
        initial.last_human_phase = -1
        initial.cubes_a = initial.cubes_b = initial.cubes_c = config.stock
        initial.cubes_A = initial.cubes_B = initial.cubes_C = 1
        self._state = self.DeclareDiscreteState(initial[:])
        # What the outputs read is computed once per update, with the
        # state it follows from, and kept in the state beside it: the
        # outputs are then Drake's own state ports (no Python per read).
        self._outputs = {
            name: self.DeclareDiscreteState(calc(initial))
            for name, calc in self._output_values().items()}
        for name, group in self._outputs.items():
            self.DeclareStateOutputPort(name, group)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=CONTROL_PERIOD, offset_sec=0.0, update=self._Update)

    @property
    def plan(self):
        return self._plan

    @property
    def zone(self):
        return self._zone

    def _x(self, context):
        """The state as a TaskState view of a copy (never the live state)."""
        return TaskState(context.get_discrete_state(self._state).value()
                         .copy())

    def _segment(self, x):
        if x.operation < 0:
            return None
        return self._plan[int(x.operation)][int(x.segment)]

    def _in_zone(self, x):
        """The robot occupies the zone: on an in-zone segment, and not
        still waiting at the gate before it."""
        segment = self._segment(x)
        return (bool(x.running) and not x.waiting and segment is not None
                and segment.in_zone)

    def reference_position(self, x):
        """Where the planned path puts the TCP for state x."""
        segment = self._segment(x)
        if segment is None:
            return self._plan[-1][-1].end
        if segment.length == 0:
            return segment.start
        return segment.start + (segment.end - segment.start) * (
            x.progress / segment.length)

    def hand_in_zone(self, fused):
        """Whether the fused skeleton puts a hand in the zone."""
        if not fused.valid:
            return False
        hands = fused.positions[list(HAND_JOINTS_UPPER)]
        return bool(np.any(self._zone.contains(
            hands, self._config.hand_margin)))

    def _output_values(self):
        """Each output's value as a function of the state (a TaskState)."""
        return {"reference": self._reference,
                "gripper_command": lambda x: [x.gripper],
                "robot_in_zone": lambda x: [float(self._in_zone(x))],
                "status": self._status,
                "inventory": lambda x: x[_INVENTORY]}

    def _reference(self, x):
        segment = self._segment(x)
        velocity = np.zeros(6)
        if segment is not None and segment.length > 0 and x.running:
            velocity[:3] = x.speed * (segment.end - segment.start) / \
                segment.length
        return make_reference(
            RigidTransform(self._rotation, self.reference_position(x)),
            velocity)

    def _status(self, x):
        status = RobotStatus(np.zeros(len(RobotStatus.get_fields())))
        status.cycle, status.operation, status.segment = (
            x.cycle, x.operation, x.segment)
        status.waiting, status.running, status.pending = (
            x.waiting, x.running, x.pending)
        status.in_zone = float(self._in_zone(x))
        return status[:]

    def _store(self, discrete_state, x):
        """The next state, and what the outputs read from it."""
        discrete_state.set_value(self._state, x[:])
        for name, calc in self._output_values().items():
            discrete_state.set_value(self._outputs[name], calc(x))

    def _Update(self, context, discrete_state):
        x = self._x(context)
        fused = self._fused.Eval(context)
        hand = self.hand_in_zone(fused)
        self._book_human_takes(x, self._human.Eval(context))
        # A new hand entry while idle or homing starts the next cycle.
        idle_or_homing = (not x.running or
                          x.operation == len(self._plan) - 1)
        if hand and not x.hand_was_in and idle_or_homing:
            x.pending = 1
        x.hand_was_in = hand
        if not x.running:
            if x.pending:
                x.cycle += 1
                x.operation = x.segment = x.progress = x.speed = 0
                x.dwell = x.waiting = x.pending = 0
                x.running = 1
                self._begin_segment(x)
            self._store(discrete_state, x)
            return
        segment = self._segment(x)
        if segment.gate and x.progress == 0 and self._sequential and (
                hand or not fused.valid):
            x.waiting = 1
            x.speed = 0
            self._store(discrete_state, x)
            return
        x.waiting = 0
        h = CONTROL_PERIOD
        if segment.length == 0:
            x.dwell += h
            done = x.dwell >= segment.dwell - 1e-9
        else:
            self._advance(x, segment, context, h)
            done = x.progress >= segment.length - 1e-9
        if done:
            self._next_segment(x)
        self._store(discrete_state, x)

    def _advance(self, x, segment, context, h):
        """The timing law: trapezoidal speed along the segment, slowed to a
        stop as the TCP lags behind (the reference waits for the robot)."""
        config = self._config
        tcp = self._tcp.Eval(context).translation()
        lag = np.linalg.norm(self.reference_position(x) - tcp)
        scale = np.clip((config.lag_stop - lag) /
                        (config.lag_stop - config.lag_start), 0.0, 1.0)
        if ControllerStatus(self._controller.Eval(context)).stopped > 0.5:
            scale = 0.0
        remaining = segment.length - x.progress
        target = min(segment.speed * scale,
                     math.sqrt(2 * config.acceleration * max(remaining, 0)))
        # Speed up at the path acceleration; slow down at once, so that the
        # reference never runs on ahead of a robot that is held back.
        x.speed = min(target, x.speed + config.acceleration * h)
        x.progress = min(x.progress + x.speed * h, segment.length)
        if remaining <= 1e-6:
            x.progress = segment.length

    def _next_segment(self, x):
        op, seg = int(x.operation), int(x.segment) + 1
        if seg == len(self._plan[op]):
            op, seg = op + 1, 0
        if op == len(self._plan):
            # Idle at home; a start already pending (an entry seen while
            # homing) is kept.
            x.operation = -1
            x.segment = x.progress = x.speed = x.dwell = 0
            x.running = x.waiting = 0
            return
        x.operation, x.segment = op, seg
        x.progress = x.speed = x.dwell = 0
        self._begin_segment(x)

    def _begin_segment(self, x):
        segment = self._segment(x)
        if segment.gripper is not None:
            x.gripper = segment.gripper
        if segment.event:
            kind, station = segment.event.split(":")
            name = f"cubes_{station}"
            setattr(x, name, getattr(x, name) + (-1 if kind == "grasp"
                                                 else 1))

    @staticmethod
    def _book_human_takes(x, human):
        """A take phase that just ended took the cube off its station."""
        human = HumanPhase(human)
        cycle, phase = human.cycle, int(human.phase)
        last_phase = int(x.last_human_phase)
        if (phase, cycle) != (last_phase, x.last_human_cycle):
            if last_phase in TAKE_STATIONS:
                name = f"cubes_{TAKE_STATIONS[last_phase]}"
                setattr(x, name, max(getattr(x, name) - 1, 0))
            x.last_human_phase, x.last_human_cycle = phase, cycle
