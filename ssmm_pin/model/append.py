"""The SSMM with another arm built by ``pinocchio.appendModel`` (the base without its 3R arm,
plus the arm's model with its locked joints removed), the second route to the robot that
:func:`~ssmm_pin.model.arms.compose_urdf` writes as one URDF: the two give the same model up to
the order of the joints."""

from __future__ import annotations

import copy
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import pinocchio as pin
import yourdfpy

from ssmm_pin.model.arms import DEFAULT_MOUNT, PAPER_ARM, arm_urdf_path, load_arm, rpy_matrix
from ssmm_pin.model.build import DEFAULT_ARM_ARMATURE, GRAVITY, set_armature_and_gravity
from ssmm_pin.model.urdf import default_urdf_path

if TYPE_CHECKING:
    from collections.abc import Sequence

__all__ = ["append_arm_model"]


def append_arm_model(
    arm: str | Path,
    mount: Sequence[float] = DEFAULT_MOUNT,
    lock: dict[str, float] | None = None,
    armature: float = DEFAULT_ARM_ARMATURE,
    gravity: float = GRAVITY,
) -> pin.Model:
    """The same robot built with ``pinocchio.appendModel`` (base without its 3R arm + the arm model
    with its locked joints removed by ``buildReducedModel``). Returns a ``pinocchio.Model``."""
    base = yourdfpy.URDF.load(str(default_urdf_path()), load_meshes=False, build_scene_graph=False)
    robot = copy.deepcopy(base.robot)
    robot.links = [link for link in robot.links if link.name not in PAPER_ARM["links"]]
    robot.joints = [j for j in robot.joints if j.name not in PAPER_ARM["joints"]]
    with tempfile.TemporaryDirectory() as tmp:
        base_path = Path(tmp) / "base.urdf"
        yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False).write_xml_file(str(base_path))
        base_model = pin.buildModelFromUrdf(str(base_path))
    path, _ = arm_urdf_path(arm)
    arm_model = pin.buildModelFromUrdf(str(path))
    _, _, _, _, locked = load_arm(arm, lock)
    lock = dict(lock or {})
    q_lock = pin.neutral(arm_model)
    ids = []
    for name in locked:
        jid = arm_model.getJointId(name)
        if jid < arm_model.njoints:
            q_lock[arm_model.joints[jid].idx_q] = lock.get(name, 0.0)
            ids.append(jid)
    arm_model = pin.buildReducedModel(arm_model, ids, q_lock) if ids else arm_model
    taken = {f.name for f in base_model.frames}
    bodies = {f.name for f in arm_model.frames if f.type == pin.FrameType.BODY}
    for i in range(1, len(arm_model.frames)):  # same renaming rule as compose_urdf
        f = arm_model.frames[i]
        if f.name in taken:
            f.name = f"arm_{f.name}"
        if f.type == pin.FrameType.FIXED_JOINT and f.name in bodies:  # z1: joint and link 'gripperStator'
            f.name = f"{f.name}_joint"
        arm_model.frames[i] = f
    for jid in range(1, arm_model.njoints):
        if arm_model.names[jid] in taken:
            arm_model.names[jid] = f"arm_{arm_model.names[jid]}"
    fid = base_model.getFrameId("base_link", pin.FrameType.BODY)
    T = rpy_matrix(mount)
    model = pin.appendModel(base_model, arm_model, fid, pin.SE3(T[:3, :3], T[:3, 3]))
    return set_armature_and_gravity(model, armature, gravity)
