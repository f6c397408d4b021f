"""Browser 3D view with meshcat: a managed server, the robot from its URDF through Pinocchio's
``MeshcatVisualizer``, recorded runs as animations, self-contained HTML pages.

meshcat is imported lazily: importing this module starts nothing.

The meshcat 0.3.2 server that ``meshcat.Visualizer()`` spawns itself pipes its output and never
reads it; after ~64 KB of tracebacks (one per browser tab that disconnects) it blocks and every
HTTP request hangs. :class:`MeshcatServer` starts the server with its output going to a log
file instead, and stops it by its process id.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ssmm_pin.errors import ViewerError

#: Default frame rate of recorded animations [frames/s].
DEFAULT_FPS = 10.0
#: Most updates per second of wall time of the live view (``ssmm-pin run --view``).
LIVE_RATE = 10.0
#: Where the camera sits relative to the robot it follows (world axes) [m]: behind-left and
#: above, ~2 m away, so the robot covers 0.6-3 % of the window whatever its heading (the page's
#: minimap shows the whole path).
CAMERA_OFFSET = (-1.25, -1.25, 1.05)
#: The property that ends one live update of a robot (``view.js`` applies its transforms then).
COMMIT_PROPERTY = "ssmm_commit"
#: Scene paths of the overlays.
REFERENCE_PATH, TRAIL_PATH, EE_TRACE_PATH, TARGET_PATH, TERRAIN_PATH, SPOKES_PATH = (
    "reference",
    "base_trail",
    "ee_trace",
    "arm_target",
    "terrain",
    "wheel_spokes",
)
#: The rough terrain's mesh, under TERRAIN_PATH (the slip moves it in a MuJoCo run's replay).
HEIGHTS_NODE = "heights"


class MeshcatServer:
    """A meshcat server process owned by ssmm_pin.

    Its output goes to ``log_path``; ``zmq_url`` and ``web_url`` are read from it. The server
    picks free ports itself (a busy port moves it to the next one). With ``page``, it also serves
    that HTML file at ``page_url`` (:mod:`ssmm_pin.viz.meshcat_server`). ``stop()`` (also on
    context exit) terminates it by its process id.
    """

    def __init__(self, log_path: str | Path | None = None, timeout: float = 20.0, page: str | Path | None = None):
        self.log_path = Path(log_path) if log_path else Path(tempfile.mkstemp(prefix="meshcat-", suffix=".log")[1])
        self._log = open(self.log_path, "w")
        self.page_url = None
        command = [sys.executable, "-u", "-m", "meshcat.servers.zmqserver"]
        if page is not None:  # the same server also serves ssmm_pin's page (same origin as the websocket)
            command = [sys.executable, "-u", "-m", "ssmm_pin.viz.meshcat_server", "--page", str(page)]
        self.proc = subprocess.Popen(
            command,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        self.zmq_url = self.web_url = None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            text = self.log_path.read_text()
            zmq = re.search(r"zmq_url=(\S+)", text)
            web = re.search(r"web_url=(\S+)", text)
            page_url = re.search(r"page_url=(\S+)", text)
            if zmq and web and (page is None or page_url):
                self.zmq_url, self.web_url = zmq.group(1), web.group(1)
                self.page_url = page_url.group(1) if page_url else None
                break
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        if self.zmq_url is None:
            self.stop()
            raise ViewerError(f"meshcat server did not start within {timeout} s; its log: {self.log_path}")

    def stop(self) -> None:
        """Terminate the server (and its process group) if it runs."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
                self.proc.wait(timeout=5)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                os.killpg(self.proc.pid, signal.SIGKILL)
        self._log.close()

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _visual_model(robot):
    import pinocchio as pin

    return pin.buildGeomFromUrdf(
        robot.model, str(robot.urdf_path), pin.GeometryType.VISUAL, package_dirs=[str(Path(robot.urdf_path).parent)]
    )


def _hex(color) -> int:
    """A matplotlib colour as 0xRRGGBB."""
    from matplotlib.colors import to_hex

    return int(to_hex(color)[1:], 16)


