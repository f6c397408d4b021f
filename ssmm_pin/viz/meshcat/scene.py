"""Where things are in a meshcat scene of ssmm_pin (shared with ``view.js``)."""

from __future__ import annotations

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
