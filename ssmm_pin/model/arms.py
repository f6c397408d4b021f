"""Mount another fixed-base arm on the skid-steer base.

:func:`compose_urdf` builds one URDF (with yourdfpy) from the paper's base (its 3R arm removed)
and any fixed-base arm URDF: an arm of example-robot-data's registry by name
(:func:`registry_arms`: its loaders, not a list of our own) or a file. The arm
is attached to ``base_link`` by a fixed joint ``arm_mount`` at a configurable pose; gripper,
finger and mimic joints are locked (turned into fixed joints at a configurable value); an
``end_effector`` frame is added at the arm's tool link; mesh paths are made absolute and
checked; arm link/joint names that clash with the base's are prefixed with ``arm_``.

:func:`~ssmm_pin.model.append.append_arm_model` builds the same robot with
``pinocchio.appendModel`` instead: the two routes give the same model up to the order of the
joints (index by name).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import yourdfpy

from ssmm_pin.errors import ArmError, SsmmError, UrdfNotFoundError
from ssmm_pin.model.build import robot_from_urdf
from ssmm_pin.model.urdf import default_urdf_path

if TYPE_CHECKING:
    from collections.abc import Sequence

#: The patterns that choose an arm's default tool link, the first of them that names a link
#: reached from the last actuated joint through fixed joints (the deepest such link); else that
#: joint's child.
TOOL_PATTERNS = (r"tcp", r"tool", r"flange|end_?effector|(^|_)ee($|_)", r"hand")
#: Version of the composition rules (a composed URDF cached by an older version is made again).
COMPOSE_VERSION = 2
#: Fewest actuated joints of a mountable arm (its reference is a point in 3-D).
MIN_ARM_DOF = 3
#: URDF joint types that move (the rest are fixed, or locked into fixed).
ACTUATED = ("revolute", "continuous", "prismatic")
#: Default mount of the arm, on the top face of the base at its centre [m, rad].
DEFAULT_MOUNT = (0.0, 0.0, 0.1, 0.0, 0.0, 0.0)
#: The names of the joints locked by default (every mimic joint is locked too).
LOCK_PATTERN = re.compile(r"finger|gripper", re.IGNORECASE)
#: Links and joints of the paper's 3R arm (removed before mounting another arm).
PAPER_ARM = {
    "links": ("arm_link_1", "arm_link_2", "arm_link_3", "end_effector"),
    "joints": ("arm_joint_1", "arm_joint_2", "arm_joint_3", "end_effector_joint"),
}


def robots_share() -> Path:
    """example-robot-data's ``robots/`` folder."""
    import pinocchio as pin

    return Path(pin.__file__.split("cmeel.prefix")[0]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"


def _loaders() -> dict:
    """example-robot-data's registry of robot loaders (name -> loader class)."""
    from example_robot_data.robots_loader import ROBOTS

    return dict(ROBOTS)


def registry_urdf(name: str) -> Path:
    """The URDF file a registry loader describes (its ``path``, ``urdf_subpath``, ``urdf_filename``)."""
    loader = _loaders()[name]
    return robots_share() / loader.path / loader.urdf_subpath / loader.urdf_filename


@dataclass(frozen=True)
class ArmInfo:
    """One robot of the registry as an arm: its URDF, actuated joints (DoF), how many of them
    are continuous (nq = 2), the default tool link, and ``status``: "ok", or why it cannot be
    mounted (floating base, not a serial chain); ``note``: how it is mounted when that differs
    from its loader (e.g. its fixed-base URDF without the loader's free flyer)."""

    name: str
    urdf: Path
    dof: int
    continuous: int
    tool: str | None
    status: str
    note: str = ""

    @property
    def mountable(self) -> bool:
        """A fixed-base serial arm of 3 or more joints (revolute, prismatic or continuous) that
        loads on the base."""
        return self.status == "ok"


@functools.cache
def registry_arms() -> dict[str, ArmInfo]:
    """Every robot of example-robot-data's registry, classified as an arm (see :class:`ArmInfo`)."""
    out = {}
    for name, loader in sorted(_loaders().items()):
        path = registry_urdf(name)
        # A loader's free flyer is its choice, not the URDF's: a URDF is fixed-base (it has no
        # floating joint), and one that is a serial arm (LeRobot's so100, so101) is mounted
        # without the free flyer; a floating robot (humanoid, quadruped) is no serial arm.
        flyer = "floating base (its loader adds a free-flyer joint)" if loader.free_flyer else ""
        note = "its loader adds a free flyer; mounted as its fixed-base URDF" if flyer else ""
        try:
            robot, _, _, tool, _ = load_arm(path)
        except (ArmError, UrdfNotFoundError) as exc:
            out[name] = ArmInfo(name, path, 0, 0, None, flyer or f"not an arm: {exc}")
            continue
        actuated = [j for j in robot.joints if j.type in ACTUATED]
        why = _serial_chain_problem(robot)
        if why is None and len(actuated) < MIN_ARM_DOF:
            why = f"{len(actuated)} joint(s): an arm needs {MIN_ARM_DOF} or more (the end effector tracks a 3-D point)"
        if why is not None and flyer:
            why = flyer
        if why is None and flyer:
            why = _vehicle_problem(path)
        if why is None:
            why = _load_problem(path)
        info = ArmInfo(name, path, len(actuated), sum(j.type == "continuous" for j in actuated), tool, why or "ok")
        out[name] = dataclasses.replace(info, note=note if info.mountable else "")
    return out


def _vehicle_problem(path: Path) -> str | None:
    """None if the rigid bodies before the URDF's first joint are lighter than the skid-steer's
    base they would sit on; else why not. A loader that floats a robot whose URDF is a fixed-base
    serial chain floats either an arm's small base (LeRobot's so100: 1 kg) or a vehicle that
    carries an arm (example-robot-data's BlueROV and Falcon with the Bravo 7: 201 and 405 kg)."""
    import pinocchio as pin

    from ssmm_pin.model.urdf import default_urdf_path

    root = pin.buildModelFromUrdf(str(path)).inertias[0].mass  # the fixed bodies, merged into the world
    base = _base_mass(default_urdf_path())
    if root <= base:
        return None
    return (
        f"a vehicle carrying an arm: {root:.0f} kg of rigid bodies before its first joint (its loader "
        f"floats them), more than the {base:.0f} kg base it would be mounted on"
    )


@functools.cache
def _base_mass(urdf: Path) -> float:
    """Mass of the skid-steer's ``base_link`` in ``urdf`` [kg]."""
    import yourdfpy

    return float(yourdfpy.URDF.load(str(urdf), load_meshes=False).link_map["base_link"].inertial.mass)


def _load_problem(path: Path) -> str | None:
    """None if the arm, mounted on the base, loads as an SSMM (URDF checks, Pinocchio); else why."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "ssmm_arm.urdf"
        try:
            compose_urdf(path, out)
            robot_from_urdf(out)
        except SsmmError as exc:
            return f"does not load on the base: {str(exc).replace(str(out), 'the composed URDF')}"
    return None


def _serial_chain_problem(robot: yourdfpy.Robot) -> str | None:
    """None if the actuated joints form one chain from the root; else what branches."""
    by_child = {j.child: j for j in robot.joints}

    def actuated_ancestor(joint: yourdfpy.Joint) -> str | None:
        link = joint.parent
        while link in by_child:
            parent = by_child[link]
            if parent.type in ACTUATED:
                return parent.name
            link = parent.parent
        return None

    children: dict[str | None, list[str]] = {}
    for j in robot.joints:
        if j.type in ACTUATED:
            children.setdefault(actuated_ancestor(j), []).append(j.name)
    branches = {k: v for k, v in children.items() if len(v) > 1}
    if branches:
        at, names = next(iter(branches.items()))
        return f"not a serial arm: the actuated joints branch after {at or 'the root'} into {names}"
    return None


def arm_urdf_path(arm: str | Path) -> tuple[Path, str | None]:
    """The URDF file of ``arm`` (a name of example-robot-data's registry, or a path) and its
    default tool link (None: :data:`TOOL_PATTERNS`' rule).

    Raises:
        ArmError: an unknown name (listing the registry's arms), or a registry robot that is not
            a fixed-base serial arm (saying why).
        UrdfNotFoundError: a path that does not exist.
    """
    loaders = _loaders()
    path = Path(arm)
    if str(arm) in loaders and not (path.is_file() and path.suffix == ".urdf"):  # a folder "ur5" is not the arm
        info = registry_arms()[str(arm)]
        if info.status != "ok":
            raise ArmError(
                f"arm '{arm}' of example-robot-data cannot be mounted: {info.status}; mount a fixed-base "
                f"serial arm (`ssmm-pin arms` lists them), or give a URDF path ({info.urdf})"
            )
        return info.urdf, None
    if path.suffix == ".urdf" or path.exists():
        if not path.is_file():
            what = "a folder" if path.is_dir() else "not found"
            raise UrdfNotFoundError(
                f"arm '{arm}': tried the path {path.resolve()} ({what}, not a URDF file) and example-robot-data's "
                f"registry (no arm of that name; `ssmm-pin arms` lists them)"
            )
        return path, None
    valid = [n for n, i in registry_arms().items() if i.mountable]
    raise ArmError(
        f"unknown arm '{arm}': give a URDF path or one of example-robot-data's arms {valid} (`ssmm-pin arms`)"
    )


def _deepest_actuated(robot: yourdfpy.Robot) -> yourdfpy.Joint:
    """The actuated joint with the most joints between it and the root."""
    by_child = {j.child: j for j in robot.joints}

    def depth(joint: yourdfpy.Joint) -> int:
        n, link = 0, joint.parent
        while link in by_child:
            n, link = n + 1, by_child[link].parent
        return n

    return max((j for j in robot.joints if j.type in ACTUATED), key=depth)


def default_tool(robot: yourdfpy.Robot, last_actuated: yourdfpy.Joint) -> str:
    """The tool link of :data:`TOOL_PATTERNS`' rule, below the joint ``last_actuated``."""
    fixed_children: dict[str, list[str]] = {}
    for j in robot.joints:
        if j.type == "fixed":
            fixed_children.setdefault(j.parent, []).append(j.child)
    reached, frontier, depth = [], [(last_actuated.child, 0)], {}
    while frontier:
        link, d = frontier.pop()
        reached.append(link)
        depth[link] = d
        frontier += [(c, d + 1) for c in fixed_children.get(link, [])]
    for pattern in TOOL_PATTERNS:
        hits = [link for link in reached if re.search(pattern, link, re.IGNORECASE)]
        if hits:
            return max(hits, key=lambda link: depth[link])
    return last_actuated.child


def _resolve_mesh(filename: str, urdf_path: Path) -> Path:
    if filename.startswith("package://"):
        rest = filename[len("package://") :]
        for root in (robots_share().parent.parent, robots_share()):  # share/, share/example-robot-data/robots
            cand = root / rest
            if cand.is_file():
                return cand
        return robots_share().parent.parent / rest
    if filename.startswith("file://"):
        return Path(filename[len("file://") :])
    p = Path(filename)
    return p if p.is_absolute() else (urdf_path.parent / p).resolve()


def _motion(joint: yourdfpy.Joint, value: float) -> np.ndarray:
    """Homogeneous transform of ``joint`` moved to ``value`` [rad or m]."""
    axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
    axis = axis / np.linalg.norm(axis)
    T = np.eye(4)
    if joint.type == "prismatic":
        T[:3, 3] = axis * value
    else:
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        T[:3, :3] = np.eye(3) + np.sin(value) * K + (1 - np.cos(value)) * K @ K
    return T


def rpy_matrix(xyz_rpy: Sequence[float]) -> np.ndarray:
    x, y, z, r, p, yw = (float(v) for v in xyz_rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(yw), np.sin(yw)
    T = np.eye(4)
    T[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    T[:3, 3] = (x, y, z)
    return T


def load_arm(
    arm: str | Path, lock: dict[str, float] | None = None, tool: str | None = None
) -> tuple[yourdfpy.URDF, Path, str, str, list[str]]:
    """The arm's URDF (yourdfpy, meshes not loaded) with absolute mesh paths, locked joints and
    its root link. Returns ``(urdf, path, root_link, tool_link, locked_names)``.

    Raises:
        ArmError: floating root, no actuated joint left, or an unreadable mesh (with the file).
    """
    path, default = arm_urdf_path(arm)
    tool = tool or default
    try:
        urdf = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=False)
    except Exception as exc:  # yourdfpy raises various parser errors
        raise ArmError(f"{path}: cannot read the arm URDF ({exc})") from exc
    robot = copy.deepcopy(urdf.robot)
    children = {j.child for j in robot.joints}
    roots = [link.name for link in robot.links if link.name not in children]
    if len(roots) != 1:
        raise ArmError(f"{path}: expected one root link, found {roots}")
    root = roots[0]
    for j in robot.joints:
        if j.parent == root and j.type in ("floating", "planar"):
            raise ArmError(f"{path}: the arm has a {j.type} root joint '{j.name}'; mount a fixed-base arm")
    # Drop a 'world' root attached by a fixed joint: the arm's own base link becomes the root.
    if root == "world":
        first = [j for j in robot.joints if j.parent == "world"]
        if len(first) == 1 and first[0].type == "fixed":
            robot.joints.remove(first[0])
            robot.links = [link for link in robot.links if link.name != "world"]
            root = first[0].child
    lock = dict(lock or {})
    locked = []
    for j in robot.joints:
        if j.type in ("revolute", "continuous", "prismatic") and (
            j.mimic is not None or LOCK_PATTERN.search(j.name) or j.name in lock
        ):
            value = lock.get(j.name, 0.0)
            j.origin = (np.eye(4) if j.origin is None else np.asarray(j.origin)) @ _motion(j, value)
            j.type, j.mimic, j.limit, j.dynamics = "fixed", None, None, None
            locked.append(j.name)
    actuated = [j.name for j in robot.joints if j.type in ACTUATED]
    if not actuated:
        raise ArmError(f"{path}: no actuated joint in the arm (joints: {[j.name for j in robot.joints]})")
    for link in robot.links:
        for geom in [*link.visuals, *link.collisions]:
            mesh = geom.geometry.mesh if geom.geometry is not None else None
            if mesh is not None:
                resolved = _resolve_mesh(mesh.filename, path)
                if not resolved.is_file():
                    raise ArmError(f"{path}: link '{link.name}': mesh '{mesh.filename}' cannot be read ({resolved})")
                mesh.filename = str(resolved)
    links = {link.name for link in robot.links}
    if tool is not None and tool not in links:
        raise ArmError(f"{path}: tool link '{tool}' is not a link of the arm (links: {sorted(links)})")
    if tool is None:  # below the deepest actuated joint (a URDF may list its joints in any order)
        tool = default_tool(robot, _deepest_actuated(robot))
    return robot, path, root, tool, locked


def compose_urdf(
    arm: str | Path,
    out_path: str | Path,
    mount: Sequence[float] = DEFAULT_MOUNT,
    lock: dict[str, float] | None = None,
    base_urdf: str | Path | None = None,
    tool: str | None = None,
) -> Path:
    """Write the URDF of the skid-steer base carrying ``arm`` to ``out_path`` (see module docstring).

    Args:
        arm: an arm of example-robot-data's registry by name (:func:`registry_arms`) or the path of
            a fixed-base arm URDF.
        out_path: where to write the composed URDF.
        mount: (x, y, z [m], roll, pitch, yaw [rad]) of the arm's root in ``base_link``.
        lock: values [rad or m] of locked joints (default 0; grippers, fingers, mimic joints are
            always locked; any joint named here is locked too).
        base_urdf: the base (default: the paper's SSMM, whose 3R arm is removed).
        tool: the arm's link the ``end_effector`` frame is attached to (default: the rule of
            :data:`TOOL_PATTERNS`).
    """
    base = yourdfpy.URDF.load(str(base_urdf or default_urdf_path()), load_meshes=False, build_scene_graph=False)
    robot = copy.deepcopy(base.robot)
    robot.links = [link for link in robot.links if link.name not in PAPER_ARM["links"]]
    robot.joints = [j for j in robot.joints if j.name not in PAPER_ARM["joints"]]
    arm_robot, arm_path, root, tool, _ = load_arm(arm, lock, tool)
    taken = {link.name for link in robot.links} | {j.name for j in robot.joints}

    def rename(name: str) -> str:
        return f"arm_{name}" if name in taken or name == "end_effector" else name

    names = {link.name: rename(link.name) for link in arm_robot.links}
    for link in arm_robot.links:
        link.name = names[link.name]
    for j in arm_robot.joints:
        j.name, j.parent, j.child = rename(j.name), names[j.parent], names[j.child]
    robot.links += arm_robot.links
    robot.joints += arm_robot.joints
    robot.joints.append(
        yourdfpy.Joint(name="arm_mount", type="fixed", parent="base_link", child=names[root], origin=rpy_matrix(mount))
    )
    robot.links.append(yourdfpy.Link(name="end_effector"))
    robot.joints.append(
        yourdfpy.Joint(
            name="end_effector_joint", type="fixed", parent=names[tool], child="end_effector", origin=np.eye(4)
        )
    )
    known = {m.name for m in robot.materials}
    robot.materials += [m for m in arm_robot.materials if m.name not in known]
    robot.name = f"ssmm_{Path(str(arm)).stem}"
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{out_path.name}-", suffix=".tmp", dir=out_path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False).write_xml_file(str(tmp))
        tmp.replace(out_path)
    finally:  # an interrupt or an error leaves no partial file
        tmp.unlink(missing_ok=True)
    return out_path
