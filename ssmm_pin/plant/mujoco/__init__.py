"""An independent world: the SSMM on MuJoCo, with real wheels on a ground that can slip.

The MuJoCo model is built by the program from the robot's URDF (the paper's, or the composed URDF
of another arm), read by MuJoCo's own URDF importer (:mod:`~ssmm_pin.plant.mujoco.urdf`), then
completed (:mod:`~ssmm_pin.plant.mujoco.spec`) with what a wheeled robot on real ground has and
our Pinocchio plant models by a force law (:mod:`ssmm_pin.dynamics.contact`):

- the base is **free-floating** (MuJoCo free joint): it can pitch, roll and bounce;
- four **wheels** are bodies on hinge joints (axis along the base's y) with cylinder geoms in
  contact with the ground. Their mass ``wheel_mass`` is taken out of the base's inertial (with the
  parallel-axis terms), so base + locked wheels is exactly the URDF's base body. Each sits on a
  preloaded vertical spring-damper, its **tyre** (at rest the wheel is where the URDF puts it);
- the wheel **drives** deliver the commanded torque up to a rated speed and less above it
  (:func:`drive_torque`), updated every ``drive_period``;
- the arm's joints keep the URDF's damping; the armature is Pinocchio's (not in the URDF);
  gravity is Pinocchio's (Table 3's, not MuJoCo's default);
- the paper's input ``u = [tau_b, F_b, arm torques]`` drives wheel motors through the skid-steer
  relation (:func:`~ssmm_pin.dynamics.contact.side_tractions`, the same as our plant's), each side's
  traction split over its two wheels, times the wheel radius;
- rolling resistance ``c_rr`` is a Coulomb friction torque of each wheel's hinge,
  ``c_rr N r`` with ``N`` the wheel's static load; the paper's lumped viscous friction b1 (yaw)
  and b2 (plane) acts on the base's velocity relative to the ground, as in our plant;
- the **ground is a platform** (slides x, y and a hinge about z) that carries the robot.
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

Time step and solver are :class:`MujocoParams`: ``implicitfast``, elliptic friction cones with
``impratio`` (less tangential creep of the soft contacts), MuJoCo's default contact softness.
Why the time step is what it is, and how this world compares with ours: ``docs/howto/mujoco.md``.
The runtime world is :class:`MujocoPlant` (:mod:`~ssmm_pin.plant.mujoco.plant`). mujoco itself
is imported only when a world is built.
"""

from ssmm_pin.plant.mujoco.diagnostics import MESSAGES, RESET_WARNINGS, WARNINGS, capture_mujoco_warnings
from ssmm_pin.plant.mujoco.drive import drive_torque
from ssmm_pin.plant.mujoco.params import MujocoParams
from ssmm_pin.plant.mujoco.plant import MujocoPlant
from ssmm_pin.plant.mujoco.spec import mujoco_spec
from ssmm_pin.plant.mujoco.urdf import WheelGeometry, robot_urdf_for_mujoco, wheel_geometry, wheel_inertia

__all__ = [
    "MESSAGES",
    "RESET_WARNINGS",
    "WARNINGS",
    "MujocoParams",
    "MujocoPlant",
    "WheelGeometry",
    "capture_mujoco_warnings",
    "drive_torque",
    "mujoco_spec",
    "robot_urdf_for_mujoco",
    "wheel_geometry",
    "wheel_inertia",
]