class RobotViewer:
    """One robot and its overlays in a meshcat scene.

    Args:
        robot: the :class:`~ssmm_pin.model.Robot` to show (its URDF visuals).
        zmq_url: a running meshcat server (e.g. :attr:`MeshcatServer.zmq_url`); or
        vis: a ``meshcat.Visualizer`` shared with other robots (one scene, one animation).
        root: scene path of the robot: its links are under ``<root>/visuals/<link>_<k>``, its
            trail, end-effector trace and arm target under ``<root>/``.
        color: one colour for all its links (a matplotlib colour; default: the URDF's materials).
        label: its name in the page's legend.
    """

    def __init__(self, robot, zmq_url: str | None = None, root: str = "ssmm", vis=None, color=None, label: str = ""):
        import meshcat
        from pinocchio.visualize import MeshcatVisualizer

        if vis is None:
            if zmq_url is None:
                raise ViewerError("RobotViewer: give zmq_url (a running meshcat server) or vis (a shared scene)")
            with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its own URL banner
                vis = meshcat.Visualizer(zmq_url=zmq_url)
        self.robot, self.vis, self.root, self.color = robot, vis, root, color
        self.label = label or root
        self.visual_model = _visual_model(robot)
        self.viz = MeshcatVisualizer(robot.model, self.visual_model, self.visual_model)
        self.viz.initViewer(viewer=self.vis)
        rgba = None
        if color is not None:
            from matplotlib.colors import to_rgba

            rgba = list(to_rgba(color))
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
        """This robot in the page's legend and camera (see ``view.js``)."""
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

    def add_terrain(self, terrain, result=None) -> None:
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

    def add_heights(self, terrain, result, margin: float = 3.0, max_side: int = 200) -> None:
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
        return _hex(self.color) if self.color is not None else 0x1F77B4

    def add_overlays(self, result, idx: np.ndarray) -> None:
        """The run's base trail and end-effector trace at the frames ``idx``, and the arm target."""
        import meshcat.geometry as g

        pose = result["base_pose"]
        trail = np.column_stack([pose[idx, 0], pose[idx, 1], np.full(len(idx), 0.02)])
        self.add_line(f"{self.root}/{TRAIL_PATH}", trail, self.trail_color())
        self.add_line(f"{self.root}/{EE_TRACE_PATH}", result["ee"][idx], 0x2CA02C)
        self.vis[f"{self.root}/{TARGET_PATH}"].set_object(g.Sphere(0.01), g.MeshLambertMaterial(color=0xD62728))

    def display_in(
        self,
        frame,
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

        from ssmm_pin.plant.contact import WHEELS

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

        from ssmm_pin.plant.contact import WHEELS

        for n in WHEELS:
            self.vis[f"{self.root}/{SPOKES_PATH}/{n}"].set_object(
                g.Box([0.17, 0.065, 0.025]), g.MeshLambertMaterial(color=0xDDDDDD)
            )

    def animate(self, result, fps: float = DEFAULT_FPS) -> int:
        """Load a recorded run as an animation (subsampled to ``fps``); returns the frame count.

        Adds the reference, the base trail, the end-effector trace and a moving arm target.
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
        """The scene as a self-contained HTML page (three.js and geometry inlined)."""
        return self.vis.static_html()


def arm_targets(robot, result) -> np.ndarray:
    """World position of the arm's target at each instant of ``result`` [m]: the end effector at
    the measured base with the arm at its joint reference (on the manifold: continuous joints too)."""
    out = np.zeros((len(result["t"]), 3))
    for k, (q, arm) in enumerate(zip(result["q"], result["ref_arm"])):
        out[k] = robot.frame_position(robot.with_arm(q, arm))
    return out


def frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """The control instants shown at ``fps`` frames per second of simulated time."""
    period = float(t[1] - t[0]) if len(t) > 1 else 1.0
    return np.arange(0, len(t), max(1, int(round(1.0 / (fps * period)))))


def animate_scene(entries: dict, fps: float = DEFAULT_FPS) -> int:
    """One animation of several robots' runs in one scene (``entries``: name -> (RobotViewer,
    Result), all on the scene of the first viewer, same instants): reference, trails, traces,
    arm targets; returns the frame count."""
    import meshcat.animation as anim_mod
    import meshcat.transformations as tf

    viewers = [v for v, _ in entries.values()]
    first = next(iter(entries.values()))[1]
    vis = viewers[0].vis
    idx = frame_indices(first["t"], fps)
    viewers[0].add_reference(first["ref_x"], first["ref_y"])
    targets = []
    for viewer, res in entries.values():
        k_max = len(res["t"]) - 1
        viewer.add_overlays(res, np.minimum(idx, k_max))
        if "world_wheel_angle" in res.series:
            viewer.add_spokes()
        targets.append(arm_targets(viewer.robot, res))
    ground = first.series.get("world_ground")
    anim = anim_mod.Animation(default_framerate=fps)
    for frame_no, k in enumerate(idx):
        with anim.at_frame(vis, frame_no) as frame:
            for (viewer, res), tg in zip(entries.values(), targets):
                kk = min(k, len(res["t"]) - 1)
                body = res.series.get("world_body")  # a MuJoCo run: the 3D base and the wheels
                wheels = res.series.get("world_wheel_angle")
                viewer.display_in(
                    frame,
                    res["q"][kk],
                    tg[kk],
                    None if body is None else body[kk],
                    None if wheels is None else wheels[kk],
                )
            if ground is not None:  # the ground the slip carries (and its bumps with it)
                x, y, yaw = ground[min(k, len(ground) - 1)]
                frame[f"{TERRAIN_PATH}/{HEIGHTS_NODE}"].set_transform(
                    tf.translation_matrix([x, y, 0.0]) @ tf.rotation_matrix(yaw, [0, 0, 1])
                )
    vis.set_animation(anim, play=True, repetitions=1000)
    return len(idx)


def page_config(viewers: dict, path_xy: np.ndarray, follow: bool = True) -> dict:
    """The page's settings for ``view.js``: its robots (name -> RobotViewer), the path's box
    [m], the camera's offset from the robot [m] and whether it follows from the start."""
    path_xy = np.asarray(path_xy, dtype=float)
    lo, hi = path_xy.min(axis=0), path_xy.max(axis=0)
    return {
        "robots": [v.page_entry(name) for name, v in viewers.items()],
        "bbox": [float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])],
        "offset": list(CAMERA_OFFSET),
        "follow": bool(follow),
    }


