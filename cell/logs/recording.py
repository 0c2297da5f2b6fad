"""The recorder: a Drake system that writes every channel of the log schema
(schemas.py) into an McapLog (mcap_file.py) as the cell runs, with the 3-D
scene (scene.py) for Foxglove."""

import logging

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from cell.control.controller import ControllerDiagnostics
from cell.control.safety import BODY_REGIONS
from cell.core.rates import CONTROL_PERIOD
from cell.core.skeleton import (
    NUM_KINECT_JOINTS,
    BodyFrame,
    Capsules,
    FusedSkeleton,
    JointType,
    Skeleton,
)
from cell.human.operator import HUMAN_PHASES, HumanPhase
from cell.logs.scene import cell_scene
from cell.robot.kinematics import JOINT_NAMES
from cell.task.monitor import Clearance
from cell.task.sequencer import ROBOT_OPERATIONS, RobotStatus

_log = logging.getLogger(__name__)


class McapRecorder(LeafSystem):
    """Records the cell into an McapLog (publish events: just after each
    step of the fusion, whose instants `fusion_clock` gives, and at the
    62.5 Hz control instants, where the cycle monitor samples too). Each
    Kinect frame is recorded once, at its delivery time; the truth and the
    scene at the master frame's."""

    def __init__(self, log, plan, *, fusion_clock, safety_mode,
                 robot_parts):
        super().__init__()
        self._log = log
        self._safety_mode = safety_mode
        self._robot_parts = tuple(robot_parts)
        self._plan = plan
        self._fusion_clock = fusion_clock

        def abstract(name, model):
            return self.DeclareAbstractInputPort(name,
                                                 AbstractValue.Make(model))
        zeros = np.zeros((NUM_KINECT_JOINTS, 3))
        self._skeleton = abstract("skeleton", Skeleton(zeros))
        self._frames = [abstract("body_frame_master", BodyFrame.empty("")),
                        abstract("body_frame_slave", BodyFrame.empty(""))]
        self._fused = abstract("fused", FusedSkeleton.invalid())
        self._diagnostics = abstract("diagnostics",
                                     ControllerDiagnostics.empty(9))
        self._tcp = abstract("tcp_pose", RigidTransform())
        self._robot_geometry = abstract("robot_geometry", Capsules.none())
        self._clearance = self.DeclareVectorInputPort("clearance", 7)
        self._q = self.DeclareVectorInputPort("q", 6)
        self._qdot = self.DeclareVectorInputPort("qdot", 6)
        self._command = self.DeclareVectorInputPort("qdot_command", 6)
        self._gripper = self.DeclareVectorInputPort("gripper_opening", 1)
        self._reference = self.DeclareVectorInputPort("reference", 13)
        self._human = self.DeclareVectorInputPort("human_phase", 4)
        self._robot = self.DeclareVectorInputPort("robot_status", 7)
        self._last = {}
        margin = 0.0005
        self.DeclarePeriodicPublishEvent(
            period_sec=fusion_clock.period,
            offset_sec=fusion_clock.phase + margin,
            publish=self._RecordPerception)
        self.DeclarePeriodicPublishEvent(
            period_sec=CONTROL_PERIOD, offset_sec=0.0,
            publish=self._RecordControl)

    def _RecordPerception(self, context):
        log = self._log
        frames = [port.Eval(context) for port in self._frames]
        tick = frames[0].delivery_time
        if tick == -np.inf:
            return            # no frame yet (a sensor stream not started)
        skeleton = self._skeleton.Eval(context)
        log.write("/operator/skeleton", tick, {
            "time": skeleton.time,
            "joint_names": [j.name for j in JointType],
            "positions": skeleton.positions.tolist()})
        for topic, frame in zip(("/kinect/master/body", "/kinect/slave/body"),
                                frames):
            if frame.delivery_time > self._last.get(topic, -np.inf):
                self._last[topic] = frame.delivery_time
                log.write(topic, frame.delivery_time, frame.to_dict())
        fused = self._fused.Eval(context)
        log.write("/fusion/skeleton",
                  self._fusion_clock.tick(context.get_time()),
                  fused.to_dict())
        log.write("/scene", tick, cell_scene(
            context.get_time(), skeleton.positions, fused,
            self._robot_geometry.Eval(context),
            self._tcp.Eval(context).translation(),
            self._diagnostics.Eval(context).repulsive[4]))
        log.flush()

    def _RecordControl(self, context):
        log = self._log
        t = context.get_time()
        diagnostics = self._diagnostics.Eval(context)
        log.write("/robot/joints", t, {
            "names": list(JOINT_NAMES),
            "position": self._q.Eval(context).tolist(),
            "velocity": self._qdot.Eval(context).tolist(),
            "command": self._command.Eval(context).tolist(),
            "gripper_opening": float(self._gripper.Eval(context)[0])})
        robot = RobotStatus(self._robot.Eval(context))
        op, segment = int(robot.operation), int(robot.segment)
        path = self._plan[op][segment] if op >= 0 else self._plan[-1][-1]
        reference = self._reference.Eval(context)
        log.write("/robot/tcp", t, {
            "actual": self._tcp.Eval(context).translation().tolist(),
            "planned": reference[:3].tolist(),
            "task_velocity": reference[7:10].tolist(),
            "operation": ROBOT_OPERATIONS[op] if op >= 0 else "idle",
            "segment": segment, "in_zone": bool(robot.in_zone),
            "path_start": path.start.tolist(),
            "path_end": path.end.tolist()})
        clearance = Clearance(self._clearance.Eval(context)).clearance
        log.write("/avoidance", t, {
            "points": diagnostics.points.tolist(),
            "point_distances": diagnostics.point_distances.tolist(),
            "nearest_joint": diagnostics.nearest_joint.tolist(),
            "cluster_distances": diagnostics.cluster_distances.tolist(),
            "repulsive": diagnostics.repulsive.tolist(),
            "tcp_resultant": diagnostics.tcp_resultant.tolist(),
            "stopped": bool(diagnostics.stopped),
            "reason": int(diagnostics.reason),
            "min_distance": float(diagnostics.min_distance),
            "clearance": float(clearance)})
        ssm = diagnostics.ssm.to_dict()
        for key in ("body_part", "limiting_body"):
            index = ssm[key]
            ssm[key] = BODY_REGIONS[index] if index >= 0 else ""
        for key in ("robot_part", "limiting_robot"):
            index = ssm[key]
            ssm[key] = self._robot_parts[index] if index >= 0 else ""
        log.write("/safety", t, {"mode": self._safety_mode, **ssm})
        self._events(t, context, robot, diagnostics)

    def _events(self, t, context, robot, diagnostics):
        human = HumanPhase(self._human.Eval(context))
        states = {
            "human": (int(human.cycle), int(human.phase),
                      int(human.waiting)),
            "robot": (int(robot.cycle), int(robot.operation),
                      int(robot.waiting)),
            "stop": (int(diagnostics.stopped), int(diagnostics.reason)),
        }
        for agent, state in states.items():
            if self._last.get(agent) == state:
                continue
            self._last[agent] = state
            if agent == "stop":
                kind = "stop" if state[0] else "resume"
                name = f"reason {state[1]}"
                cycle = -1
            else:
                cycle, index, waiting = state
                names = HUMAN_PHASES if agent == "human" else \
                    ROBOT_OPERATIONS
                name = names[index] if index >= 0 else "idle"
                kind = "wait" if waiting else "phase"
            event_time = human.start if agent == "human" else t
            self._log.write("/events", t, {
                "time": float(event_time), "agent": agent, "kind": kind,
                "name": name, "cycle": cycle})
