"""Reading and checking SSMM URDF files before Pinocchio sees them.

Pinocchio's parser reports few problems by file and element; these checks do, so that a user
gets a :class:`~ssmm_pin.errors.UrdfError` naming the file, the element and the value.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ssmm_pin.errors import InertiaError, MissingJointError, UrdfNotFoundError, UrdfParseError

if TYPE_CHECKING:
    import pinocchio as pin

#: Names of the planar base joints every SSMM URDF must have, with their URDF types.
BASE_JOINTS: dict[str, tuple[str, ...]] = {
    "base_x": ("prismatic",),
    "base_y": ("prismatic",),
    "base_yaw": ("continuous", "revolute"),
}
#: The base joints' names, in the order of ``Robot.base_idx_v`` and ``Robot.base_pose`` (x, y, yaw).
BASE_JOINT_NAMES: tuple[str, ...] = tuple(BASE_JOINTS)
#: Required axis of each base joint, in the joint frame.
BASE_AXES = {"base_x": (1.0, 0.0, 0.0), "base_y": (0.0, 1.0, 0.0), "base_yaw": (0.0, 0.0, 1.0)}


def default_urdf_path() -> Path:
    """Path of the paper's SSMM URDF, in a source checkout or an installed package."""
    checkout = Path(__file__).resolve().parents[2] / "urdf" / "ssmm.urdf"
    if checkout.is_file():  # running from a source tree (or an editable install)
        return checkout
    installed = resources.files("ssmm_pin") / "data" / "ssmm.urdf"
    if installed.is_file():
        return Path(str(installed))
    raise UrdfNotFoundError(
        f"the SSMM URDF was found neither at {installed} (installed package) nor at {checkout} "
        "(source checkout); reinstall ssmm_pin or pass load_robot(urdf=PATH)"
    )