def view_script(config: dict) -> str:
    """The ``<script>`` blocks that add ssmm_pin's camera, minimap and legend to a meshcat page."""
    js = (Path(__file__).with_name("view.js")).read_text()
    return f"<script>window.SSMM_VIEW = {json.dumps(config)};</script>\n<script>\n{js}\n</script>\n"


def with_view(html: str, config: dict) -> str:
    """A meshcat page (static or live) with :func:`view_script` before its ``</body>``."""
    cut = html.rfind("</body>")
    if cut < 0:
        raise ViewerError("not a meshcat page: no </body>")
    return html[:cut] + view_script(config) + html[cut:]


def write_html(results, robot, path: str | Path, fps: float = DEFAULT_FPS, terrain=None, follow: bool = True) -> Path:
    """Write a self-contained animation page to ``path`` (temporary file, then rename): one run
    (a :class:`~ssmm_pin.experiments.Result`, the robot in its URDF colours) or several on the
    same path (a dict controller -> Result: one robot per controller, coloured as in the
    figures, with a legend to show or hide each). The camera follows the robot(s) (a control in
    the page, key F); a minimap shows the whole path. Starts and stops its own meshcat server.
    """
    import meshcat

    from ssmm_pin.viz.style import COLORS, LABELS

    single = not isinstance(results, dict)
    runs = {"ssmm": results} if single else dict(results)
    if not runs:
        raise ViewerError("write_html: no run to show")
    with MeshcatServer() as server:
        with contextlib.redirect_stdout(io.StringIO()):
            vis = meshcat.Visualizer(zmq_url=server.zmq_url)
        viewers = {}
        for name, res in runs.items():
            ctrl = res.metadata.get("controller", name) if single else name
            color = None if single else COLORS.get(name, "tab:gray")
            viewers[name] = RobotViewer(robot, vis=vis, root=name, color=color, label=LABELS.get(ctrl, ctrl))
        first = next(iter(runs.values()))
        if terrain is not None:
            viewers[next(iter(viewers))].add_terrain(terrain, first)
        animate_scene({n: (viewers[n], runs[n]) for n in runs}, fps)
        html = vis.static_html()
    config = page_config(viewers, np.column_stack([first["ref_x"], first["ref_y"]]), follow)
    from ssmm_pin.files import write_text_atomic

    return write_text_atomic(path, with_view(html, config))


