"""Browser 3D view with meshcat: a managed server, the robot from its URDF through Pinocchio's
``MeshcatVisualizer``, recorded runs as animations, self-contained HTML pages, the live view.

meshcat is imported lazily: importing this package starts nothing.

- :mod:`~ssmm_pin.viz.meshcat.process`: the server process ssmm_pin owns (:class:`MeshcatServer`);
  :mod:`~ssmm_pin.viz.meshcat.page_server`: that server with ssmm_pin's page;
- :mod:`~ssmm_pin.viz.meshcat.robot`: one robot and its overlays in a scene (:class:`RobotViewer`);
- :mod:`~ssmm_pin.viz.meshcat.animation`: recorded runs as an animation (:func:`animate_scene`);
- :mod:`~ssmm_pin.viz.meshcat.meshes`: the pages' light meshes, decimated once and sent once
  (:class:`MeshTable`);
- :mod:`~ssmm_pin.viz.meshcat.pages`: the HTML pages with ``view.js`` (:func:`write_html`);
- :mod:`~ssmm_pin.viz.meshcat.live`: the live view (:class:`ViewServer`, :class:`LiveScene`).
"""

from ssmm_pin.viz.meshcat.animation import DEFAULT_FPS, animate_scene, arm_targets, frame_indices
from ssmm_pin.viz.meshcat.live import LIVE_RATE, LiveScene, ViewServer
from ssmm_pin.viz.meshcat.meshes import PAGE_FACES, MeshTable, page_mesh
from ssmm_pin.viz.meshcat.pages import (
    CAMERA_OFFSET,
    PAGE_MARK,
    is_page,
    live_page,
    page_config,
    view_script,
    with_view,
    write_html,
)
from ssmm_pin.viz.meshcat.process import MeshcatServer
from ssmm_pin.viz.meshcat.robot import RobotViewer
from ssmm_pin.viz.meshcat.scene import COMMIT_PROPERTY

__all__ = [
    "PAGE_MARK",
    "is_page",
    "CAMERA_OFFSET",
    "COMMIT_PROPERTY",
    "DEFAULT_FPS",
    "LIVE_RATE",
    "LiveScene",
    "MeshTable",
    "PAGE_FACES",
    "MeshcatServer",
    "RobotViewer",
    "ViewServer",
    "animate_scene",
    "arm_targets",
    "frame_indices",
    "live_page",
    "page_mesh",
    "page_config",
    "view_script",
    "with_view",
    "write_html",
]
