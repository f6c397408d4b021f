"""HTML pages of a meshcat scene with ssmm_pin's camera, minimap and legend (``view.js``): a
self-contained animation page, and the live view's page."""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np

from ssmm_pin.errors import ViewerError
from ssmm_pin.viz.meshcat.animation import DEFAULT_FPS, animate_scene
from ssmm_pin.viz.meshcat.meshes import MeshTable
from ssmm_pin.viz.meshcat.process import MeshcatServer
from ssmm_pin.viz.meshcat.robot import RobotViewer

#: Where the camera sits relative to the robot it follows (world axes) [m]: behind-left and
#: above, so the robot stays readable in the window whatever its heading (the page's minimap
#: shows the whole path).
CAMERA_OFFSET = (-1.25, -1.25, 1.05)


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


#: Where a meshcat page creates its viewer (the light meshes' script goes before it).
_VIEWER_SCRIPT = re.compile(r"<script>\s*var viewer = new MeshCat\.Viewer\(")


#: What every page of ours carries (before its ``</body>``): how ``view --html`` tells a page it
#: may replace from a user's file.
PAGE_MARK = "<!-- ssmm-pin page -->"


def is_page(path: str | Path) -> bool:
    """Whether ``path`` is a page :func:`write_html` wrote (its end holds :data:`PAGE_MARK`)."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            f.seek(max(0, path.stat().st_size - 65536))
            return PAGE_MARK.encode() in f.read()
    except OSError:
        return False


def with_view(html: str, config: dict, meshes: MeshTable | None = None) -> str:
    """A meshcat page (static or live) with :func:`view_script` before its ``</body>`` and, with
    ``meshes``, their script before meshcat's viewer is created (the robots' placeholders are
    filled as meshcat sets them)."""
    cut = html.rfind("</body>")
    if cut < 0:
        raise ViewerError("not a meshcat page: no </body>")
    html = html[:cut] + view_script(config) + PAGE_MARK + html[cut:]
    if meshes is None:
        return html
    found = _VIEWER_SCRIPT.search(html)
    if found is None:
        raise ViewerError("not a meshcat page: no script that creates its viewer")
    return html[: found.start()] + meshes.script() + html[found.start() :]


def write_html(
    results,
    robot,
    path: str | Path,
    fps: float = DEFAULT_FPS,
    terrain=None,
    follow: bool = True,
    light: bool = True,
) -> Path:
    """Write a self-contained animation page to ``path`` (temporary file, then rename): one run
    (a :class:`~ssmm_pin.closed_loop.Result`, the robot in its URDF colours) or several on the
    same path (a dict controller -> Result: one robot per controller, coloured as in the
    figures, with a legend to show or hide each and to choose the one drawn solid, the others
    being translucent ghosts). The camera follows the robot(s) (a control in the page, key F);
    a minimap shows the whole path. ``light``: the meshes decimated and each embedded once
    (:mod:`~ssmm_pin.viz.meshcat.meshes`); False: every robot's mesh files as they are. Starts
    and stops its own meshcat server.
    """
    import meshcat

    from ssmm_pin.viz.style import color_of, label_of

    single = not isinstance(results, dict)
    runs = {"ssmm": results} if single else dict(results)
    if not runs:
        raise ViewerError("write_html: no run to show")
    with MeshcatServer() as server:
        with contextlib.redirect_stdout(io.StringIO()):
            vis = meshcat.Visualizer(zmq_url=server.zmq_url)
        viewers = {}
        meshes = MeshTable() if light else None
        for name, res in runs.items():
            ctrl = res.metadata.get("controller", name) if single else name
            color = None if single else color_of(name)
            viewers[name] = RobotViewer(robot, vis=vis, root=name, color=color, label=label_of(ctrl), meshes=meshes)
        first = next(iter(runs.values()))
        if terrain is not None:
            viewers[next(iter(viewers))].add_terrain(terrain, first)
        animate_scene({n: (viewers[n], runs[n]) for n in runs}, fps)
        html = vis.static_html()
    config = page_config(viewers, np.column_stack([first["ref_x"], first["ref_y"]]), follow)
    from ssmm_pin.files import write_text_atomic

    return write_text_atomic(path, with_view(html, config, meshes))


def live_page(config: dict, meshes: MeshTable | None = None) -> str:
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
    return with_view(page, config, meshes)
