""":func:`load_robot`: an SSMM from its URDF, or the paper's base carrying another arm.

It sits above :mod:`ssmm_pin.model.build` (the :class:`~ssmm_pin.model.robot.Robot` of a URDF
as it is) and :mod:`ssmm_pin.model.arms` (the composition of a base and an arm), so that neither
of those imports the other's caller.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import TYPE_CHECKING

from ssmm_pin.errors import SsmmError
from ssmm_pin.files import cache_root
from ssmm_pin.model.build import DEFAULT_ARM_ARMATURE, DEFAULT_EE_FRAME, GRAVITY, robot_from_urdf
from ssmm_pin.model.robot import Robot
from ssmm_pin.model.urdf import default_urdf_path

if TYPE_CHECKING:
    from collections.abc import Sequence

__all__ = ["load_robot"]


def _composed_arm_urdf(
    arm: str | Path,
    mount: Sequence[float] | None,
    lock: dict[str, float] | None,
    base_urdf: str | Path | None,
    tool: str | None = None,
) -> Path:
    """Compose (once per arm, mount, lock and base) the URDF of the base carrying ``arm``."""
    # imported here: arms.py reads URDFs with yourdfpy (and trimesh), seconds to import
    from ssmm_pin.model.arms import COMPOSE_VERSION, DEFAULT_MOUNT, arm_urdf_path, compose_urdf

    mount = tuple(float(v) for v in (DEFAULT_MOUNT if mount is None else mount))
    if len(mount) != 6:
        raise SsmmError(f"mount must be (x, y, z, roll, pitch, yaw), got {mount}")
    arm_path, _ = arm_urdf_path(arm)
    key = hashlib.sha256(
        repr(
            (
                str(arm_path.resolve()),
                arm_path.read_bytes(),
                mount,
                sorted((lock or {}).items()),
                str(base_urdf),
                tool,
                COMPOSE_VERSION,
            )
        ).encode()
    ).hexdigest()[:12]
    out = cache_root() / "arms" / f"ssmm_{Path(str(arm)).stem}-{key}.urdf"
    if not out.is_file():
        compose_urdf(arm, out, mount=mount, lock=lock, base_urdf=base_urdf, tool=tool)
    return out


def load_robot(
    urdf: str | Path | None = None,
    *,
    arm: str | Path | None = None,
    mount: Sequence[float] | None = None,
    lock: dict[str, float] | None = None,
    tool: str | None = None,
    armature: float = DEFAULT_ARM_ARMATURE,
    ee_frame: str = DEFAULT_EE_FRAME,
    gravity: float = GRAVITY,
) -> Robot:
    """Load an SSMM from a URDF (default: the paper's robot, ``urdf/ssmm.urdf``).

    Args:
        urdf: path of an SSMM URDF: the planar base joints ``base_x``, ``base_y``, ``base_yaw``
            plus an arm. Default: the shipped paper robot.
        arm: mount another fixed-base arm instead of the 3R arm: a name of example-robot-data's
            registry (``ssmm-pin arms``, :func:`ssmm_pin.model.arms.registry_arms`) or a URDF
            path. The composed URDF is written to ``$SSMM_PIN_CACHE/arms/`` (``Robot.urdf_path``).
        mount: (x, y, z [m], roll, pitch, yaw [rad]) of the arm in ``base_link`` (default: top
            centre of the base).
        lock: values of locked joints [rad or m] (grippers, fingers and mimic joints are locked).
        tool: the arm's link that carries the end-effector frame (default: a rule, see
            :data:`ssmm_pin.model.arms.TOOL_PATTERNS`).
        armature: reflected motor inertia added to every arm joint [kg m^2].
        ee_frame: name of the end-effector frame.
        gravity: gravity acceleration [m/s^2] (Table 3: :data:`ssmm_pin.paper.GRAVITY`).

    Returns:
        The robot (:class:`~ssmm_pin.model.robot.Robot`), the URDF's Pinocchio model with the arm
        mounted when ``arm`` is given.

    Raises:
        UrdfNotFoundError: no file at the path.
        UrdfParseError: a file that is not well-formed XML or not a URDF.
        MissingJointError: a planar base joint is missing or has the wrong type.
        InertiaError: a link's inertial parameters are not physical.
        FrameNotFoundError: no frame named ``ee_frame``.
    """
    path = default_urdf_path() if urdf is None else Path(urdf)
    if arm is not None:
        path = _composed_arm_urdf(arm, mount, lock, path if urdf is not None else None, tool)
    return robot_from_urdf(path, armature, ee_frame, gravity)
