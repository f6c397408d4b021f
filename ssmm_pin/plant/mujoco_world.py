"""An independent world: the SSMM on MuJoCo, with real wheels on a ground that can slip.

The MuJoCo model is built by the program from the robot's URDF (the paper's, or the composed URDF
of another arm), read by MuJoCo's own URDF importer, then completed with what a wheeled robot on
real ground has and our Pinocchio plant models by a force law (:mod:`ssmm_pin.plant.contact`):

- the base is **free-floating** (MuJoCo free joint): it can pitch, roll and bounce;
- four **wheels** are bodies on hinge joints (axis along the base's y) with cylinder geoms in
  contact with the ground. Their mass ``wheel_mass`` is taken out of the base's inertial (with the
  parallel-axis terms), so base + locked wheels is exactly the URDF's base body. Each sits on a
  preloaded vertical spring-damper, its **tyre** (at rest the wheel is where the URDF puts it);
- the wheel **drives** deliver the commanded torque up to a rated speed and less above it
  (:func:`drive_torque`), updated every ``drive_period`` (2 ms);
- the arm's joints keep the URDF's damping; the armature is Pinocchio's (not in the URDF);
  gravity is Pinocchio's (Table 3's 9.8062 m/s^2, not MuJoCo's default 9.81);
- the paper's input ``u = [tau_b, F_b, arm torques]`` drives wheel motors through the skid-steer
  relation: side tractions ``F_L = F_b/2 - tau_b/W``, ``F_R = F_b/2 + tau_b/W`` (``W`` the track),
  each split over the side's two wheels, times the wheel radius: a wheel torque ``F_side r / 2``;
- rolling resistance ``c_rr`` is a Coulomb friction torque of each wheel's hinge,
  ``c_rr N r`` with ``N`` the wheel's static load; the paper's lumped viscous friction b1 (yaw)
  and b2 (plane) acts on the base's velocity relative to the ground, as in our plant;
- the **ground is a platform** (slides x, y and a hinge about z, 1e4 kg) that carries the robot.
  The paper's slip disturbance moves it: at each control period its velocity is set so that the
  ground point under the base moves by ``dv`` along the heading and turns at ``domega`` about the
  base. The slip then acts on the robot through the wheels' contact, as a real sliding ground
  would (a torque-driven wheel rolls along a ground moving under it: mostly the angular slip,
  sideways at the wheels, pushes the robot);
- **friction patches** are fixed in the world (the scenario's map), while the ground moves under
  the robot: so a patch cannot be a geom of the moving ground. Each wheel's geom gets, at each
  control period, the friction of the map under it, and wins the contact's friction (MuJoCo's geom
  priority). The same zero-order hold as our plant;
- **rough terrain** (:class:`~ssmm_pin.plant.terrain.Terrain` ``rough_*``): the platform's geom
  is a heightfield of the terrain's heights instead of a flat box.

Time step and solver (:class:`MujocoParams`): 1 ms, ``implicitfast``, elliptic friction cones with
``impratio`` 10 (less tangential creep of the soft contacts), MuJoCo's default contact softness
(time constant 20 ms, twenty steps). 2 ms is as stable, but under the paper's angular slip the
skidding wheels stick and slip and the tracking figures moved with the step: PID's C_zeta_b on
circle-disturbance 2.19 at 2 ms, 1.25 at 1 ms and at 0.5 ms.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from ssmm_pin.errors import ScenarioError, SimulationError, SsmmError
from ssmm_pin.model.urdf import BASE_JOINT_NAMES
from ssmm_pin.plant.contact import WHEELS, ContactParams
from ssmm_pin.plant.disturbances import SpeedDisturbance
from ssmm_pin.plant.simulator import Measurement
from ssmm_pin.plant.terrain import Terrain

#: The planar base of the URDF (replaced by MuJoCo's free joint).
PLANAR_JOINTS = BASE_JOINT_NAMES
PLANAR_LINKS = ("world", "base_x_link", "base_y_link")
#: Half size of the simulated ground [m]: the platform's flat box, and its heightfield on rough
#: terrain (sampled every ``Terrain.rough_cell``, so kept smaller).
GROUND_HALF_SIZE, ROUGH_HALF_SIZE = 500.0, 80.0
#: Mass [kg] and rotational inertia [kg m^2] of the ground platform: heavy enough not to feel the
#: robot between two settings of its velocity (<1e-4 m/s in a period), light enough for MuJoCo's
#: solver (1e6 kg made the contacts jitter: the robot crept and turned at rest).
PLATFORM_MASS, PLATFORM_INERTIA = 1e4, 1e6
#: MuJoCo's warnings (``mjtWarning``) read after each control period, by name in the run's
#: ``world_warnings``. The first three are those after which MuJoCo resets the simulation to the
#: model's initial state and carries on (:data:`RESET_WARNINGS`): here that is a failed run.
WARNINGS = {
    "mjWARN_BADQACC": "bad (NaN, inf or huge) accelerations: MuJoCo reset the simulation",
    "mjWARN_BADQPOS": "bad positions: MuJoCo reset the simulation",
    "mjWARN_BADQVEL": "bad velocities: MuJoCo reset the simulation",
    "mjWARN_CONTACTFULL": "the contact buffer overflowed (contacts were dropped)",
    "mjWARN_CNSTRFULL": "the constraint buffer overflowed (constraints were dropped)",
    "mjWARN_INERTIA": "a body's inertia is not physical",
    "mjWARN_BADCTRL": "bad (NaN or inf) controls: MuJoCo set them to 0",
}
RESET_WARNINGS = ("mjWARN_BADQACC", "mjWARN_BADQPOS", "mjWARN_BADQVEL")


@dataclass(frozen=True)
class MujocoParams:
    """The MuJoCo world's own settings (the scenario's ``[plant]`` section, ``mujoco_*`` keys).

    Attributes:
        timestep: MuJoCo's time step [s]; a divisor of the control period.
        wheel_mass: mass of each wheel [kg], taken out of the base's mass.
        impratio: ratio of frictional to normal constraint impedance (MuJoCo's ``impratio``).
        settle_time: at reset, how long the robot settles onto the ground with its arm held [s].
        tyre_stiffness: vertical stiffness of each tyre [N/m] (a preloaded slide joint under the
            wheel; 0: rigid wheels). A rigid four-wheel chassis rocks on three wheels on bumps.
        tyre_damping: the tyre's vertical damping [N s/m].
        wheel_rated_speed, wheel_max_speed: the wheel drives' torque-speed curve
            (:func:`drive_torque`) [rad/s]: 20 and 40, i.e. 2 and 4 m/s at the rim, 4-8x the
            paper's 0.5 m/s.
        drive_period: how often the drives update their torque from the wheels' speed [s]
            (2 ms: a 500 Hz current loop; each update is one C call of MuJoCo's steps).
    """

    timestep: float = 0.001
    wheel_mass: float = 0.5
    impratio: float = 10.0
    settle_time: float = 0.3
    tyre_stiffness: float = 4000.0
    tyre_damping: float = 120.0
    wheel_rated_speed: float = 20.0
    wheel_max_speed: float = 40.0
    drive_period: float = 0.002

    def __post_init__(self):
        if not (0 < self.timestep <= 0.01):
            raise ScenarioError(f"plant.mujoco_timestep: needs 0 < dt <= 0.01 s, got {self.timestep}")
        if not (self.wheel_mass > 0):
            raise ScenarioError(f"plant.wheel_mass: needs > 0 kg, got {self.wheel_mass}")
        if not (self.impratio >= 1):
            raise ScenarioError(f"plant.mujoco_impratio: needs >= 1, got {self.impratio}")
        if not (self.tyre_stiffness >= 0 and self.tyre_damping >= 0):
            raise ScenarioError(
                f"plant.tyre_stiffness ({self.tyre_stiffness} N/m) and plant.tyre_damping "
                f"({self.tyre_damping} N s/m): need >= 0"
            )
        if not (0 < self.wheel_rated_speed < self.wheel_max_speed):
            raise ScenarioError(
                f"plant.wheel_rated_speed ({self.wheel_rated_speed}) and plant.wheel_max_speed "
                f"({self.wheel_max_speed}): need 0 < rated < max [rad/s]"
            )
        if not (0 < self.drive_period <= 0.01):
            raise ScenarioError(f"plant.drive_period: needs 0 < period <= 0.01 s, got {self.drive_period}")
        if not (self.settle_time >= 0):
            raise ScenarioError(f"plant.settle_time: needs >= 0 s, got {self.settle_time}")


@dataclass(frozen=True)
class WheelGeometry:
    """Where the wheels are on the base (base frame, [m]) and how big they are."""

    centers: np.ndarray  # (4, 3), order fl, fr, rl, rr
    radius: float
    width: float

    @property
    def track(self) -> float:
        return float(self.centers[:, 1].max() - self.centers[:, 1].min())


def wheel_geometry(robot, root: ET.Element) -> WheelGeometry:
    """Wheel centres from the model's ``wheel_<w>_link`` frames, radius from the contact frames
    under them, width from the URDF's wheel cylinder (0.06 m when it has none)."""
    q0 = robot.configuration()
    base = robot.frame_position(q0, "base_link")
    centers = np.array([robot.frame_position(q0, f"wheel_{w}_link") - base for w in WHEELS])
    contacts = np.array([robot.frame_position(q0, f"wheel_{w}_contact") - base for w in WHEELS])
    radius = float(np.mean(np.linalg.norm(centers - contacts, axis=1)))
    width = 0.06
    for link in root.iter("link"):
        if link.get("name") == "wheel_fl_link":
            cyl = link.find("visual/geometry/cylinder")
            if cyl is not None and cyl.get("length"):
                width = float(cyl.get("length"))
    if not radius > 0:
        raise SsmmError(f"mujoco world: the wheel contact frames of {robot.urdf_path} are at the wheel centres")
    return WheelGeometry(centers=centers, radius=radius, width=width)


def _inertial(link: ET.Element):
    """A URDF ``<inertial>`` as a Pinocchio inertia in the link frame."""
    import pinocchio as pin

    el = link.find("inertial")
    if el is None:
        return pin.Inertia.Zero()
    origin = el.find("origin")
    xyz = np.array([float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()])
    rpy = np.array([float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()])
    mass = float(el.find("mass").get("value"))
    i = el.find("inertia")
    g = {k: float(i.get(k, 0.0)) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")}
    inertia = np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]], [g["ixz"], g["iyz"], g["izz"]]])
    R = pin.rpy.rpyToMatrix(rpy)
    return pin.Inertia(mass, xyz, R @ inertia @ R.T)


