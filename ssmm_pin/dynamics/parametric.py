"""Pinocchio's algorithms with the model's parameters as an input: one generation per structure.

:func:`parametric_functions` builds, once per robot *structure* (joint types and axes, the tree,
the frames), named ``casadi.Function`` objects whose last input ``p`` holds what a model
mismatch or a Monte Carlo draw changes:

- per joint ``j = 1 .. njoints-1``: the ten dynamic parameters of its body
  (``pinocchio.Inertia.toDynamicParameters``: mass [kg], first moment m c [kg m], the inertia
  about the joint frame's origin Ixx, Ixy, Iyy, Ixz, Iyz, Izz [kg m^2]) and the translation of
  the joint's placement in its parent [m] (what a link-length change moves);
- the armature, one value per degree of freedom [kg m^2 or kg].

A body that is massless in the model (the links between the planar base joints) stays massless:
its ten entries are not used (``m c / m`` has no value there), and which bodies are massless is
part of the structure.

:func:`parameter_vector` reads that vector from a numeric ``pinocchio.Model``; for any vector the
functions equal Pinocchio's ABA / RNEA / CRBA on a model built with those values
(``tests/test_parametric.py``). The viscous friction b1..b5 is not in Pinocchio's algorithms; the
callers apply it (``Robot.damping``).

Functions: ``aba_p(q, v, tau, p) -> a``, ``rnea_p(q, v, a, p) -> tau``, ``crba_p(q, p) -> M``,
``frames_position_p(q, p) -> positions (3 x nframes)``, ``frames_jacobian_p(q, p) -> J (6 nframes
x nv, LOCAL_WORLD_ALIGNED)``, ``center_of_mass_p(q, p) -> com``, ``kinetic_energy_p(q, v, p) -> T``
(the bodies' energy, without the armature, as Pinocchio's ``computeKineticEnergy``),
``potential_energy_p(q, p) -> P``; and, with no parameters, ``integrate(q, v)``,
``difference(q0, q1)``. They come from the compiled generator (``ssmm-symgen --parametric``) and
are cached by :func:`structure_key`.

:class:`ParametricDynamics` is what a prediction model is built on: these functions evaluated at
a symbol ``theta`` (the entries of ``[parameter_vector(model), damping]`` that are not zero), so
that the generated and compiled code of a controller depends on the robot's structure only, and a
mismatched model or a Monte Carlo draw is a new value of ``theta`` (see
:class:`~ssmm_pin.dynamics.prediction.NominalModel`).
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import pinocchio as pin

from ssmm_pin.dynamics.cache import cache_root, enforce_limit, entry_lock, log_build, touch
from ssmm_pin.dynamics.symbolic import SYMGEN_VERSION, _generate_with_symgen, _input_map_function, check_generated
from ssmm_pin.errors import ModelStructureError, SymbolicBackendError
from ssmm_pin.files import atomic_folder

if TYPE_CHECKING:
    from ssmm_pin.model.robot import Robot

#: The functions :func:`parametric_functions` returns.
PARAMETRIC_NAMES = (
    "aba_p",
    "rnea_p",
    "crba_p",
    "frames_position_p",
    "frames_jacobian_p",
    "center_of_mass_p",
    "kinetic_energy_p",
    "potential_energy_p",
    "integrate",
    "difference",
)
#: Parameters per joint in :func:`parameter_vector`: ten dynamic parameters, three of placement.
PER_JOINT = 13


def parameter_vector(model: pin.Model) -> np.ndarray:
    """The parameters of ``model`` in the layout of the parametric functions (see the module).

    Returns:
        The parameter vector (masses [kg], first moments [kg m], inertias [kg m^2], armatures [kg
        m^2]), one entry per name of :func:`parameter_names`.
    """
    parts = []
    for j in range(1, model.njoints):
        parts.append(np.asarray(model.inertias[j].toDynamicParameters()).ravel())
        parts.append(np.asarray(model.jointPlacements[j].translation, dtype=float))
    parts.append(np.asarray(model.armature, dtype=float))
    return np.concatenate(parts)


def parameter_names(model: pin.Model) -> list[str]:
    """A name per entry of :func:`parameter_vector`, e.g. ``arm_joint_2.m``, ``arm_joint_2.x``.

    Returns:
        The names, in the order of the vector's entries.
    """
    dyn = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz", "x", "y", "z")
    names = [f"{model.names[j]}.{d}" for j in range(1, model.njoints) for d in dyn]
    return names + [f"armature[{k}]" for k in range(model.nv)]


def with_parameters(model: pin.Model, p: np.ndarray) -> pin.Model:
    """A copy of ``model`` carrying the parameters ``p`` (the numeric reference of the functions).

    Returns:
        The copy; ``model`` is not changed.

    Raises:
        SymbolicBackendError: ``p`` has not the size the model's structure needs.
    """
    p = np.asarray(p, dtype=float).ravel()
    expected = PER_JOINT * (model.njoints - 1) + model.nv
    if p.shape != (expected,):
        raise SymbolicBackendError(f"parameter vector of {p.size} values for a model that needs {expected}")
    out = model.copy()
    for j in range(1, model.njoints):
        k = PER_JOINT * (j - 1)
        if model.inertias[j].mass > 0:  # a massless body stays massless (as in the generator)
            out.inertias[j] = pin.Inertia.FromDynamicParameters(p[k : k + 10])
        placement = out.jointPlacements[j].copy()
        placement.translation = p[k + 10 : k + 13]
        out.jointPlacements[j] = placement
    out.armature = p[PER_JOINT * (model.njoints - 1) :]
    return out


def structure_key(model: pin.Model) -> str:
    """What identifies the model's structure: each joint's name, type, parent and whether its body
    is massless, the placements' rotations, the frames (name, parent, placement) and the sizes;
    not the masses, inertias, joint translations or armature. Models that differ only there
    share functions.

    Returns:
        A 20-hex-digit hash of the structure.
    """
    h = hashlib.sha256()
    h.update(f"{model.nq} {model.nv} {model.njoints} {model.nframes}".encode())
    for j in range(1, model.njoints):
        rot = np.round(model.jointPlacements[j].rotation, 12).tobytes()
        massless = model.inertias[j].mass == 0
        h.update(f"{model.names[j]}|{model.joints[j].shortname()}|{model.parents[j]}|{massless}|".encode() + rot)
    for f in model.frames:
        h.update(f"{f.name}|{f.parentJoint}|{f.type}|".encode() + np.round(f.placement.homogeneous, 12).tobytes())
    for part in ("parametric", SYMGEN_VERSION, ca.__version__, pin.__version__):
        h.update(part.encode())
    return h.hexdigest()[:20]


def parametric_functions(model: pin.Model) -> dict[str, ca.Function]:
    """The functions of :data:`PARAMETRIC_NAMES` for ``model``'s structure, generated once per
    structure (cached under ``$SSMM_PIN_CACHE/parametric``) and loaded from there afterwards.

    Returns:
        The named ``casadi.Function`` of each name of :data:`PARAMETRIC_NAMES`, by that name.

    Raises:
        SymbolicBackendError: the compiled generator is not installed or fails.
    """
    folder = cache_root() / "parametric" / structure_key(model)
    with entry_lock(folder):
        if not all((folder / f"{n}.casadi").is_file() for n in PARAMETRIC_NAMES):
            start = time.perf_counter()
            _generate(model, folder)
            log_build("parametric", folder.name, time.perf_counter() - start)
    touch(folder)
    fns = {n: ca.Function.deserialize((folder / f"{n}.casadi").read_text()) for n in PARAMETRIC_NAMES}
    enforce_limit(keep=(folder,))
    return fns


def _generate(model: pin.Model, folder: Path) -> None:
    """The compiled generator's parametric functions into ``folder`` (temporary folder, then rename)."""
    with atomic_folder(folder, cache=True) as tmp:
        _generate_with_symgen(model, tmp, ("--parametric",))
        check_generated(tmp, PARAMETRIC_NAMES, "ssmm-symgen --parametric")


