"""Meshcat view of the cell: the robot, table, stations and cubes (Drake's
MeshcatVisualizer), plus the operator's skeleton and body, the fused
skeleton, both Kinects' view frusta, the zones, the planned path, the TCP
trace and the repulsive velocity. Everything that moves is set with
time_in_recording, so a recorded run becomes an offline HTML replay."""

import html
import json
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    Cylinder,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from cell.control.controller import ControllerDiagnostics
from cell.core.rates import KINECT_PERIOD
from cell.core.skeleton import (
    BODY_CAPSULES,
    BONES,
    NUM_KINECT_JOINTS,
    UPPER_BODY,
    FusedSkeleton,
    Skeleton,
)
from cell.task.sequencer import Zone

HUMAN = Rgba(0.9, 0.35, 0.2, 1.0)
BODY = Rgba(0.9, 0.55, 0.4, 0.35)
FUSED = Rgba(0.2, 0.4, 0.95, 0.8)
REPULSIVE = Rgba(1.0, 0.8, 0.0, 1.0)
# The opening view [m, world frame]: from behind the robot's left, at the
# collaborative zone.
CAMERA_EYE = (-0.35, -1.0, 0.75)
CAMERA_TARGET = (0.35, 0.05, 0.15)
# The HTML replay's frames per second: the browser interpolates between
# them, and a cycle stays under 10 MB.
REPLAY_FRAMES_PER_SECOND = 8.0


def _along(start, end):
    """The pose that puts a z-axis cylinder of |end - start| between the
    two points."""
    axis = np.asarray(end) - np.asarray(start)
    length = float(np.linalg.norm(axis))
    if length < 1e-9:
        return RigidTransform(np.asarray(start)), length
    z = axis / length
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0,
                                                                      0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    R = RotationMatrix(np.column_stack([x, np.cross(z, x), z]))
    return RigidTransform(R, (np.asarray(start) + np.asarray(end)) / 2), \
        length


def _inside_the_body(joints, a, b):
    """Whether the bone a-b lies within one of the body capsules of the
    joint positions `joints` (both its ends within the capsule's radius of
    its axis)."""
    def within(point, start, end, radius):
        axis = end - start
        s = np.clip(np.dot(point - start, axis) / np.dot(axis, axis), 0, 1)
        return np.linalg.norm(point - start - s * axis) <= radius
    return any(within(joints[a], joints[c], joints[d], r) and
               within(joints[b], joints[c], joints[d], r)
               for _, c, d, r in BODY_CAPSULES)


class CellDrawer(LeafSystem):
    """Draws the operator, the fused skeleton, the repulsive velocity and
    the TCP trace (publish at 30 Hz)."""

    def __init__(self, meshcat, standing, prefix="cell"):
        """standing: the operator's 25 joints (25, 3) [m], for the lengths
        of the drawn bones and body capsules."""
        super().__init__()
        self._meshcat = meshcat
        self._prefix = prefix
        self._trace = []
        self._skeleton = self.DeclareAbstractInputPort(
            "skeleton", AbstractValue.Make(
                Skeleton(np.zeros((NUM_KINECT_JOINTS, 3)))))
        self._fused = self.DeclareAbstractInputPort(
            "fused", AbstractValue.Make(FusedSkeleton.invalid()))
        self._diagnostics = self.DeclareAbstractInputPort(
            "diagnostics", AbstractValue.Make(ControllerDiagnostics.empty(9)))
        self._tcp = self.DeclareAbstractInputPort(
            "tcp_pose", AbstractValue.Make(RigidTransform()))
        # The true body, as the clearance and the contacts judge it (each
        # capsule drawn as its cylinder), and the skeleton's bones that lie
        # outside it.
        self._limbs = [(name, a, b, radius, BODY)
                       for name, a, b, radius in BODY_CAPSULES]
        self._limbs += [(f"bone_{k}", a, b, 0.008, HUMAN)
                        for k, (a, b) in enumerate(BONES)
                        if not _inside_the_body(standing, a, b)]
        for name, a, b, radius, color in self._limbs:
            length = float(np.linalg.norm(standing[a] - standing[b]))
            meshcat.SetObject(f"{prefix}/operator/{name}",
                              Cylinder(radius, length), color)
        for j in range(len(UPPER_BODY)):
            meshcat.SetObject(f"{prefix}/fused/joint_{j}", Sphere(0.025),
                              FUSED)
        meshcat.SetObject(f"{prefix}/repulsive/arrow", Cylinder(0.006, 1.0),
                          REPULSIVE)
        self.DeclarePeriodicPublishEvent(
            period_sec=KINECT_PERIOD, offset_sec=0.0, publish=self._Draw)

    def _Draw(self, context):
        meshcat, prefix = self._meshcat, self._prefix
        t = context.get_time()
        p = self._skeleton.Eval(context).positions
        for name, a, b, _, _ in self._limbs:
            X, _ = _along(p[a], p[b])
            meshcat.SetTransform(f"{prefix}/operator/{name}", X,
                                 time_in_recording=t)
        fused = self._fused.Eval(context)
        meshcat.SetProperty(f"{prefix}/fused", "visible", bool(fused.valid),
                            time_in_recording=t)
        for j in range(len(UPPER_BODY)):
            meshcat.SetTransform(f"{prefix}/fused/joint_{j}",
                                 RigidTransform(fused.positions[j]),
                                 time_in_recording=t)
        tcp = self._tcp.Eval(context).translation()
        self._trace.append(tcp.copy())
        repulsive = self._diagnostics.Eval(context).repulsive[4]
        # 1 m/s of repulsive velocity is drawn 1 m long.
        X, length = _along(tcp, tcp + repulsive)
        visible = length > 1e-3
        meshcat.SetProperty(f"{prefix}/repulsive", "visible", visible,
                            time_in_recording=t)
        if visible:
            meshcat.SetTransform(f"{prefix}/repulsive", X,
                                 time_in_recording=t)
            meshcat.SetProperty(f"{prefix}/repulsive/arrow", "scale",
                                [1.0, 1.0, length], time_in_recording=t)
        if len(self._trace) % 30 == 0:
            self.draw_trace()

    def draw_trace(self):
        """The TCP's trace so far, as a line (drawn again once a second
        and at the end of a run)."""
        if len(self._trace) > 1:
            self._meshcat.SetLine(f"{self._prefix}/tcp_trace",
                                  np.array(self._trace).T, 2.0,
                                  Rgba(0.1, 0.6, 0.1, 1.0))


