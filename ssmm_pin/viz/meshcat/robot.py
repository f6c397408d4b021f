"""One robot and its overlays in a meshcat scene: the robot from its URDF through Pinocchio's
``MeshcatVisualizer``, the reference, terrain, trails, targets, a MuJoCo run's 3D pose."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ssmm_pin.errors import ViewerError
from ssmm_pin.viz.meshcat.animation import DEFAULT_FPS, animate_scene
from ssmm_pin.viz.meshcat.scene import (
    COMMIT_PROPERTY,
    EE_TRACE_PATH,
    HEIGHTS_NODE,
    REFERENCE_PATH,
    SPOKES_PATH,
    TARGET_PATH,
    TERRAIN_PATH,
    TRAIL_PATH,
)

if TYPE_CHECKING:
    import meshcat.animation
    import pinocchio as pin

    from ssmm_pin.model.robot import Robot
    from ssmm_pin.plant.terrain import Terrain
    from ssmm_pin.viz.figures import RunLike
    from ssmm_pin.viz.meshcat.meshes import MeshTable


def _visual_model(robot: Robot) -> pin.GeometryModel:
    import pinocchio as pin

    return pin.buildGeomFromUrdf(
        robot.model, str(robot.urdf_path), pin.GeometryType.VISUAL, package_dirs=[str(Path(robot.urdf_path).parent)]
    )


def _page_visualizer():
    """pinocchio's ``MeshcatVisualizer`` whose mesh files become placeholders of a
    :class:`~ssmm_pin.viz.meshcat.meshes.MeshTable` (when it has one)."""
    from pinocchio.visualize import MeshcatVisualizer

    from ssmm_pin.viz.meshcat.meshes import placeholder

    class PageVisualizer(MeshcatVisualizer):
        meshes = None  # a MeshTable, or None: the files as they are
        visual_color = None  # the robot's one colour (RGBA in 0..1), or None

        def loadMeshFromFile(self, geometry_object: pin.GeometryObject):
            key = None if self.meshes is None else self.meshes.add(geometry_object.meshPath)
            if key is None:
                return super().loadMeshFromFile(geometry_object)
            # as meshcat draws them: a Collada file in its own materials (meshcat's loader
            # ignores the material pinocchio sends with it), other files in the URDF's colour
            if Path(geometry_object.meshPath).suffix.lower() == ".dae":
                return placeholder(key, None)
            rgba = self.visual_color if self.visual_color is not None else geometry_object.meshColor
            color = int(rgba[0] * 255) * 256**2 + int(rgba[1] * 255) * 256 + int(rgba[2] * 255)
            return placeholder(key, {"color": color, "opacity": float(rgba[3])})

    return PageVisualizer


def _hex(color: str) -> int:
    """A matplotlib colour as 0xRRGGBB."""
    from matplotlib.colors import to_hex

    return int(to_hex(color)[1:], 16)


class RobotViewer:
    """One robot and its overlays in a meshcat scene.

    Args:
        robot: the :class:`~ssmm_pin.model.Robot` to show (its URDF visuals).
        zmq_url: a running meshcat server (e.g. :attr:`~ssmm_pin.viz.meshcat.process.MeshcatServer.zmq_url`); or
        vis: a ``meshcat.Visualizer`` shared with other robots (one scene, one animation).
        root: scene path of the robot: its links are under ``<root>/visuals/<link>_<k>``, its
            trail, end-effector trace and arm target under ``<root>/``.
        color: one colour for all its links (a matplotlib colour; default: the URDF's materials).
        label: its name in the page's legend.
        meshes: a :class:`~ssmm_pin.viz.meshcat.meshes.MeshTable`: the links' mesh files are sent
            as its light meshes (the page must carry its script, see
            :func:`~ssmm_pin.viz.meshcat.pages.with_view`); None: the files as they are.
    """

    def __init__(
        self,
        robot: Robot,
        zmq_url: str | None = None,
        root: str = "ssmm",
        vis: meshcat.Visualizer | None = None,
        color: str | None = None,
        label: str = "",
        meshes: MeshTable | None = None,
    ):
        import meshcat

        if vis is None:
            if zmq_url is None:
                raise ViewerError("RobotViewer: give zmq_url (a running meshcat server) or vis (a shared scene)")
            with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its own URL banner
                vis = meshcat.Visualizer(zmq_url=zmq_url)
        self.robot, self.vis, self.root, self.color = robot, vis, root, color
        self.label = label or root
        self.meshes = meshes
        self.visual_model = _visual_model(robot)
        # no collision model: the view never shows it, and it would double the scene
        self.viz = _page_visualizer()(robot.model, None, self.visual_model)
        self.viz.initViewer(viewer=self.vis)
        rgba = None
        if color is not None:
            from matplotlib.colors import to_rgba

            rgba = list(to_rgba(color))
        self.viz.meshes, self.viz.visual_color = meshes, rgba
        self.viz.loadViewerModel(rootNodeName=root, visual_color=rgba)
        self._trail: list[np.ndarray] = []

    @property
    def link_nodes(self) -> list[str]:
        """Scene names of the robot's visual geometries."""
        return [g.name for g in self.visual_model.geometryObjects]

    @property
    def base_node(self) -> str:
        """Scene path of the base's visual (what the camera follows)."""
        base = self.robot.model.getFrameId("base_link")
        name = next((g.name for g in self.visual_model.geometryObjects if g.parentFrame == base), self.link_nodes[0])
        return f"meshcat/{self.root}/visuals/{name}"

    def page_entry(self, name: str) -> dict:
        """This robot in the page's legend and camera (see ``view.js``).

        Returns:
            The entry, JSON-able.
        """
        from matplotlib.colors import to_hex

        return {
            "name": name,
            "label": self.label,
            "color": to_hex(self.color if self.color is not None else "tab:red"),
            "root": f"meshcat/{self.root}",
            "base": self.base_node,
            "extras": [],
        }

    def show(self, q: np.ndarray) -> None:
        """Display the configuration ``q``."""
        self.viz.display(q)

    def add_line(self, name: str, points: np.ndarray, color: int) -> None:
        """A polyline through ``points`` (n, 3) [m] at the scene path ``name``."""
        import meshcat.geometry as g

        pts = np.asarray(points, dtype=np.float32).T
        self.vis[name].set_object(g.Line(g.PointsGeometry(pts), g.LineBasicMaterial(color=color, linewidth=2)))

    def add_reference(self, x: np.ndarray, y: np.ndarray, z: float = 0.01) -> None:
        """The base reference path as a line on the ground (shared by every robot of the scene)."""
        self.add_line(REFERENCE_PATH, np.column_stack([x, y, np.full(len(x), z)]), 0x222222)

    def add_terrain(self, terrain: Terrain, result: RunLike | None = None) -> None:
        """Terrain patches as flat boxes coloured by friction (red: slippery, green: grippy);
        and a rough terrain's heights as a mesh over where ``result``'s robot drove."""
        import meshcat.geometry as g
        import meshcat.transformations as tf

        if terrain.rough_amplitude > 0 and result is not None:
            self.add_heights(terrain, result)
        for k, patch in enumerate(terrain.patches):
            shade = float(np.clip(patch.mu / 0.9, 0, 1))
            color = (int(255 * (1 - shade)) << 16) | (int(200 * shade) << 8) | 40
            node = self.vis[f"{TERRAIN_PATH}/{k}_{patch.surface}"]
            node.set_object(
                g.Box([patch.size[0], patch.size[1], 0.004]),
                g.MeshLambertMaterial(color=color, opacity=0.6, transparent=True),
            )
            node.set_transform(tf.translation_matrix([patch.center[0], patch.center[1], 0.002]))

    def add_heights(self, terrain: Terrain, result: RunLike, margin: float = 3.0, max_side: int = 200) -> None:
        """The rough terrain's heights as a mesh (shaded brown to green with height) over the
        box the robot covered on the ground (in the ground's frame: the slip moves it) plus
        ``margin`` [m], at most ``max_side`` x ``max_side`` vertices."""
        import meshcat.geometry as g

        pose = result["base_pose"][:, :2]
        ground = result.series.get("world_ground")
        if ground is not None:  # the robot's positions in the ground's own frame
            c, s = np.cos(ground[:, 2]), np.sin(ground[:, 2])
            d = pose - ground[:, :2]
            pose = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
        lo, hi = pose.min(axis=0) - margin, pose.max(axis=0) + margin
        n = int(np.clip(np.ceil(np.max(hi - lo) / terrain.rough_cell), 2, max_side))
        X, Y = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
        Z = terrain.height(X, Y)
        vertices = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]).astype(np.float32)
        k = np.arange(n * n).reshape(n, n)[:-1, :-1].ravel()
        faces = np.concatenate([np.column_stack([k, k + 1, k + n]), np.column_stack([k + 1, k + n + 1, k + n])])
        shade = ((Z - Z.min()) / max(np.ptp(Z), 1e-9)).ravel()[:, None]
        color = ((1 - shade) * np.array([0.45, 0.35, 0.25]) + shade * np.array([0.45, 0.6, 0.3])).astype(np.float32)
        self.vis[f"{TERRAIN_PATH}/{HEIGHTS_NODE}"].set_object(
            g.TriangularMeshGeometry(vertices, faces.astype(np.uint32), color=color),
            g.MeshLambertMaterial(vertexColors=True),
        )

    def trail_color(self) -> int:
        """The colour of this robot's trail: its own, else matplotlib's first.

        Returns:
            The colour as ``0xRRGGBB``.
        """
        return _hex(self.color) if self.color is not None else 0x1F77B4

    def add_overlays(self, result: RunLike, idx: np.ndarray) -> None:
        """The run's base trail and end-effector trace at the frames ``idx``, and the arm target."""
        import meshcat.geometry as g

        pose = result["base_pose"]
        trail = np.column_stack([pose[idx, 0], pose[idx, 1], np.full(len(idx), 0.02)])
        self.add_line(f"{self.root}/{TRAIL_PATH}", trail, self.trail_color())
        self.add_line(f"{self.root}/{EE_TRACE_PATH}", result["ee"][idx], 0x2CA02C)
        self.vis[f"{self.root}/{TARGET_PATH}"].set_object(g.Sphere(0.01), g.MeshLambertMaterial(color=0xD62728))

    def display_in(
        self,
        frame: meshcat.animation.AnimationFrameVisualizer,
        q: np.ndarray,
        target: np.ndarray | None = None,
        body: np.ndarray | None = None,
        wheel_angle: np.ndarray | None = None,
    ) -> None:
        """Display ``q`` (and the arm target) in an animation frame; with ``body`` (the base's
        3D position [m] and quaternion w, x, y, z) and ``wheel_angle`` [rad] of a MuJoCo run, the
        base pitches, rolls and bounces as it did, and the wheels turn."""
        import meshcat.transformations as tf

        viewer = self.viz.viewer
        try:
            self.viz.viewer = frame
            if body is None:
                self.viz.display(q)
            else:
                self._display_3d(q, np.asarray(body, dtype=float), wheel_angle)
        finally:
            self.viz.viewer = viewer
        if target is not None:
            frame[f"{self.root}/{TARGET_PATH}"].set_transform(tf.translation_matrix(target))

    def _display_3d(self, q: np.ndarray, body: np.ndarray, wheel_angle: np.ndarray | None) -> None:
        """The geometry placements of ``q``, moved rigidly from the planar base pose to the true
        3D one, each wheel's turned about its axle (a spoke shows it: a cylinder looks the same
        at every angle)."""
        import pinocchio as pin
        from pinocchio.visualize.meshcat_visualizer import applyScalingOnHomegeneousTransform

        from ssmm_pin.dynamics.contact import WHEELS

        viz, model = self.viz, self.robot.model
        pin.forwardKinematics(model, viz.data, q)
        pin.updateFramePlacements(model, viz.data)
        pin.updateGeometryPlacements(model, viz.data, viz.visual_model, viz.visual_data)
        planar = viz.data.oMf[model.getFrameId("base_link")]
        w, x, y, z = body[3:7]
        true = pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), body[:3])
        move = true * planar.inverse()
        wheel_frames = {model.getFrameId(f"wheel_{n}_link"): k for k, n in enumerate(WHEELS)}
        for k, visual in enumerate(viz.visual_model.geometryObjects):
            M = viz.visual_data.oMg[k]
            if wheel_angle is not None and visual.parentFrame in wheel_frames:
                oMf = viz.data.oMf[visual.parentFrame]
                spin = pin.SE3(pin.utils.rotate("y", float(wheel_angle[wheel_frames[visual.parentFrame]])), np.zeros(3))
                M = oMf * spin * oMf.inverse() * M
            T = applyScalingOnHomegeneousTransform((move * M).homogeneous, visual.meshScale)
            viz.viewer[viz.getViewerNodeName(visual, pin.GeometryType.VISUAL)].set_transform(T)
        if wheel_angle is None:
            return
        for k, n in enumerate(WHEELS):
            fid = model.getFrameId(f"wheel_{n}_link")
            spin = pin.SE3(pin.utils.rotate("y", float(wheel_angle[k])), np.zeros(3))
            viz.viewer[f"{self.root}/{SPOKES_PATH}/{n}"].set_transform((move * viz.data.oMf[fid] * spin).homogeneous)

    def add_spokes(self) -> None:
        """A light bar across each wheel's face, so a replay shows the wheels turning."""
        import meshcat.geometry as g

        from ssmm_pin.dynamics.contact import WHEELS

        for n in WHEELS:
            self.vis[f"{self.root}/{SPOKES_PATH}/{n}"].set_object(
                g.Box([0.17, 0.065, 0.025]), g.MeshLambertMaterial(color=0xDDDDDD)
            )

    def animate(self, result: RunLike, fps: float = DEFAULT_FPS) -> int:
        """Load a recorded run as an animation (subsampled to ``fps``); returns the frame count.

        Adds the reference, the base trail, the end-effector trace and a moving arm target.

        Returns:
            The number of frames.
        """
        return animate_scene({self.root: (self, result)}, fps)

    def live_update(self, q: np.ndarray, trail_point: np.ndarray | None = None) -> None:
        """Show ``q`` now and extend the base trail (the live view).

        ``display`` sends one transform per link; the update ends with a commit
        (:data:`COMMIT_PROPERTY` on ``<root>/commit``) until which the page holds them, so that it
        never draws a robot half at its new pose (a wheel half a metre from its axle: the runs
        outpace the view's updates, and a loaded machine spreads one update's messages).
        """
        self.viz.display(q)
        self._commits = getattr(self, "_commits", 0) + 1
        self.vis[f"{self.root}/commit"].set_property(COMMIT_PROPERTY, self._commits)
        if trail_point is not None:
            self._trail.append(np.asarray(trail_point, dtype=float))
            if len(self._trail) > 1:
                self.add_line(f"{self.root}/{TRAIL_PATH}", np.array(self._trail), self.trail_color())

    def static_html(self) -> str:
        """The scene as a self-contained HTML page (three.js and geometry inlined).

        Returns:
            The HTML text.
        """
        return self.vis.static_html()