def _write_inertial(link: ET.Element, inertia) -> None:
    for el in link.findall("inertial"):
        link.remove(el)
    el = ET.SubElement(link, "inertial")
    ET.SubElement(el, "origin", xyz=" ".join(f"{v:.17g}" for v in inertia.lever), rpy="0 0 0")
    ET.SubElement(el, "mass", value=f"{inertia.mass:.17g}")
    Ic = inertia.inertia
    ET.SubElement(
        el,
        "inertia",
        **{
            k: f"{Ic[a, b]:.17g}"
            for k, (a, b) in {
                "ixx": (0, 0),
                "iyy": (1, 1),
                "izz": (2, 2),
                "ixy": (0, 1),
                "ixz": (0, 2),
                "iyz": (1, 2),
            }.items()
        },
    )


def wheel_inertia(mass: float, radius: float, width: float):
    """A solid disc of ``mass`` [kg] with its axle along y, as a Pinocchio inertia at its centre."""
    import pinocchio as pin

    i_axle = 0.5 * mass * radius**2
    i_diam = mass * (3 * radius**2 + width**2) / 12
    return pin.Inertia(mass, np.zeros(3), np.diag([i_diam, i_axle, i_diam]))


def robot_urdf_for_mujoco(robot, wheel_mass: float) -> tuple[str, WheelGeometry, dict]:
    """The robot's URDF as MuJoCo's importer gets it: without the planar base joints (MuJoCo's
    free joint replaces them), without the wheel links (added as bodies with hinges), without
    visuals and collisions (the 3D view uses the URDF itself), and with the wheels' mass taken out
    of the base's inertial. Returns the text, the wheel geometry and the base's visual box."""
    import pinocchio as pin

    root = ET.parse(robot.urdf_path).getroot()
    wheels = wheel_geometry(robot, root)
    wheel_links = {f"wheel_{w}_link" for w in WHEELS} | {f"wheel_{w}_contact" for w in WHEELS}
    chassis = {}
    for el in list(root):
        name = el.get("name")
        if el.tag == "link" and (name in PLANAR_LINKS or name in wheel_links):
            root.remove(el)
        elif el.tag == "joint" and name in PLANAR_JOINTS:
            root.remove(el)
        elif el.tag == "joint" and el.find("child") is not None and el.find("child").get("link") in wheel_links:
            root.remove(el)
    for link in root.iter("link"):
        if link.get("name") == "base_link":
            box = link.find("visual/geometry/box")
            if box is not None:
                origin = link.find("visual/origin")
                chassis = {
                    "size": [float(v) for v in box.get("size").split()],
                    "pos": [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()],
                }
            total = _inertial(link)
            for c in wheels.centers:
                w = wheel_inertia(wheel_mass, wheels.radius, wheels.width)
                total = total - pin.SE3(np.eye(3), c).act(w)
            if not total.mass > 0 or np.min(np.linalg.eigvalsh(total.inertia)) <= 0:
                raise ScenarioError(
                    f"plant.wheel_mass: {wheel_mass} kg per wheel leaves the base of {robot.urdf_path} without a "
                    f"physical inertia (base mass {_inertial(link).mass} kg); use a lighter wheel"
                )
            _write_inertial(link, total)
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    if root.find(".//mimic") is not None:
        raise ScenarioError(f"mujoco world: {robot.urdf_path} has a mimic joint; lock it when mounting the arm")
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", discardvisual="true", fusestatic="true", balanceinertia="false")
    return ET.tostring(root, encoding="unicode"), wheels, chassis