def html_replay(meshcat, title):
    """The Meshcat recording as a self-contained HTML page titled `title`,
    with the replay's time shown in its corner."""
    page = meshcat.StaticHtml().replace(
        "<title>Drake MeshCat</title>",
        f"<title>{html.escape(title)}</title>", 1)
    clock = f"""
<div id="hrc-cell-clock" style="position: fixed; left: 12px; top: 10px;
  font: 16px sans-serif; background: rgba(255, 255, 255, 0.8);
  padding: 4px 8px; border-radius: 4px;"></div>
<script>
(function () {{
  const clock = document.getElementById("hrc-cell-clock");
  const title = {json.dumps(title)};
  function show() {{
    clock.textContent = title + "   t = " +
        viewer.animator.time.toFixed(1) + " s";
  }}
  show();
  setInterval(show, 100);
}})();
</script>
"""
    return page.replace("</body>", clock + "</body>", 1)


def frustum_segments(X_WC, horizontal_deg, vertical_deg, depth=1.5):
    """Start and end points (3, n) of the edges of a camera's view
    pyramid."""
    tx = math.tan(math.radians(horizontal_deg) / 2) * depth
    ty = math.tan(math.radians(vertical_deg) / 2) * depth
    corners = [X_WC.multiply([sx * tx, sy * ty, depth])
               for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
    eye = X_WC.translation()
    starts = [eye] * 4 + corners
    ends = corners + corners[1:] + corners[:1]
    return np.array(starts).T, np.array(ends).T


def pick_zone(layout, task):
    """The box around stations a, b, c (drawn only: no rule uses it)."""
    slots = np.array([layout.slots[s] for s in "abc"])
    margin = np.array([task.zone_margin, task.zone_margin, 0.0])
    low, high = slots.min(axis=0) - margin, slots.max(axis=0) + margin
    low[2], high[2] = 0.0, task.zone_height
    return Zone(low, high)


def add_cell_visualization(builder, meshcat, scenario, layout, station,
                           operator, fusion, controller, sequencer):
    """Adds Meshcat drawing of the whole cell to a cell's builder."""
    MeshcatVisualizer.AddToBuilder(
        builder, station.GetOutputPort("query_object"), meshcat,
        MeshcatVisualizerParams(role=Role.kIllustration, prefix="robot"))
    prefix = "cell"
    # Meshcat's grid on the floor, not the table top; the camera on the
    # robot's side, close enough that the robot and the operator's upper
    # body fill the view.
    meshcat.SetTransform("/Grid", RigidTransform(
        [0.0, 0.0, scenario.operator.floor_z]))
    meshcat.SetCameraPose(CAMERA_EYE, CAMERA_TARGET)
    for kinect in scenario.kinects:
        # Short frusta: where each sensor looks, not its 4.5 m range.
        starts, ends = frustum_segments(kinect.pose(),
                                        kinect.horizontal_fov_deg,
                                        kinect.vertical_fov_deg, depth=0.3)
        meshcat.SetLineSegments(f"{prefix}/kinects/{kinect.name}", starts,
                                ends, 1.5, Rgba(0.3, 0.3, 0.3, 1.0))
    # The zones as footprints on the table (a box would tint the robot).
    for name, zone, color in (
            ("collaborative", sequencer.zone, Rgba(0.95, 0.6, 0.1, 0.45)),
            ("pick", pick_zone(layout, scenario.task),
             Rgba(0.3, 0.7, 0.3, 0.45))):
        size = zone.high - zone.low
        centre = (zone.low + zone.high) / 2
        meshcat.SetObject(f"{prefix}/zones/{name}",
                          Box(size[0], size[1], 0.002), color)
        meshcat.SetTransform(f"{prefix}/zones/{name}",
                             RigidTransform([centre[0], centre[1], 0.001]))
    path = [segment.start for operation in sequencer.plan
            for segment in operation] + [sequencer.plan[-1][-1].end]
    meshcat.SetLine(f"{prefix}/planned_path", np.array(path).T, 1.5,
                    Rgba(0.2, 0.2, 0.8, 1.0))
    standing = operator.skeleton_at([0, -1, 0.0, 0], 0.0)
    drawer = builder.AddNamedSystem("meshcat_drawer",
                                    CellDrawer(meshcat, standing, prefix))
    builder.Connect(operator.GetOutputPort("skeleton"),
                    drawer.GetInputPort("skeleton"))
    builder.Connect(fusion.GetOutputPort("fused"),
                    drawer.GetInputPort("fused"))
    builder.Connect(controller.GetOutputPort("diagnostics"),
                    drawer.GetInputPort("diagnostics"))
    builder.Connect(station.GetOutputPort("tcp_pose"),
                    drawer.GetInputPort("tcp_pose"))
    return drawer
