"""Parameter variants of an SSMM URDF, built as new models (never by mutating a shared one).

:func:`mismatched_robot` applies the model mismatch of section 6.3 with yourdfpy and loads the
edited URDF into a new :class:`~ssmm_pin.model.Robot`.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ssmm_pin.model.loading import load_robot
from ssmm_pin.model.robot import Robot

#: Section 6.3's model mismatch as relative changes of the controller's model, the one definition
#: (the keys and defaults of the scenarios' ``[mismatch]`` section come from here).
PAPER_MISMATCH = {"base_mass": 0.30, "arm_mass": 0.10, "base_inertia": 0.30, "link1_length": 0.35}


def mismatched_urdf(
    robot: Robot,
    out_path: Path,
    base_mass: float = PAPER_MISMATCH["base_mass"],
    arm_mass: float = PAPER_MISMATCH["arm_mass"],
    base_inertia: float = PAPER_MISMATCH["base_inertia"],
    link1_length: float = PAPER_MISMATCH["link1_length"],
) -> Path:
    """Write a copy of ``robot``'s URDF with relative parameter changes to ``out_path``.

    Args:
        base_mass: relative change of the base link's mass (0.30 = +30 %).
        arm_mass: relative change of every arm link's mass; their inertia tensors scale with it
            (same shape, heavier material).
        base_inertia: relative change of the base link's inertia tensor (the paper's J_b).
        link1_length: relative change of the first arm link's length: the offset from the first
            to the second arm joint and the first link's centre of mass scale with it.
    """
    import yourdfpy  # imported here: scenarios read PAPER_MISMATCH without loading trimesh

    urdf = yourdfpy.URDF.load(str(robot.urdf_path), load_meshes=False, build_scene_graph=False)
    base = urdf.link_map["base_link"]
    base.inertial.mass *= 1.0 + base_mass
    base.inertial.inertia = np.asarray(base.inertial.inertia) * (1.0 + base_inertia)
    arm_links = {urdf.joint_map[j].child for j in robot.arm_joint_names}
    for name in arm_links:
        inertial = urdf.link_map[name].inertial
        if inertial is not None:
            inertial.mass *= 1.0 + arm_mass
            inertial.inertia = np.asarray(inertial.inertia) * (1.0 + arm_mass)
    if len(robot.arm_joint_names) > 1:
        first = urdf.joint_map[robot.arm_joint_names[0]].child
        second = urdf.joint_map[robot.arm_joint_names[1]]
        second.origin = np.array(second.origin, dtype=float)
        second.origin[:3, 3] *= 1.0 + link1_length
        inertial = urdf.link_map[first].inertial
        if inertial is not None and inertial.origin is not None:
            inertial.origin = np.array(inertial.origin, dtype=float)
            inertial.origin[:3, 3] *= 1.0 + link1_length
    tmp = Path(tempfile.mkstemp(suffix=".urdf", dir=out_path.parent)[1])
    urdf.write_xml_file(str(tmp))
    tmp.replace(out_path)
    return out_path


def mismatched_robot(robot: Robot, folder: Path | None = None, **changes: float) -> Robot:
    """A new :class:`Robot` with the section 6.3 mismatch (see :func:`mismatched_urdf`).

    The edited URDF is written into ``folder`` (default: a new temporary folder) and kept there.
    """
    folder = Path(tempfile.mkdtemp(prefix="ssmm-mismatch-")) if folder is None else Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = mismatched_urdf(robot, folder / "mismatched.urdf", **changes)
    return load_robot(path, armature=float(robot.model.armature[robot.arm_idx_v[0]]), ee_frame=robot.ee_frame)
