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
#: Scene paths of the overlays.
REFERENCE_PATH, TRAIL_PATH, EE_TRACE_PATH, TARGET_PATH, TERRAIN_PATH = (
    "reference",
    "base_trail",
    "ee_trace",
    "arm_target",
    "terrain",
)


class MeshcatServer:
    """A meshcat server process owned by ssmm_pin.

    Its output goes to ``log_path``; ``zmq_url`` and ``web_url`` are read from it. The server
    picks free ports itself (a busy port moves it to the next one). ``stop()`` (also on context
    exit) terminates it by its process id.
    """

    def __init__(self, log_path: str | Path | None = None, timeout: float = 20.0):
        self.log_path = Path(log_path) if log_path else Path(tempfile.mkstemp(prefix="meshcat-", suffix=".log")[1])
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(
            [sys.executable, "-u", "-m", "meshcat.servers.zmqserver"],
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
            if zmq and web:
                self.zmq_url, self.web_url = zmq.group(1), web.group(1)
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


class RobotViewer:
    """The robot and overlays in a meshcat scene.

    Args:
        robot: the :class:`~ssmm_pin.model.Robot` to show (its URDF visuals).
        zmq_url: a running meshcat server (e.g. :attr:`MeshcatServer.zmq_url`).
        root: scene path of the robot (its links are under ``<root>/visuals/<link>_<k>``).
    """

    def __init__(self, robot, zmq_url: str, root: str = "ssmm"):
        import meshcat
        from pinocchio.visualize import MeshcatVisualizer

        self.robot = robot
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its own URL banner
            self.vis = meshcat.Visualizer(zmq_url=zmq_url)
        self.visual_model = _visual_model(robot)
        self.viz = MeshcatVisualizer(robot.model, self.visual_model, self.visual_model)
        self.viz.initViewer(viewer=self.vis)
        self.viz.loadViewerModel(rootNodeName=root)
        self.root = root

    @property
    def link_nodes(self) -> list[str]:
        """Scene names of the robot's visual geometries."""
        return [g.name for g in self.visual_model.geometryObjects]

    def show(self, q: np.ndarray) -> None:
        """Display the configuration ``q``."""
        self.viz.display(q)

    def add_line(self, name: str, points: np.ndarray, color: int) -> None:
        """A polyline through ``points`` (n, 3) [m]."""
        import meshcat.geometry as g

        pts = np.asarray(points, dtype=np.float32).T
        self.vis[name].set_object(g.Line(g.PointsGeometry(pts), g.LineBasicMaterial(color=color, linewidth=2)))

    def add_reference(self, x: np.ndarray, y: np.ndarray, z: float = 0.01) -> None:
        """The base reference path as a line on the ground."""
        self.add_line(REFERENCE_PATH, np.column_stack([x, y, np.full(len(x), z)]), 0x222222)

    def add_terrain(self, terrain) -> None:
        """Terrain patches as flat boxes coloured by friction (red: slippery, green: grippy)."""
        import meshcat.geometry as g
        import meshcat.transformations as tf

        for k, patch in enumerate(terrain.patches):
            shade = float(np.clip(patch.mu / 0.9, 0, 1))
            color = (int(255 * (1 - shade)) << 16) | (int(200 * shade) << 8) | 40
            node = self.vis[f"{TERRAIN_PATH}/{k}_{patch.surface}"]
            node.set_object(
                g.Box([patch.size[0], patch.size[1], 0.004]),
                g.MeshLambertMaterial(color=color, opacity=0.6, transparent=True),
            )
            node.set_transform(tf.translation_matrix([patch.center[0], patch.center[1], 0.002]))

    def animate(self, result, fps: float = DEFAULT_FPS) -> int:
        """Load a recorded run as an animation (subsampled to ``fps``); returns the frame count.

        Adds the reference, the base trail, the end-effector trace and a moving arm target.
        """
        import meshcat.animation as anim_mod
        import meshcat.geometry as g
        import meshcat.transformations as tf

        t = result["t"]
        period = float(t[1] - t[0]) if len(t) > 1 else 1.0
        stride = max(1, int(round(1.0 / (fps * period))))
        idx = np.arange(0, len(t), stride)
        pose = result["base_pose"]
        self.add_reference(result["ref_x"], result["ref_y"])
        self.add_line(TRAIL_PATH, np.column_stack([pose[idx, 0], pose[idx, 1], np.full(len(idx), 0.02)]), 0x1F77B4)
        self.add_line(EE_TRACE_PATH, result["ee"][idx], 0x2CA02C)
        self.vis[TARGET_PATH].set_object(g.Sphere(0.01), g.MeshLambertMaterial(color=0xD62728))
        targets = self._targets(result)
        anim = anim_mod.Animation(default_framerate=fps)
        viewer = self.viz.viewer
        try:
            for frame_no, k in enumerate(idx):
                with anim.at_frame(self.vis, frame_no) as frame:
                    self.viz.viewer = frame
                    self.viz.display(result["q"][k])
                    frame[TARGET_PATH].set_transform(tf.translation_matrix(targets[k]))
        finally:
            self.viz.viewer = viewer
        self.vis.set_animation(anim, play=True, repetitions=1000)
        return len(idx)

    def _targets(self, result) -> np.ndarray:
        """World position of the arm's target at each instant (forward kinematics of the joint reference)."""
        r = self.robot
        out = np.zeros((len(result["t"]), 3))
        for k, (q, arm) in enumerate(zip(result["q"], result["ref_arm"])):
            qt = q.copy()
            qt[r.arm_idx_q] = arm
            out[k] = r.frame_position(qt)
        return out

    def static_html(self) -> str:
        """The scene as a self-contained HTML page (three.js and geometry inlined)."""
        return self.vis.static_html()


def write_html(result, robot, path: str | Path, fps: float = DEFAULT_FPS, terrain=None) -> Path:
    """Write a self-contained animation page of ``result`` to ``path`` (temporary file, then rename).

    Starts and stops its own meshcat server.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with MeshcatServer() as server:
        viewer = RobotViewer(robot, server.zmq_url)
        if terrain is not None:
            viewer.add_terrain(terrain)
        viewer.animate(result, fps)
        html = viewer.static_html()
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(html)
    tmp.replace(path)
    return path