def read_urdf(path: str | Path) -> ET.Element:
    """Parse ``path`` and return its ``<robot>`` element.

    Raises:
        UrdfNotFoundError: the file does not exist.
        UrdfParseError: malformed XML, or a root element other than ``<robot>``.
    """
    path = Path(path)
    if not path.is_file():
        raise UrdfNotFoundError(f"URDF file not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise UrdfParseError(f"{path}: malformed XML ({exc})") from exc
    if root.tag != "robot":
        raise UrdfParseError(f"{path}: root element is <{root.tag}>, a URDF needs <robot>")
    return root


def check_base_joints(root: ET.Element, path: Path) -> None:
    """Require the planar base joints ``base_x``, ``base_y`` (prismatic) and ``base_yaw``.

    Raises:
        MissingJointError: a base joint is absent, of the wrong type, or about the wrong axis.
    """
    joints = {j.get("name"): j for j in root.iter("joint")}
    for name, types in BASE_JOINTS.items():
        joint = joints.get(name)
        if joint is None:
            raise MissingJointError(
                f"{path}: no joint named '{name}'; an SSMM URDF needs the planar base joints "
                f"{list(BASE_JOINTS)} (found joints: {sorted(k for k in joints if k)})"
            )
        jtype = joint.get("type")
        if jtype not in types:
            raise MissingJointError(f"{path}: joint '{name}' has type '{jtype}', expected one of {list(types)}")
        axis_el = joint.find("axis")
        axis = tuple(float(a) for a in (axis_el.get("xyz", "1 0 0") if axis_el is not None else "1 0 0").split())
        if not np.allclose(axis, BASE_AXES[name]):
            raise MissingJointError(f"{path}: joint '{name}' has axis {axis}, expected {BASE_AXES[name]}")


#: The entries of a URDF ``<inertia>``.
INERTIA_ENTRIES = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")


@dataclass(frozen=True)
class Inertial:
    """A link's URDF ``<inertial>``, as written.

    Attributes:
        mass: [kg] (0 without a ``<mass>``).
        xyz: the centre of mass in the link frame [m].
        rpy: the orientation of the inertial frame in the link frame [rad].
        entries: ``ixx`` ... ``iyz`` about the centre of mass in the inertial frame [kg m^2]
            (``None`` without an ``<inertia>``).
    """

    mass: float
    xyz: np.ndarray
    rpy: np.ndarray
    entries: dict[str, float] | None

    @property
    def tensor(self) -> np.ndarray:
        """The inertia tensor about the centre of mass in the inertial frame [kg m^2] (zero
        without an ``<inertia>``)."""
        c = self.entries or dict.fromkeys(INERTIA_ENTRIES, 0.0)
        return np.array(
            [[c["ixx"], c["ixy"], c["ixz"]], [c["ixy"], c["iyy"], c["iyz"]], [c["ixz"], c["iyz"], c["izz"]]]
        )

    def inertia(self) -> pin.Inertia:
        """As a Pinocchio inertia in the link frame (its tensor rotated by ``rpy``), as
        Pinocchio's URDF parser reads it."""
        import pinocchio as pin

        R = pin.rpy.rpyToMatrix(self.rpy)
        return pin.Inertia(self.mass, self.xyz, R @ self.tensor @ R.T)


def read_inertial(link: ET.Element, path: Path) -> Inertial | None:
    """The ``<inertial>`` of ``link`` (``None`` when it has none).

    Raises:
        InertiaError: a mass, an inertia entry or an origin that is not a number.
    """
    inertial = link.find("inertial")
    if inertial is None:
        return None
    name = link.get("name")
    mass_el = inertial.find("mass")
    try:
        mass = float(mass_el.get("value", "")) if mass_el is not None else 0.0
    except (TypeError, ValueError) as exc:
        raise InertiaError(f"{path}: link '{name}': mass value is not a number") from exc
    origin = inertial.find("origin")
    try:
        xyz, rpy = (
            np.array([float(v) for v in (origin.get(k, "0 0 0") if origin is not None else "0 0 0").split()])
            for k in ("xyz", "rpy")
        )
    except ValueError as exc:
        raise InertiaError(f"{path}: link '{name}': the inertial origin is not numbers") from exc
    inertia_el = inertial.find("inertia")
    entries = None
    if inertia_el is not None:
        try:
            entries = {k: float(inertia_el.get(k, "0")) for k in INERTIA_ENTRIES}
        except ValueError as exc:
            raise InertiaError(f"{path}: link '{name}': an inertia entry is not a number") from exc
    return Inertial(mass=mass, xyz=xyz, rpy=rpy, entries=entries)


def check_inertials(root: ET.Element, path: Path) -> None:
    """Require physical inertial parameters for every link.

    A mass must be finite and >= 0; an inertia tensor (about the centre of mass) must be symmetric
    positive semi-definite, positive definite when the mass is positive (except on a link whose
    parent joint is fixed: a point mass there is merged into the parent body, as Pinocchio does),
    and its principal moments must satisfy the triangle inequality ``I_a + I_b >= I_c``.

    Raises:
        InertiaError: naming the file, the link and the offending value.
    """
    fixed_child = {c.get("link") for j in root.iter("joint") if j.get("type") == "fixed" for c in j.findall("child")}
    for link in root.iter("link"):
        inertial = read_inertial(link, path)
        if inertial is None:
            continue
        name, mass = link.get("name"), inertial.mass
        if not np.isfinite(mass) or mass < 0.0:
            raise InertiaError(f"{path}: link '{name}': mass {mass} kg is not >= 0")
        if inertial.entries is None:
            continue
        c = inertial.entries
        moments = np.linalg.eigvalsh(inertial.tensor)
        tol = 1e-12 * max(1.0, float(np.max(np.abs(moments))))
        # A point mass on a fixed joint (a sensor, a flange) is merged into its parent body by
        # Pinocchio, which then has an inertia; on a moving joint it would make M singular.
        if mass > 0.0 and moments[0] <= 0.0 and name not in fixed_child:
            raise InertiaError(
                f"{path}: link '{name}': inertia {c} is not positive definite "
                f"(principal moments {moments.tolist()} kg m^2)"
            )
        if moments[0] < -tol:
            raise InertiaError(f"{path}: link '{name}': inertia {c} has a negative principal moment")
        a, b, cc = moments
        if a + b < cc - tol:
            raise InertiaError(
                f"{path}: link '{name}': principal moments {moments.tolist()} kg m^2 violate the "
                "triangle inequality I_a + I_b >= I_c"
            )
