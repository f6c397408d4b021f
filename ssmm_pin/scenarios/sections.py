"""The scenario's own sections (the others are the parameter dataclasses of the parts they set).

``[path]`` :class:`PathSpec`, ``[mismatch]`` :class:`Mismatch`, ``[timing]`` :class:`Timing`,
``[plant]`` :class:`PlantSpec` (its ``[plant.mujoco]`` table is the MuJoCo world's own
:class:`~ssmm_pin.plant.mujoco.MujocoParams`), ``[control]`` :class:`ControlSpec` (every
:class:`~ssmm_pin.control.NmpcParams` setting but the weights), ``[weights]`` :class:`MpcWeights`
(each MPC's weights), ``[model]`` :class:`ModelSpec` and ``[initial]``
:class:`Initial`. Each validates itself; :mod:`ssmm_pin.scenarios.config` reads the tables.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from ssmm_pin.control import DISTURBANCE_MODELS, MPCS
from ssmm_pin.control.nmpc.params import WEIGHT_FIELDS, NmpcParams, NmpcWeights
from ssmm_pin.errors import ScenarioError
from ssmm_pin.model.variants import PAPER_MISMATCH
from ssmm_pin.plant.mujoco import MujocoParams
from ssmm_pin.plant.world import ENGINES

#: The path's lengths and times, each > 0, and their units.
_PATH_UNITS = {"radius": "m", "speed": "m/s", "length": "m", "width": "m", "period": "s", "side": "m", "turn_time": "s"}


@dataclass(frozen=True)
class PathSpec:
    """The base's path; every length and time is > 0.

    Attributes:
        kind: "circle" (radius, speed), "lemniscate" (length, width, period) or "square" (side,
            speed, turn_time).
        radius: the circle's radius [m].
        speed: speed along the circle or the square's sides [m/s].
        length: the lemniscate's length along x [m].
        width: the lemniscate's width along y [m].
        period: time of one lap of the lemniscate [s].
        side: the square's side [m].
        turn_time: time of the square's turn in place at a corner [s].
    """

    kind: str = "circle"
    radius: float = 15.0
    speed: float = 0.5
    length: float = 30.0
    width: float = 15.0
    period: float = 190.0
    side: float = 20.0
    turn_time: float = 6.0

    def __post_init__(self):
        if self.kind not in ("circle", "lemniscate", "square"):
            raise ScenarioError(f"path.kind: unknown path '{self.kind}' (valid: circle, lemniscate, square)")
        for name, unit in _PATH_UNITS.items():
            if not getattr(self, name) > 0:
                raise ScenarioError(f"path.{name}: must be > 0 {unit}, got {getattr(self, name)}")

    def build(self):
        from ssmm_pin.reference import Circle, Lemniscate, SquarePath

        if self.kind == "circle":
            return Circle(self.radius, self.speed)
        if self.kind == "lemniscate":
            return Lemniscate(self.length, self.width, self.period)
        return SquarePath(self.side, self.speed, self.turn_time)


@dataclass(frozen=True)
class ReferenceSpec:
    """A base trajectory from outside, instead of ``[path]``: a planner's CSV file or waypoints
    (:mod:`ssmm_pin.reference.trajectory`). Its feasibility is checked against the robot's velocity
    limits and input bounds before a run starts.

    Attributes:
        file: a CSV file with the columns ``t, x, y`` and optionally ``yaw``, the arm's joints or
            ``ee_x, ee_y, ee_z`` (arm columns replace the ``[arm]`` square); speeds by a cubic
            spline. A relative path is taken from the working directory.
        waypoints: points ``[x, y]`` [m] the base drives through along a cubic spline, from rest to
            rest, with a trapezoidal speed profile.
        speed: the waypoints' cruise speed [m/s].
        accel: the waypoints' acceleration and deceleration [m/s^2].
    """

    file: str = ""
    waypoints: tuple[tuple[float, float], ...] = ()
    speed: float = 0.5
    accel: float = 0.25

    def __post_init__(self):
        if self.file and self.waypoints:
            raise ScenarioError("reference: give a file or waypoints, not both")
        if self.waypoints and len(self.waypoints) < 2:
            raise ScenarioError(f"reference.waypoints: needs at least 2 points [x, y], got {list(self.waypoints)}")
        if not (self.speed > 0 and self.accel > 0):
            raise ScenarioError(f"reference: speed ({self.speed} m/s) and accel ({self.accel} m/s^2) must be > 0")

    @property
    def active(self) -> bool:
        """Whether it replaces ``[path]``."""
        return bool(self.file or self.waypoints)

    def build(self, robot):
        """The base trajectory and the arm's (``None``: the ``[arm]`` square), checked feasible.

        Raises:
            TrajectoryError: a bad file or points; InfeasibleTrajectoryError: the robot cannot follow.
        """
        from ssmm_pin.reference import check_feasible, read_csv, waypoints_trajectory

        if self.file:
            base, arm = read_csv(self.file, robot)
        else:
            base, arm = waypoints_trajectory(self.waypoints, self.speed, self.accel), None
        check_feasible(robot, base, arm)
        return base, arm


@dataclass(frozen=True)
class Mismatch:
    """Model mismatch of section 6.3: relative changes applied to the controller's model.

    Attributes:
        enabled: predict with the mismatched model.
        base_mass: relative change of the base's mass (> -1).
        arm_mass: relative change of the arm links' masses (> -1).
        base_inertia: relative change of the base's yaw inertia (> -1).
        link1_length: relative change of the first arm link's length (> -1).
    """

    enabled: bool = False
    base_mass: float = PAPER_MISMATCH["base_mass"]
    arm_mass: float = PAPER_MISMATCH["arm_mass"]
    base_inertia: float = PAPER_MISMATCH["base_inertia"]
    link1_length: float = PAPER_MISMATCH["link1_length"]

    def __post_init__(self):
        for f in PAPER_MISMATCH:
            if getattr(self, f) <= -1:
                raise ScenarioError(f"mismatch.{f}: a relative change must be > -1, got {getattr(self, f)}")


@dataclass(frozen=True)
class Timing:
    """Time steps.

    Attributes:
        plant_dt: integration step of our plant [s].
        control_period: zero-order hold of the controller [s], a multiple of ``plant_dt``; also
            the NMPC's interval length.
    """

    plant_dt: float = 0.001
    control_period: float = 0.05

    def __post_init__(self):
        if not (self.plant_dt > 0 and self.control_period > 0):
            raise ScenarioError("timing: plant_dt and control_period must be > 0 s")
        n = round(self.control_period / self.plant_dt)
        if n < 1 or abs(n * self.plant_dt - self.control_period) > 1e-9:
            raise ScenarioError(
                f"timing: control_period {self.control_period} s must be a multiple of plant_dt {self.plant_dt} s"
            )


#: The flat spelling of the MuJoCo world's keys in ``[plant]`` (read as ``[plant.mujoco]``).
_FLAT_MUJOCO_KEYS = {
    "mujoco_timestep": "timestep",
    "mujoco_impratio": "impratio",
    **{k: k for k in ("wheel_mass", "settle_time", "tyre_stiffness", "tyre_damping")},
    **{k: k for k in ("wheel_rated_speed", "wheel_max_speed", "drive_period")},
}


@dataclass(frozen=True)
class PlantSpec:
    """Which world runs the scenario.

    Attributes:
        engine: "pinocchio" (our plant: Pinocchio's ABA and our wheel-terrain law,
            :class:`~ssmm_pin.plant.Plant`) or "mujoco" (MuJoCo with real wheels,
            :class:`~ssmm_pin.plant.mujoco.MujocoPlant`).
        mujoco: the MuJoCo world's settings, the ``[plant.mujoco]`` table
            (:class:`~ssmm_pin.plant.mujoco.MujocoParams`). The flat spelling in
            ``[plant]`` (``mujoco_timestep``, ``mujoco_impratio``, ``wheel_mass``...) is read as it.
    """

    key_aliases: ClassVar[dict[str, tuple[str, ...]]] = {old: ("mujoco", new) for old, new in _FLAT_MUJOCO_KEYS.items()}

    engine: str = "pinocchio"
    mujoco: MujocoParams = field(default_factory=MujocoParams)

    def __post_init__(self):
        if self.engine not in ENGINES:
            raise ScenarioError(f"plant.engine: unknown engine '{self.engine}' (valid: {', '.join(ENGINES)})")

    def mujoco_params(self) -> MujocoParams:
        """The MuJoCo world's settings (:attr:`mujoco`)."""
        return self.mujoco