def _surface_color(mu: float) -> list[float]:
    shade = float(np.clip(mu / 0.9, 0, 1))
    return [1 - shade, 0.8 * shade, 0.15, 0.5]


def mujoco_spec(robot, terrain: Terrain, contact: ContactParams, params: MujocoParams):
    """The MuJoCo model (an ``mujoco.MjSpec``) of ``robot`` on ``terrain``: see the module's text.

    Names: free joint ``base``, wheel hinges ``wheel_<w>`` and motors ``wheel_<w>_motor``, arm
    motors ``<joint>_motor``, ground joints ``ground_x``, ``ground_y``, ``ground_yaw``.
    """
    import mujoco

    text, wheels, chassis = robot_urdf_for_mujoco(robot, params.wheel_mass)
    spec = mujoco.MjSpec.from_string(text)
    spec.modelname = f"ssmm_{robot.model.name}"
    spec.option.timestep = params.timestep
    spec.option.gravity = np.asarray(robot.model.gravity.linear, dtype=float)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = params.impratio
    base = spec.body("base_link")
    base.add_freejoint(name="base")
    for name in robot.arm_joint_names:
        j = robot.joint(name)
        joint = spec.joint(name)
        joint.armature = float(robot.model.armature[j.idx_v])
        joint.damping = [float(robot.damping[j.idx_v]), 0.0, 0.0]  # linear (no polynomial terms)
    if chassis:
        base.add_geom(
            name="chassis",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[s / 2 for s in chassis["size"]],
            pos=chassis["pos"],
            rgba=[0.85, 0.55, 0.1, 1],
            mass=0.0,
            group=1,
        )
    base.explicitinertial = True
    weight = robot.total_mass * float(-robot.model.gravity.linear[2])
    wi = wheel_inertia(params.wheel_mass, wheels.radius, wheels.width)
    for w, c in zip(WHEELS, wheels.centers):
        body = base.add_body(name=f"wheel_{w}", pos=c)
        body.mass = params.wheel_mass
        body.ipos, body.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]  # the centre of mass on the axle
        body.inertia = np.diag(wi.inertia)
        body.explicitinertial = True
        if params.tyre_stiffness > 0:  # the tyre's deflection: a spring along the base's z
            load = weight / 4 - params.wheel_mass * float(-robot.model.gravity.linear[2])
            body.add_joint(
                name=f"tyre_{w}",
                type=mujoco.mjtJoint.mjJNT_SLIDE,
                axis=[0, 0, 1],
                stiffness=[params.tyre_stiffness, 0.0, 0.0],
                damping=[params.tyre_damping, 0.0, 0.0],
                springref=-load / params.tyre_stiffness,  # preloaded: at rest the wheel is where the URDF has it
            )
        body.add_joint(
            name=f"wheel_{w}",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 1, 0],
            frictionloss=contact.rolling_resistance * weight / 4 * wheels.radius,
        )
        body.add_geom(
            name=f"wheel_{w}",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[wheels.radius, wheels.width / 2, 0],
            quat=[np.sqrt(0.5), np.sqrt(0.5), 0, 0],  # the cylinder's axis along the body's y
            friction=[terrain.mu, 0.005, 0.0001],
            priority=1,
            condim=3,
            rgba=[0.1, 0.1, 0.1, 1],
            mass=0.0,
        )
        spec.add_actuator(name=f"wheel_{w}_motor", target=f"wheel_{w}", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    for name in robot.arm_joint_names:
        spec.add_actuator(name=f"{name}_motor", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    ground = spec.worldbody.add_body(name="ground")
    ground.mass = PLATFORM_MASS
    ground.ipos, ground.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    ground.inertia = [PLATFORM_INERTIA] * 3
    ground.explicitinertial = True
    for name, kind, axis in (
        ("ground_x", mujoco.mjtJoint.mjJNT_SLIDE, [1, 0, 0]),
        ("ground_y", mujoco.mjtJoint.mjJNT_SLIDE, [0, 1, 0]),
        ("ground_yaw", mujoco.mjtJoint.mjJNT_HINGE, [0, 0, 1]),
    ):
        ground.add_joint(name=name, type=kind, axis=axis)
    L = ROUGH_HALF_SIZE if terrain.rough_amplitude > 0 else GROUND_HALF_SIZE
    common = {"friction": [terrain.mu, 0.005, 0.0001], "priority": 0, "rgba": [0.55, 0.5, 0.42, 1], "mass": 0.0}
    if terrain.rough_amplitude > 0:
        cell = terrain.rough_cell
        n = int(np.ceil(2 * L / cell)) + 1
        xs = np.linspace(-L, L, n)
        X, Y = np.meshgrid(xs, xs)  # rows along y, columns along x (MuJoCo's layout)
        H = terrain.height(X, Y)
        lo, hi = float(H.min()), float(H.max())
        span = max(hi - lo, 1e-6)
        hf = spec.add_hfield(name="terrain", size=[L, L, span, 0.5], nrow=n, ncol=n)
        hf.userdata = ((H - lo) / span).ravel().tolist()
        ground.add_geom(
            name="ground", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain", pos=[0, 0, lo], **common
        )
    else:
        ground.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_BOX, size=[L, L, 0.5], pos=[0, 0, -0.5], **common)
    for k, patch in enumerate(terrain.patches):  # drawn only: the wheels carry the map's friction
        spec.worldbody.add_geom(
            name=f"patch_{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[patch.size[0] / 2, patch.size[1] / 2, 0.001],
            pos=[patch.center[0], patch.center[1], 0.001],
            contype=0,
            conaffinity=0,
            rgba=_surface_color(patch.mu),
            group=2,
        )
    spec.worldbody.add_light(pos=[0, 0, 30], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    return spec


def drive_torque(command, speed, rated: float, top: float) -> list[float]:
    """What a wheel drive delivers [N m] of its ``command`` at the wheel's ``speed`` [rad/s]: all of
    it up to the ``rated`` speed, then linearly less, nothing at the ``top`` speed, when it drives
    the wheel faster (braking and reversing always get all of it). Without such a curve a wheel
    that leaves the ground spins up without bound under a torque meant to move the robot.

    Plain floats: it runs every 2 ms of simulated time (1.7 us here, against 10 us with numpy's
    ufuncs).
    """
    span = top - rated
    return [
        c * min(1.0, max(0.0, (top - abs(w)) / span)) if c * w > 0 else c for c, w in zip(list(command), list(speed))
    ]


#: MuJoCo's warning messages of this process (newest last; MuJoCo's default handler would print
#: them and append them to ``MUJOCO_LOG.TXT`` in the current folder).
MESSAGES: collections.deque[str] = collections.deque(maxlen=100)


@functools.cache
def capture_mujoco_warnings() -> None:
    """Route MuJoCo's warning messages to :data:`MESSAGES` and the ``ssmm_pin.mujoco`` logger,
    instead of stdout and a ``MUJOCO_LOG.TXT`` in the current folder (once per process; the
    counts a run records come from ``MjData.warning``)."""
    import mujoco

    log = logging.getLogger("ssmm_pin.mujoco")

    def handler(message):
        MESSAGES.append(str(message))
        log.warning("MuJoCo: %s", message)

    mujoco.set_mju_user_warning(handler)


class MujocoPlant:
    """The :class:`~ssmm_pin.plant.world.World` contract on MuJoCo (see the module's text).

    Args:
        robot: the true robot (its URDF is what MuJoCo imports).
        terrain, contact, disturbance, duration, control_period: as :class:`~ssmm_pin.plant.Plant`.
        params: the MuJoCo world's own settings.
    """

    def __init__(
        self,
        robot,
        terrain: Terrain = Terrain(),
        contact: ContactParams = ContactParams(),
        disturbance: SpeedDisturbance = SpeedDisturbance(enabled=False),
        duration: float = 60.0,
        control_period: float = 0.05,
        params: MujocoParams = MujocoParams(),
    ):
        import mujoco

        capture_mujoco_warnings()
        n_sub = round(control_period / params.timestep)
        if n_sub < 1 or abs(n_sub * params.timestep - control_period) > 1e-9:
            raise ScenarioError(
                f"plant.mujoco_timestep: {params.timestep} s must divide the control period {control_period} s"
            )
        if duration <= 0:
            raise SsmmError(f"mujoco plant: duration must be > 0 s, got {duration}")
        self.robot, self.terrain, self.contact_params = robot, terrain, contact
        self.disturbance, self.params = disturbance, params
        self.duration, self.control_period, self.n_sub = float(duration), float(control_period), n_sub
        # the drives update their torque every drive_period: whole MuJoCo steps dividing the period
        k = max(1, round(params.drive_period / params.timestep))
        while n_sub % k:
            k -= 1
        self.drive_steps = k
        self.spec = mujoco_spec(robot, terrain, contact, params)
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        jnt = {m.joint(i).name: m.joint(i) for i in range(m.njnt)}
        self._base_q, self._base_v = int(jnt["base"].qposadr[0]), int(jnt["base"].dofadr[0])
        self._ground_q = [int(jnt[n].qposadr[0]) for n in ("ground_x", "ground_y", "ground_yaw")]
        self._ground_v = [int(jnt[n].dofadr[0]) for n in ("ground_x", "ground_y", "ground_yaw")]
        self._wheel_q = np.array([int(jnt[f"wheel_{w}"].qposadr[0]) for w in WHEELS])
        self._ground_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ground")
        self._ground_geom_pos = m.geom_pos[self._ground_geom].copy()
        self._wheel_geoms = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"wheel_{w}") for w in WHEELS])
        self._wheel_bodies = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"wheel_{w}") for w in WHEELS])
        self._arm_q = np.array([int(jnt[n].qposadr[0]) for n in robot.arm_joint_names])
        self._arm_v = np.array([int(jnt[n].dofadr[0]) for n in robot.arm_joint_names])
        self._pin_arm_v = np.array([robot.joint(n).idx_v for n in robot.arm_joint_names])
        jx, jy, jyaw = (robot.joint(n) for n in PLANAR_JOINTS)
        self._pin_yaw = jyaw
        self._pin_xy_v = (jx.idx_v, jy.idx_v)
        self._b2 = float(robot.damping[jx.idx_v])
        self._b1 = float(robot.damping[jyaw.idx_v])
        # The base's viscous friction acts on its velocity relative to the ground: MuJoCo's
        # (implicit) dof damping on the world velocity, plus b * (ground velocity) applied.
        m.dof_damping[self._base_v : self._base_v + 6] = [self._b2, self._b2, 0.0, 0.0, 0.0, self._b1]
        self._wheel_v = np.array([int(jnt[f"wheel_{w}"].dofadr[0]) for w in WHEELS])
        wheel_y = m.body_pos[self._wheel_bodies, 1]
        self.track = float(np.ptp(wheel_y))
        self.wheel_radius = float(m.geom_size[self._wheel_geoms[0]][0])
        self._left = wheel_y > 0
        self.base_height = float(robot.frame_position(robot.configuration(), "base_link")[2])
        self.reset(robot.configuration())

    # ------------------------------------------------------------------ state
    def reset(self, q0: np.ndarray, v0: np.ndarray | None = None) -> Measurement:
        """Put the robot at ``q0`` on the ground (at rest unless ``v0``), let it settle onto its
        wheels for ``settle_time`` with the arm held at ``q0``, and start the clock at 0."""
        import mujoco

        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        m.geom_pos[self._ground_geom] = self._ground_geom_pos
        q0 = np.asarray(q0, dtype=float)
        x, y, yaw = self.robot.base_pose(q0)
        z0 = self.base_height + float(np.max(self.terrain.height(np.array([x]), np.array([y]))))
        if self.terrain.rough_amplitude > 0:  # start above the highest point under the wheels
            c, s = np.cos(yaw), np.sin(yaw)
            wx = x + c * self.robot_wheels[:, 0] - s * self.robot_wheels[:, 1]
            wy = y + s * self.robot_wheels[:, 0] + c * self.robot_wheels[:, 1]
            z0 = self.base_height + float(np.max(self.terrain.height(wx, wy))) + 0.005
        d.qpos[self._base_q : self._base_q + 3] = [x, y, z0]
        d.qpos[self._base_q + 3 : self._base_q + 7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        d.qpos[self._arm_q] = self.robot.arm_positions(q0)  # a continuous joint's hinge angle too
        self.t = 0.0
        self._slip = np.zeros(2)
        self._start = (np.full(7, np.nan), np.full(4, np.nan), np.full(3, np.nan))
        self.last_mu = np.full(4, np.nan)
        self.ctrl = np.zeros(m.nu)
        mujoco.mj_forward(m, d)
        arm_q = d.qpos[self._arm_q].copy()
        for _ in range(int(round(self.params.settle_time / self.params.timestep))):
            d.qpos[self._arm_q], d.qvel[self._arm_v] = arm_q, 0.0
            d.qvel[self._base_v : self._base_v + 2] = 0.0
            d.qvel[self._base_v + 5] = 0.0
            mujoco.mj_step(m, d)
        d.qpos[self._arm_q], d.qvel[self._arm_v] = arm_q, 0.0
        if v0 is not None:
            v0 = np.asarray(v0, dtype=float)
            R = self._rotation()
            d.qvel[self._base_v : self._base_v + 2] = v0[list(self._pin_xy_v)]
            d.qvel[self._base_v + 3 : self._base_v + 6] = R.T @ np.array([0.0, 0.0, v0[self._pin_yaw.idx_v]])
            d.qvel[self._arm_v] = v0[self._pin_arm_v]
            rolling = (R.T @ np.r_[v0[list(self._pin_xy_v)], 0.0])[0] / self.wheel_radius
            d.qvel[self._wheel_v] = rolling
        d.time = 0.0
        mujoco.mj_forward(m, d)
        return self.measure()

    @property
    def robot_wheels(self) -> np.ndarray:
        """Wheel centres in the base frame (4, 2) [m]."""
        return np.array([self.model.body_pos[b][:2] for b in self._wheel_bodies])

    def base_pose3d(self) -> np.ndarray:
        """The base's world position [m] and orientation quaternion (w, x, y, z)."""
        return self.data.qpos[self._base_q : self._base_q + 7].copy()

    def _rotation(self) -> np.ndarray:
        import mujoco

        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, self.data.qpos[self._base_q + 3 : self._base_q + 7])
        return R.reshape(3, 3)

    def measure(self) -> Measurement:
        """The planar base state (x, y, yaw and their world rates) and the arm's joints, in the
        true robot's Pinocchio layout: what the controllers measure on our plant too."""
        d, r = self.data, self.robot
        R = self._rotation()
        c = np.zeros(r.nv)  # every joint's position, then q on the manifold
        c[list(self._pin_xy_v)] = d.qpos[self._base_q : self._base_q + 2]
        c[self._pin_yaw.idx_v] = np.arctan2(R[1, 0], R[0, 0])
        c[self._pin_arm_v] = d.qpos[self._arm_q]
        q = r.from_coordinates(c)
        v = np.zeros(r.nv)
        v[list(self._pin_xy_v)] = d.qvel[self._base_v : self._base_v + 2]
        v[self._pin_yaw.idx_v] = (R @ d.qvel[self._base_v + 3 : self._base_v + 6])[2]
        v[self._pin_arm_v] = d.qvel[self._arm_v]
        return Measurement(t=self.t, q=q, v=v)

    def wheel_positions(self) -> np.ndarray:
        """World (x, y) of the wheel centres (4, 2) [m]."""
        return self.data.xpos[self._wheel_bodies, :2].copy()

    def wheel_torques(self, u: np.ndarray) -> np.ndarray:
        """Wheel motor torques fl, fr, rl, rr [N m] of ``u = [tau_b, F_b, ...]`` (skid-steer
        relation: side traction ``F_b/2 -+ tau_b/W``, half per wheel, times the radius)."""
        tau_b, F_b = float(u[0]), float(u[1])
        left, right = F_b / 2 - tau_b / self.track, F_b / 2 + tau_b / self.track
        return np.where(self._left, left, right) / 2 * self.wheel_radius

    def _move_ground(self, dv: float, dw: float) -> None:
        """Set the platform's velocity so the ground under the base moves by ``dv`` along the
        heading [m/s] and turns at ``dw`` [rad/s] about the base; and the base's viscous friction
        relative to it.

        The platform's hinge is first moved under the base, and its geom back by as much in the
        platform's frame, so the ground stays where it is in the world: then the ground turns
        about the base for the whole period (a hinge far away would sweep the ground point under
        the base sideways at ``dw^2`` times the distance).
        """
        import mujoco

        m, d = self.model, self.data
        p = d.qpos[self._base_q : self._base_q + 2]
        g = self._ground_geom
        ground_world = d.geom_xpos[g].copy()
        d.qpos[self._ground_q[:2]] = p
        c, s = np.cos(d.qpos[self._ground_q[2]]), np.sin(d.qpos[self._ground_q[2]])
        rel = ground_world[:2] - p
        m.geom_pos[g, :2] = [c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]]
        heading = self._rotation()[:2, 0]
        heading = heading / np.linalg.norm(heading)
        d.qvel[self._ground_v] = [dv * heading[0], dv * heading[1], dw]
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self._base_v : self._base_v + 2] = self._b2 * dv * heading
        d.qfrc_applied[self._base_v + 5] = self._b1 * dw
        mujoco.mj_kinematics(m, d)

    def _check_on_ground(self) -> None:
        d = self.data
        g = self._ground_geom
        R = d.geom_xmat[g].reshape(3, 3)
        local = (R.T @ (d.qpos[self._base_q : self._base_q + 3] - d.geom_xpos[g]))[:2]
        half = ROUGH_HALF_SIZE if self.terrain.rough_amplitude > 0 else GROUND_HALF_SIZE
        if np.max(np.abs(local)) > half - 2.0:
            raise SimulationError(
                f"mujoco plant: at t = {self.t:.2f} s the robot is at {local.round(1)} m on a ground of "
                f"+-{half} m (it drove, or the slip carried it, off the simulated ground)"
            )

    def warnings(self) -> dict[str, int]:
        """How many times each of MuJoCo's :data:`WARNINGS` was raised since the last reset."""
        import mujoco

        counts = {name: int(self.data.warning[int(getattr(mujoco.mjtWarning, name))].number) for name in WARNINGS}
        return {name: n for name, n in counts.items() if n}

    def _check_warnings(self) -> None:
        """Record MuJoCo's warnings of the last period; a reset is a :class:`SimulationError`."""
        for name in RESET_WARNINGS:
            if self.warnings().get(name):
                raise SimulationError(
                    f"mujoco plant: {WARNINGS[name]} ({name}) in the period ending at t = {self.t:.3f} s; "
                    "the run cannot go on from a reset world (reduce plant.mujoco_timestep, or check the "
                    "inputs and the model's inertias)"
                )

    def advance(self, u: np.ndarray) -> Measurement:
        """Hold ``u`` for one control period (MuJoCo steps in one call); the next measurement.

        Raises:
            SsmmError: ``u`` has the wrong size or is not finite (nothing is applied).
            SimulationError: the simulation became non-finite, MuJoCo reset it (its warnings
                :data:`RESET_WARNINGS`), or the robot left the ground.
        """
        import mujoco

        u = np.asarray(u, dtype=float).ravel()
        r, m, d = self.robot, self.model, self.data
        if u.shape != (r.nu,) or not np.all(np.isfinite(u)):
            raise SsmmError(f"mujoco plant: input u must be {r.nu} finite values, got {u}")
        self._slip = np.asarray(self.disturbance.at(self.t, self.duration), dtype=float)
        self._start = (
            self.base_pose3d(),
            d.qpos[self._wheel_q].copy(),
            self.ground_pose(),
        )  # the measurement's instant
        self._move_ground(*self._slip)
        xy = self.wheel_positions()
        self.last_mu = self.terrain.mu_at(xy[:, 0], xy[:, 1])
        m.geom_friction[self._wheel_geoms, 0] = self.last_mu
        tau = self.wheel_torques(u).tolist()
        d.ctrl[4:] = u[2:]
        rated, top = self.params.wheel_rated_speed, self.params.wheel_max_speed
        qvel, wheel_v, ctrl = d.qvel, self._wheel_v.tolist(), d.ctrl
        for _ in range(self.n_sub // self.drive_steps):  # the drives' torque-speed curve
            ctrl[:4] = drive_torque(tau, [qvel[i] for i in wheel_v], rated, top)
            mujoco.mj_step(m, d, nstep=self.drive_steps)
        self.t += self.control_period
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            raise SimulationError(f"mujoco plant: the state became non-finite at t = {self.t:.3f} s (input {u})")
        self._check_warnings()
        self._check_on_ground()
        return self.measure()

    def set_brakes(self, on: bool, torque: float = 100.0) -> None:
        """Brake the wheels (a Coulomb friction ``torque`` [N m] on each hinge) or release them
        (back to the rolling resistance)."""
        m = self.model
        if not hasattr(self, "_rolling"):
            self._rolling = m.dof_frictionloss[self._wheel_v].copy()
        m.dof_frictionloss[self._wheel_v] = torque if on else self._rolling

    def record(self) -> dict[str, np.ndarray]:
        """The slip and the friction under the wheels of the last period, plus what only this
        world has, at the period's start (the instant of the measurement the controller acted
        on): ``body`` (base position [m] and quaternion w, x, y, z), ``wheel_angle`` [rad] and
        ``ground`` (:meth:`ground_pose`), and ``warnings``: MuJoCo's warnings so far (a count)."""
        body, wheels, ground = self._start
        return {
            "slip": self._slip.copy(),
            "mu": np.asarray(self.last_mu, dtype=float),
            "body": body.copy(),
            "wheel_angle": wheels.copy(),
            "ground": ground.copy(),
            "warnings": np.array([sum(self.warnings().values())], dtype=float),
        }

    def ground_pose(self) -> np.ndarray:
        """Where the slip has carried the ground: x [m], y [m], yaw [rad] of its geom, which
        starts at the world's origin (a terrain point (x0, y0) is now at this pose times it)."""
        g = self._ground_geom
        R = self.data.geom_xmat[g].reshape(3, 3)
        return np.array([*self.data.geom_xpos[g, :2], np.arctan2(R[1, 0], R[0, 0])])

    def describe(self) -> dict:
        """``engine`` "mujoco", its version, time step and settings, the disturbance's step times."""
        import mujoco

        return {
            "engine": "mujoco",
            "mujoco_version": mujoco.__version__,
            "timestep": self.params.timestep,
            "wheel_mass": self.params.wheel_mass,
            "impratio": self.params.impratio,
            "rough_terrain": self.terrain.rough_amplitude > 0,
            "disturbance_step_times": self.disturbance.step_times(self.duration),
            "codegen": False,
        }

    def model_files(self) -> dict[str, str]:
        """The MuJoCo model as MJCF, for the run folder (to read, or to open in MuJoCo's viewer:
        MuJoCo writes 6 significant digits). A rough terrain's heights are left out of it (the
        scenario's seed and amplitude give them); the ground is then the flat box."""
        if self.terrain.rough_amplitude > 0:
            flat = mujoco_spec(
                self.robot,
                dataclasses.replace(self.terrain, rough_amplitude=0.0),
                self.contact_params,
                self.params,
            )
            return {"mujoco_world.xml": flat.to_xml()}
        return {"mujoco_world.xml": self.spec.to_xml()}
