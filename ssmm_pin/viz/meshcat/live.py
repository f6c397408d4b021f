"""The live view: the managed server with ssmm_pin's page, and runs shown while they compute."""

from __future__ import annotations

import contextlib
import io
import tempfile
import time
from pathlib import Path

import numpy as np

from ssmm_pin.errors import ViewerError
from ssmm_pin.viz.meshcat.meshes import MeshTable
from ssmm_pin.viz.meshcat.pages import CAMERA_OFFSET, live_page, page_config
from ssmm_pin.viz.meshcat.process import MeshcatServer
from ssmm_pin.viz.meshcat.robot import RobotViewer

#: Most updates per second of wall time of the live view (``ssmm-pin run --view``).
LIVE_RATE = 10.0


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

    def set_page(self, config: dict, meshes: MeshTable | None = None) -> None:
        """The robots, path box and camera of the page, and the light meshes its robots use."""
        from ssmm_pin.files import write_text_atomic

        write_text_atomic(self.page_path, live_page(config, meshes))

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
    (:func:`~ssmm_pin.closed_loop.runner.run`).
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
        meshes = MeshTable()
        self.viewers = {
            name: RobotViewer(robot, vis=vis, root=name, color=color, label=label, meshes=meshes)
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
        server.set_page(page_config(self.viewers, reference_xy, follow=True), meshes)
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