@dataclass(frozen=True)
class ControlSpec(NmpcParams):
    """The NMPC's settings: every field of :class:`~ssmm_pin.control.NmpcParams` but the weights,
    with its defaults (so a run folder's ``scenario.toml`` records the values the controller used),
    and which NMPC the name "nmpc" builds. ``dt`` is no key: the NMPC's interval is
    ``timing.control_period``; nor are the weights: each MPC has its own (``[weights]``,
    :class:`MpcWeights`).

    Attributes:
        disturbance_model: "none" (the plain NMPC) or "input": "nmpc" predicts with an
            input-disturbance estimate, as "ofnmpc" does (and with its weights,
            ``[weights.ofnmpc]``).
    """

    derived_keys: ClassVar[dict[str, str]] = {
        "dt": "the NMPC's interval is the control period: set timing.control_period",
        **{
            name: f"each MPC has its own weights, weights.nmpc.{name}, weights.rnmpc.{name} and weights.ofnmpc.{name}; "
            f"control.{name} (as older run folders hold it) is read as every MPC's"
            for name in WEIGHT_FIELDS
        },
    }

    disturbance_model: str = "none"

    def __post_init__(self):
        if self.disturbance_model not in DISTURBANCE_MODELS:
            raise ScenarioError(
                f"control.disturbance_model: unknown '{self.disturbance_model}' (valid: {', '.join(DISTURBANCE_MODELS)}: "
                "'input' makes the NMPC predict with an input-disturbance estimate, as 'ofnmpc')"
            )
        super().__post_init__()  # the solver settings, validated where they are defined

    def mpc(self, name: str) -> str:
        """The MPC the controller name ``name`` builds with these settings (whose weights it
        takes): "nmpc" with ``disturbance_model = "input"`` is the offset-free one."""
        return "ofnmpc" if name == "nmpc" and self.disturbance_model == "input" else name

    def nmpc_options(self) -> dict:
        """Keyword arguments for :class:`~ssmm_pin.control.NmpcParams` but ``dt`` (the control
        period, which :func:`~ssmm_pin.control.make_controller` takes) and the weights (the
        MPC's own, :meth:`MpcWeights.of`)."""
        skip = ("dt", "disturbance_model", *WEIGHT_FIELDS)
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in skip}


