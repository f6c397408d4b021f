"""The robot's URDF as MuJoCo's importer gets it: planar base joints, wheel links, visuals and
collisions taken out, and the wheels' mass taken out of the base's inertial."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ssmm_pin.dynamics.contact import WHEELS
from ssmm_pin.errors import ScenarioError, SsmmError
from ssmm_pin.model.urdf import BASE_JOINT_NAMES, read_inertial, read_urdf

if TYPE_CHECKING:
    import pinocchio as pin

    from ssmm_pin.model.robot import Robot

#: The planar base of the URDF (replaced by MuJoCo's free joint).
PLANAR_JOINTS = BASE_JOINT_NAMES
PLANAR_LINKS = ("world", "base_x_link", "base_y_link")
#: The wheels' width when the URDF's wheel has no visual cylinder [m].
DEFAULT_WHEEL_WIDTH = 0.06


@dataclass(frozen=True)
class WheelGeometry:
    """Where the wheels are on the base (base frame, [m]) and how big they are."""

    centers: np.ndarray  # (4, 3), order fl, fr, rl, rr
    radius: float
    width: float

    @property
    def track(self) -> float:
        return float(self.centers[:, 1].max() - self.centers[:, 1].min())


def wheel_geometry(robot: Robot, root: ET.Element) -> WheelGeometry:
    """Wheel centres from the model's ``wheel_<w>_link`` frames, radius from the contact frames
    under them, width from the URDF's wheel cylinder (:data:`DEFAULT_WHEEL_WIDTH` when it has
    none)."""
    q0 = robot.configuration()
    base = robot.frame_position(q0, "base_link")
    centers = np.array([robot.frame_position(q0, f"wheel_{w}_link") - base for w in WHEELS])
    contacts = np.array([robot.frame_position(q0, f"wheel_{w}_contact") - base for w in WHEELS])
    radius = float(np.mean(np.linalg.norm(centers - contacts, axis=1)))
    width = DEFAULT_WHEEL_WIDTH
    for link in root.iter("link"):
        if link.get("name") == "wheel_fl_link":
            cyl = link.find("visual/geometry/cylinder")
            length = cyl.get("length") if cyl is not None else None
            if length:
                width = float(length)
    if not radius > 0:
        raise SsmmError(f"mujoco world: the wheel contact frames of {robot.urdf_path} are at the wheel centres")
    return WheelGeometry(centers=centers, radius=radius, width=width)


def wheel_inertia(mass: float, radius: float, width: float) -> pin.Inertia:
    """A solid disc of ``mass`` [kg] with its axle along y, as a Pinocchio inertia at its centre."""
    import pinocchio as pin

    i_axle = 0.5 * mass * radius**2
    i_diam = mass * (3 * radius**2 + width**2) / 12
    return pin.Inertia(mass, np.zeros(3), np.diag([i_diam, i_axle, i_diam]))


def _write_inertial(link: ET.Element, inertia: pin.Inertia) -> None:
    """Replace the ``<inertial>`` of ``link`` by the Pinocchio inertia ``inertia`` (link frame)."""
    for el in link.findall("inertial"):
        link.remove(el)
    el = ET.SubElement(link, "inertial")
    ET.SubElement(el, "origin", xyz=" ".join(f"{v:.17g}" for v in inertia.lever), rpy="0 0 0")
    ET.SubElement(el, "mass", value=f"{inertia.mass:.17g}")
    Ic = inertia.inertia
    entries = {"ixx": (0, 0), "iyy": (1, 1), "izz": (2, 2), "ixy": (0, 1), "ixz": (0, 2), "iyz": (1, 2)}
    ET.SubElement(el, "inertia", {k: f"{Ic[a, b]:.17g}" for k, (a, b) in entries.items()})


def _remove_planar_base_and_wheels(root: ET.Element) -> None:
    """Take out the planar base joints and links, and the wheel links with their joints."""
    wheel_links = {f"wheel_{w}_link" for w in WHEELS} | {f"wheel_{w}_contact" for w in WHEELS}
    for el in list(root):
        name, child = el.get("name"), el.find("child")
        if el.tag == "link" and (name in PLANAR_LINKS or name in wheel_links):
            root.remove(el)
        elif el.tag == "joint" and name in PLANAR_JOINTS:
            root.remove(el)
        elif el.tag == "joint" and child is not None and child.get("link") in wheel_links:
            root.remove(el)


def _chassis_box(link: ET.Element) -> dict:
    """The base's visual box: ``size`` and ``pos`` [m] (empty when it has none)."""
    box = link.find("visual/geometry/box")
    if box is None:
        return {}
    origin = link.find("visual/origin")
    return {
        "size": [float(v) for v in box.get("size", "").split()],
        "pos": [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()],
    }


def _base_without_wheels(robot: Robot, link: ET.Element, wheels: WheelGeometry, wheel_mass: float) -> pin.Inertia:
    """The base link's inertia (link frame) minus the wheels' (parallel-axis terms included).

    Raises:
        ScenarioError: the wheels leave the base without a physical inertia.
    """
    import pinocchio as pin

    inertial = read_inertial(link, robot.urdf_path)
    urdf_base = inertial.inertia() if inertial is not None else pin.Inertia.Zero()
    total = urdf_base
    for c in wheels.centers:
        w = wheel_inertia(wheel_mass, wheels.radius, wheels.width)
        total = total - pin.SE3(np.eye(3), c).act(w)
    if not total.mass > 0 or np.min(np.linalg.eigvalsh(total.inertia)) <= 0:
        raise ScenarioError(
            f"plant.wheel_mass: {wheel_mass} kg per wheel leaves the base of {robot.urdf_path} without a "
            f"physical inertia (base mass {urdf_base.mass} kg); use a lighter wheel"
        )
    return total


def robot_urdf_for_mujoco(robot: Robot, wheel_mass: float) -> tuple[str, WheelGeometry, dict]:
    """The robot's URDF as MuJoCo's importer gets it: without the planar base joints (MuJoCo's
    free joint replaces them), without the wheel links (added as bodies with hinges), without
    visuals and collisions (the 3D view uses the URDF itself), and with the wheels' mass taken out
    of the base's inertial. Returns the text, the wheel geometry and the base's visual box."""
    root = read_urdf(robot.urdf_path)
    wheels = wheel_geometry(robot, root)
    _remove_planar_base_and_wheels(root)
    chassis = {}
    for link in root.iter("link"):
        if link.get("name") == "base_link":
            chassis = _chassis_box(link)
            _write_inertial(link, _base_without_wheels(robot, link, wheels, wheel_mass))
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    if root.find(".//mimic") is not None:
        raise ScenarioError(f"mujoco world: {robot.urdf_path} has a mimic joint; lock it when mounting the arm")
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", discardvisual="true", fusestatic="true", balanceinertia="false")
    return ET.tostring(root, encoding="unicode"), wheels, chassis