def live_page(config: dict) -> str:
    """A page that connects to the websocket of the meshcat server that serves it and shows its
    scene with ssmm_pin's camera, minimap and legend (the live view)."""
    import meshcat

    js = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()
    page = (
        "<!DOCTYPE html><html><head><meta charset=utf-8><title>ssmm_pin live view</title>"
        "<style>body{margin:0}#meshcat-pane{width:100vw;height:100vh;overflow:hidden}</style></head>"
        f'<body><div id="meshcat-pane"></div><script>{js}</script><script>'
        'var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));'
        "viewer.connect();</script></body></html>"
    )
    return with_view(page, config)


class ViewServer:
    """The managed meshcat server, also serving ssmm_pin's page of its scene.

    ``url`` is the page to open; ``zmq_url`` is where the scene is sent. ``set_page(config)``
    (re)writes the page's settings (read by the browsers that load it next). The server stops
    with :meth:`stop` (also on context exit).
    """

    def __init__(self, log_path: str | Path | None = None):
        self._dir = Path(tempfile.mkdtemp(prefix="ssmm-view-"))
        self.page_path = self._dir / "live.html"
        self.set_page({"robots": [], "bbox": [-1.0, -1.0, 1.0, 1.0], "offset": list(CAMERA_OFFSET), "follow": True})
        self.meshcat = MeshcatServer(log_path, page=self.page_path)
        self.zmq_url, self.url = self.meshcat.zmq_url, self.meshcat.page_url

    def set_page(self, config: dict) -> None:
        """The robots, path box and camera of the page."""
        from ssmm_pin.files import write_text_atomic

        write_text_atomic(self.page_path, live_page(config))

    def stop(self) -> None:
        self.meshcat.stop()
        import shutil

        shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> ViewServer:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


class LiveScene:
    """Runs shown while they compute, on a :class:`ViewServer`'s page: one robot per name
    (coloured, in the legend), the reference and the terrain; each robot's pose and trail are
    sent at most ``rate`` times per second of wall time.

    ``observer(name)`` is the runner's ``observer`` for that robot's run
    (:func:`~ssmm_pin.experiments.runner.run`).
    """

    def __init__(
        self,
        server: ViewServer,
        robot,
        reference_xy: np.ndarray,
        names: dict,
        rate: float = LIVE_RATE,
        terrain=None,
        q0: np.ndarray | None = None,
    ):
        import meshcat

        if not rate > 0:
            raise ViewerError(f"live view: rate must be > 0 updates/s, got {rate}")
        with contextlib.redirect_stdout(io.StringIO()):
            vis = meshcat.Visualizer(zmq_url=server.zmq_url)
        self.viewers = {
            name: RobotViewer(robot, vis=vis, root=name, color=color, label=label)
            for name, (color, label) in names.items()
        }
        first = next(iter(self.viewers.values()))
        reference_xy = np.asarray(reference_xy, dtype=float)
        first.add_reference(reference_xy[:, 0], reference_xy[:, 1])
        if terrain is not None:
            first.add_terrain(terrain)
        if q0 is not None:
            for viewer in self.viewers.values():
                viewer.show(q0)
        server.set_page(page_config(self.viewers, reference_xy, follow=True))
        self.period = 1.0 / rate
        self.updates = dict.fromkeys(self.viewers, 0)

    def observer(self, name: str):
        """The per-step callback of robot ``name``'s run."""
        viewer, last = self.viewers[name], [-float("inf")]

        def update(t: float, q: np.ndarray, pose) -> None:
            now = time.monotonic()
            if now - last[0] >= self.period:
                last[0] = now
                viewer.live_update(q, np.array([pose[0], pose[1], 0.02]))
                self.updates[name] += 1

        return update