@dataclass(frozen=True)
class MpcWeights:
    """Each MPC's weights (:class:`~ssmm_pin.control.nmpc.NmpcWeights`: ``q_pos``, ``q_vel``,
    ``q_u``, ``p_n``, ``p_n_vel``; Table 2's by default), the ``[weights.nmpc]``,
    ``[weights.rnmpc]`` and ``[weights.ofnmpc]`` tables. They start from the gains file of the
    scenario's world (``ssmm-pin tune --controller nmpc | rnmpc | ofnmpc``); ``--gains paper``
    puts Table 2's back. Data of the compiled OCP: another set compiles nothing.

    Attributes:
        nmpc: the NMPC's weights.
        rnmpc: the R-NMPC's (its NMPC's).
        ofnmpc: the offset-free NMPC's.
    """

    nmpc: NmpcWeights = field(default_factory=NmpcWeights)
    rnmpc: NmpcWeights = field(default_factory=NmpcWeights)
    ofnmpc: NmpcWeights = field(default_factory=NmpcWeights)

    def of(self, mpc: str) -> NmpcWeights:
        """The weights of the MPC ``mpc`` (one of :data:`MPCS`)."""
        if mpc not in MPCS:
            raise ScenarioError(f"weights: unknown MPC '{mpc}' (valid: {', '.join(MPCS)})")
        return getattr(self, mpc)


@dataclass(frozen=True)
class ModelSpec:
    """What the controllers predict with.

    Attributes:
        file: a model file of ``ssmm-pin identify`` (:mod:`ssmm_pin.identification`;
            empty: the robot's nominal model), whose values replace those entries of the NMPC's
            and the ADRC's nominal model (data: no recompile). A relative path is taken from the
            working directory; a name that is no file there is a shipped model's
            (:func:`~ssmm_pin.scenarios.gains.available_models`: ``mujoco``, ``pinocchio``,
            each identified from an excitation run of that world).
    """

    file: str = ""

    def path(self) -> Path | None:
        """The model file read (``file``, or the shipped model of that name); None without one."""
        if not self.file:
            return None
        from ssmm_pin.scenarios.gains import available_models

        path = Path(self.file)
        shipped = available_models()
        return shipped[self.file] if not path.exists() and self.file in shipped else path

    def values(self) -> dict[str, float]:
        """The model file's values (empty without a file).

        Raises:
            ScenarioError: the file is missing (and no shipped model's name) or not a model file.
        """
        path = self.path()
        if path is None:
            return {}
        from ssmm_pin.identification import read_model_file
        from ssmm_pin.scenarios.gains import available_models

        if not path.exists():
            raise ScenarioError(
                f"model.file {self.file}: no such file, nor a shipped model's name "
                f"({', '.join(available_models())}); write one with `ssmm-pin identify --excite --out {self.file}`"
            )
        return read_model_file(path)


@dataclass(frozen=True)
class Initial:
    """Where the robot starts.

    Attributes:
        offset: the base pose's offset from the reference's start, (dx [m], dy [m], dyaw [rad]).
    """

    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "offset", tuple(float(v) for v in self.offset))
        if len(self.offset) != 3:
            raise ScenarioError(f"initial.offset: needs (dx, dy, dyaw), got {self.offset}")
