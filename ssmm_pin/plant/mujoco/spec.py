"""The MuJoCo model (an ``mujoco.MjSpec``) of the robot on its ground, built by program.

Names: free joint ``base``, wheel hinges ``wheel_<w>`` and motors ``wheel_<w>_motor``, tyre slides
``tyre_<w>``, arm motors ``<joint>_motor``, ground joints ``ground_x``, ``ground_y``,
``ground_yaw``, ground geom ``ground``, friction patches ``patch_<k>`` (drawn only).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ssmm_pin.dynamics.contact import WHEELS, ContactParams
from ssmm_pin.plant.mujoco.params import MujocoParams
from ssmm_pin.plant.mujoco.urdf import WheelGeometry, robot_urdf_for_mujoco, wheel_inertia
from ssmm_pin.plant.terrain import Terrain

if TYPE_CHECKING:
    import mujoco

    from ssmm_pin.model.robot import Robot

#: Half size of the simulated ground [m]: the platform's flat box, and its heightfield on rough
#: terrain (sampled every ``Terrain.rough_cell``, so kept smaller).
GROUND_HALF_SIZE, ROUGH_HALF_SIZE = 500.0, 80.0
#: Mass [kg] and rotational inertia [kg m^2] of the ground platform: heavy enough not to feel the
#: robot between two settings of its velocity, light enough for MuJoCo's solver (a much heavier
#: platform made the contacts jitter: the robot crept and turned at rest).
PLATFORM_MASS, PLATFORM_INERTIA = 1e4, 1e6
#: MuJoCo's friction of the wheels and the ground after the sliding one: torsional, rolling.
TORSIONAL_FRICTION, ROLLING_FRICTION = 0.005, 0.0001


def ground_half_size(terrain: Terrain) -> float:
    """Half the side of the simulated ground [m] on ``terrain``."""
    return ROUGH_HALF_SIZE if terrain.rough_amplitude > 0 else GROUND_HALF_SIZE


def _surface_color(mu: float) -> list[float]:
    shade = float(np.clip(mu / 0.9, 0, 1))
    return [1 - shade, 0.8 * shade, 0.15, 0.5]


def _set_options(spec: mujoco.MjSpec, robot: Robot, params: MujocoParams) -> None:
    """Time step, Pinocchio's gravity, ``implicitfast``, elliptic cones and ``impratio``."""
    import mujoco

    spec.modelname = f"ssmm_{robot.model.name}"
    spec.option.timestep = params.timestep
    spec.option.gravity = np.asarray(robot.model.gravity.linear, dtype=float)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = params.impratio


def _arm_joints(spec: mujoco.MjSpec, robot: Robot) -> None:
    """The arm's joints: Pinocchio's armature (not in the URDF), the URDF's damping."""
    for name in robot.arm_joint_names:
        j = robot.joint(name)
        joint = spec.joint(name)
        joint.armature = float(robot.model.armature[j.idx_v])
        joint.damping = [float(robot.damping[j.idx_v]), 0.0, 0.0]  # linear (no polynomial terms)


def _chassis(base: mujoco.MjsBody, chassis: dict) -> None:
    """The base's visual box, drawn (no mass)."""
    import mujoco

    base.add_geom(
        name="chassis",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[s / 2 for s in chassis["size"]],
        pos=chassis["pos"],
        rgba=[0.85, 0.55, 0.1, 1],
        mass=0.0,
        group=1,
    )


def _wheel(
    spec: mujoco.MjSpec,
    base: mujoco.MjsBody,
    robot: Robot,
    w: str,
    center: np.ndarray,
    wheels: WheelGeometry,
    terrain: Terrain,
    contact: ContactParams,
    params: MujocoParams,
) -> None:
    """Wheel ``w``: a body at ``center`` on its tyre (a preloaded slide along the base's z), a
    hinge with the rolling resistance as Coulomb friction, a cylinder geom, a motor."""
    import mujoco

    g = float(-robot.model.gravity.linear[2])
    weight = robot.total_mass * g
    wi = wheel_inertia(params.wheel_mass, wheels.radius, wheels.width)
    body = base.add_body(name=f"wheel_{w}", pos=center)
    body.mass = params.wheel_mass
    body.ipos, body.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]  # the centre of mass on the axle
    body.inertia = np.diag(wi.inertia)
    body.explicitinertial = True
    if params.tyre_stiffness > 0:  # the tyre's deflection: a spring along the base's z
        load = weight / 4 - params.wheel_mass * g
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
        friction=[terrain.mu, TORSIONAL_FRICTION, ROLLING_FRICTION],
        priority=1,
        condim=3,
        rgba=[0.1, 0.1, 0.1, 1],
        mass=0.0,
    )
    spec.add_actuator(name=f"wheel_{w}_motor", target=f"wheel_{w}", trntype=mujoco.mjtTrn.mjTRN_JOINT)


def _ground(spec: mujoco.MjSpec, terrain: Terrain) -> None:
    """The ground: a heavy platform on slides x, y and a hinge about z (the slip moves it), its
    geom a flat box or, on rough terrain, a heightfield of the terrain's heights."""
    import mujoco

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
    L = ground_half_size(terrain)
    common = {
        "friction": [terrain.mu, TORSIONAL_FRICTION, ROLLING_FRICTION],
        "priority": 0,
        "rgba": [0.55, 0.5, 0.42, 1],
        "mass": 0.0,
    }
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


def _patches(spec: mujoco.MjSpec, terrain: Terrain) -> None:
    """The friction patches, drawn only: the wheels carry the map's friction."""
    import mujoco

    for k, patch in enumerate(terrain.patches):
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


def mujoco_spec(robot: Robot, terrain: Terrain, contact: ContactParams, params: MujocoParams) -> mujoco.MjSpec:
    """The MuJoCo model (an ``mujoco.MjSpec``) of ``robot`` on ``terrain``: what it holds is in
    :mod:`ssmm_pin.plant.mujoco`, its names in this module's text.

    Returns:
        The ``mujoco.MjSpec``, not compiled (``spec.compile()`` gives the ``MjModel``).
    """
    import mujoco

    text, wheels, chassis = robot_urdf_for_mujoco(robot, params.wheel_mass)
    spec = mujoco.MjSpec.from_string(text)
    _set_options(spec, robot, params)
    base = spec.body("base_link")
    base.add_freejoint(name="base")
    _arm_joints(spec, robot)
    if chassis:
        _chassis(base, chassis)
    base.explicitinertial = True
    for w, c in zip(WHEELS, wheels.centers):
        _wheel(spec, base, robot, w, c, wheels, terrain, contact, params)
    for name in robot.arm_joint_names:
        spec.add_actuator(name=f"{name}_motor", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    _ground(spec, terrain)
    _patches(spec, terrain)
    spec.worldbody.add_light(pos=[0, 0, 30], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    return spec