class ParametricDynamics:
    """Pinocchio's symbolic algorithms of one robot structure at the parameter symbol ``theta``.

    ``theta`` holds the entries of ``[parameter_vector(model), damping]`` (the viscous friction
    b1..b5 per DoF last) that are not zero in the robot it was built from: which entries are zero
    is part of the structure (:attr:`key`). That keeps the graphs as small as with the numbers
    baked in (the paper's robot: 26 parameters, 5 % more operations in ABA than the numeric
    model's functions, against 25 % with all 89), and a mismatch that scales masses, inertias and
    lengths keeps the zeros. A robot whose zeros differ gets its own instance (and code).

    The methods take CasADi SX arguments and return SX expressions in ``q, v, ...`` and
    ``theta``; build functions with ``theta`` as an input. Get the value of ``theta`` for a robot
    of this structure with :meth:`values`.

    Attributes:
        theta: the SX symbol of the parameters.
        names: a name per entry of ``theta`` (e.g. ``base_yaw.m``, ``damping[3]``).
        key: the structure and its zero pattern.
        damping: SX, the viscous friction per DoF [N s/m or N m s/rad].
        total_mass: SX, the robot's mass [kg].
    """

    _memo: dict[str, ParametricDynamics] = {}

    def __init__(self, robot: Robot):
        model = robot.model
        self.robot = robot
        self.fns = parametric_functions(model)
        full = self._full_vector(robot)
        self.n_full = full.size
        self.free = np.flatnonzero(full != 0.0)
        self.key = self._key(robot, self.free)
        self.names = [self._full_names(model)[i] for i in self.free]
        self.theta = ca.SX.sym("theta", self.free.size)
        p = ca.SX.zeros(self.n_full)
        for k, i in enumerate(self.free):
            p[int(i)] = self.theta[k]
        n_pin = self.n_full - model.nv
        self._p, self.damping = p[:n_pin], p[n_pin:]
        massive = [j for j in range(1, model.njoints) if model.inertias[j].mass > 0]
        self.total_mass = sum((p[PER_JOINT * (j - 1)] for j in massive), ca.SX(0))
        self.input_map = _input_map_function(robot)
        self.integrate, self.difference = self.fns["integrate"], self.fns["difference"]

    @staticmethod
    def _full_vector(robot: Robot) -> np.ndarray:
        return np.concatenate([parameter_vector(robot.model), robot.damping])

    @staticmethod
    def _full_names(model: pin.Model) -> list[str]:
        return parameter_names(model) + [f"damping[{k}]" for k in range(model.nv)]

    @staticmethod
    def _key(robot: Robot, free: np.ndarray) -> str:
        h = hashlib.sha256(structure_key(robot.model).encode())
        h.update(np.asarray(free, dtype=np.int64).tobytes())
        return h.hexdigest()[:20]

    @classmethod
    def for_robot(cls, robot: Robot) -> ParametricDynamics:
        """The instance of ``robot``'s structure and zero pattern (one per process).

        Returns:
            The functions of that structure (built on the first call, then the same instance).
        """
        full = cls._full_vector(robot)
        key = cls._key(robot, np.flatnonzero(full != 0.0))
        if key not in cls._memo:
            cls._memo[key] = cls(robot)
        return cls._memo[key]

    def values(self, robot: Robot) -> np.ndarray:
        """``theta`` of ``robot`` (a robot of this structure, e.g. a mismatched copy).

        Returns:
            The robot's ``theta``, its parameters at the free entries of this structure.

        Raises:
            ModelStructureError: ``robot`` has another structure, or a parameter that is zero here
                is not zero there (it needs :meth:`for_robot` of its own).
        """
        if structure_key(robot.model) != structure_key(self.robot.model):
            raise ModelStructureError(
                f"{robot!r} does not have the structure of {self.robot!r} (joints, tree or frames "
                "differ); build its own ParametricDynamics.for_robot"
            )
        full = self._full_vector(robot)
        outside = np.setdiff1d(np.flatnonzero(full != 0.0), self.free)
        if outside.size:
            names = self._full_names(robot.model)
            bad = {names[i]: float(full[i]) for i in outside[:5]}
            raise ModelStructureError(
                f"{robot!r}: parameters {bad} are zero in the structure these functions were built "
                "for; build its own ParametricDynamics.for_robot"
            )
        return full[self.free].copy()

    # ------------------------------------------------------------------ algorithms at theta
    def aba(self, q: ca.SX | np.ndarray, v: ca.SX | np.ndarray, tau: ca.SX | np.ndarray):
        """Joint accelerations (Pinocchio's ABA) [m/s^2, rad/s^2].

        Returns:
            The accelerations, shape (nv,), of the inputs' kind (numeric or symbolic).
        """
        return self.fns["aba_p"](q, v, tau, self._p)

    def rnea(self, q: ca.SX | np.ndarray, v: ca.SX | np.ndarray, a: ca.SX | np.ndarray):
        """Generalized forces (Pinocchio's RNEA) [N, N m].

        Returns:
            The forces, shape (nv,), of the inputs' kind (numeric or symbolic).
        """
        return self.fns["rnea_p"](q, v, a, self._p)

    def crba(self, q: ca.SX | np.ndarray):
        """The mass matrix with the armature (Pinocchio's CRBA, full and symmetric).

        Returns:
            ``M(q)``, shape (nv, nv), of the input's kind (numeric or symbolic).
        """
        return self.fns["crba_p"](q, self._p)

    def gravity(self, q: ca.SX | np.ndarray):
        """Generalized gravity ``G(q)`` [N, N m] (RNEA at rest).

        Returns:
            ``G(q)``, shape (nv,), of the input's kind (numeric or symbolic).
        """
        zero = ca.SX.zeros(self.robot.nv)
        return self.fns["rnea_p"](q, zero, zero, self._p)

    def kinetic_energy(self, q: ca.SX | np.ndarray, v: ca.SX | np.ndarray):
        """The bodies' kinetic energy [J] (Pinocchio's ``computeKineticEnergy``: no armature).

        Returns:
            The energy [J], of the inputs' kind (numeric or symbolic).
        """
        return self.fns["kinetic_energy_p"](q, v, self._p)

    def potential_energy(self, q: ca.SX | np.ndarray):
        """Gravitational potential energy [J] (zero at height 0).

        Returns:
            The energy [J], of the input's kind (numeric or symbolic).
        """
        return self.fns["potential_energy_p"](q, self._p)

    def center_of_mass(self, q: ca.SX | np.ndarray):
        """World position of the robot's centre of mass [m].

        Returns:
            The position [m], shape (3,), of the input's kind (numeric or symbolic).
        """
        return self.fns["center_of_mass_p"](q, self._p)

    def frames_position(self, q: ca.SX | np.ndarray):
        """World positions of every frame (3 x nframes) [m].

        Returns:
            The positions [m], shape (3, nframes), of the input's kind (numeric or symbolic).
        """
        return self.fns["frames_position_p"](q, self._p)

    def frames_jacobian(self, q: ca.SX | np.ndarray):
        """Stacked LOCAL_WORLD_ALIGNED frame Jacobians (6 nframes x nv).

        Returns:
            The Jacobians, shape (6 nframes, nv), of the input's kind (numeric or symbolic).
        """
        return self.fns["frames_jacobian_p"](q, self._p)
