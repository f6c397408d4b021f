"""An SSMM URDF -> a checked ``pinocchio.Model`` with its armature and gravity -> a
:class:`~ssmm_pin.model.robot.Robot` (the URDF as it is; another arm is composed by
:mod:`ssmm_pin.model.loading`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from ssmm_pin.errors import SsmmError, UrdfParseError
from ssmm_pin.model.robot import Robot
from ssmm_pin.model.urdf import BASE_JOINT_NAMES, check_base_joints, check_inertials, read_urdf
from ssmm_pin.paper import GRAVITY

__all__ = [
    "DEFAULT_ARM_ARMATURE",
    "DEFAULT_EE_FRAME",
    "GRAVITY",
    "build_model",
    "robot_from_urdf",
    "set_armature_and_gravity",
]

#: Reflected motor inertia added to every arm joint [kg m^2], that of a rotor of 1e-5 kg m^2
#: behind a 100:1 gearbox (1e-5 * 100^2). Without it the Table 3 arm (joint inertias ~0.005 kg m^2) is too
#: stiff for a 50 ms shooting interval (see docs/concepts/robot.md, "The arm is stiff").
DEFAULT_ARM_ARMATURE = 0.1
#: Name of the end-effector frame of the paper's SSMM.
DEFAULT_EE_FRAME = "end_effector"


def set_armature_and_gravity(model: pin.Model, armature: float, gravity: float) -> pin.Model:
    """Set ``model``'s gravity to ``gravity`` [m/s^2] (along -z) and the reflected motor inertia
    ``armature`` [kg m^2] on every joint but the base's (the one place both are applied).

    Returns:
        ``model`` itself, changed in place.
    """
    model.gravity.linear = np.array([0.0, 0.0, -gravity])
    for jid, name in enumerate(model.names):
        if jid > 0 and name not in BASE_JOINT_NAMES:
            j = model.joints[jid]
            model.armature[j.idx_v : j.idx_v + j.nv] = armature
    return model


def build_model(urdf_path: Path, armature: float, gravity: float) -> pin.Model:
    """Parse and check a URDF into a Pinocchio model (and its visual model)."""
    root = read_urdf(urdf_path)
    check_base_joints(root, urdf_path)
    check_inertials(root, urdf_path)
    try:
        model = pin.buildModelFromUrdf(str(urdf_path))
    except (RuntimeError, ValueError) as exc:
        raise UrdfParseError(f"{urdf_path}: Pinocchio cannot build a model: {exc}") from exc
    return set_armature_and_gravity(model, armature, gravity)


def robot_from_urdf(
    path: Path, armature: float = DEFAULT_ARM_ARMATURE, ee_frame: str = DEFAULT_EE_FRAME, gravity: float = GRAVITY
) -> Robot:
    """The :class:`Robot` of the SSMM URDF at ``path`` (arguments as
    :func:`~ssmm_pin.model.loading.load_robot`'s).

    Returns:
        The robot, with its Pinocchio model with the armature and gravity set, its frames and its
        skid-steer input map.

    Raises:
        SsmmError: a negative or non-finite armature; the errors of :func:`build_model` and
            :class:`Robot`.
    """
    if armature < 0 or not np.isfinite(armature):
        raise SsmmError(f"armature must be a finite value >= 0 kg m^2, got {armature}")
    path = Path(path)
    model = build_model(path, armature, gravity)
    return Robot(model, path, ee_frame)
