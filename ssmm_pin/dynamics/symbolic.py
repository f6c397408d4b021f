"""Pinocchio's rigid-body algorithms as named ``casadi.Function`` objects.

Two backends produce the same functions from the same :class:`pinocchio.Model`:

- ``pinocchio.casadi``: Pinocchio's own Python bindings of its CasADi algorithms, used when
  importable (builds with CasADi support, e.g. conda-forge);
- ``ssmm-symgen``: the small C++ program compiled when ssmm_pin is installed (``src/symgen``). It
  runs Pinocchio's CasADi-templated algorithms (headers of the libpinocchio wheel) on the model
  handed over as Pinocchio text, and writes serialized ``casadi.Function`` objects.

Nothing here re-implements a rigid-body algorithm. The generated functions are cached on disk
keyed by the model's content (``$SSMM_PIN_CACHE``, default ``~/.cache/ssmm_pin``), so a second
:meth:`SymbolicDynamics.for_robot` for the same model only deserializes them.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sysconfig
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

import casadi as ca
import pinocchio as pin

from ssmm_pin.dynamics.cache import cache_root, enforce_limit, entry_lock, log_build, touch
from ssmm_pin.errors import SymbolicBackendError
from ssmm_pin.files import atomic_folder
from ssmm_pin.interrupts import run_process

if TYPE_CHECKING:
    from collections.abc import Iterable

    from ssmm_pin.model.robot import Robot

#: Bump when the set or meaning of the generated functions changes (invalidates caches).
SYMGEN_VERSION = "1"
#: Names of the functions every backend produces.
FUNCTION_NAMES = (
    "aba",
    "rnea",
    "crba",
    "coriolis",
    "gravity",
    "nonlinear_effects",
    "kinetic_energy",
    "potential_energy",
    "integrate",
    "difference",
    "frames_placement",
    "frames_jacobian",
    "center_of_mass",
)


def _has_pinocchio_casadi() -> bool:
    try:
        import pinocchio.casadi  # noqa: F401
    except ImportError:
        return False
    return True


def symgen_executable() -> Path | None:
    """Path of the compiled generator (``$SSMM_PIN_SYMGEN``, else the one installed beside this
    Python, else ``ssmm-symgen`` on ``PATH``), or None when it is not installed."""
    chosen = os.environ.get("SSMM_PIN_SYMGEN")
    if chosen:
        return Path(chosen)
    candidate = Path(sysconfig.get_path("scripts")) / "ssmm-symgen"
    if candidate.is_file():
        return candidate
    found = shutil.which("ssmm-symgen")
    return Path(found) if found else None


def backend_name() -> str:
    """Which symbolic backend :meth:`SymbolicDynamics.for_robot` will use.

    Returns:
        "pinocchio.casadi" (Pinocchio's CasADi bindings), "ssmm-symgen" (the compiled generator on
        the PATH) or "none".
    """
    if _has_pinocchio_casadi():
        return "pinocchio.casadi"
    if symgen_executable() is not None:
        return "ssmm-symgen"
    return "none"


def _runtime_env() -> dict[str, str]:
    """Environment in which the generator finds libcasadi, libpinocchio and boost."""
    cmeel_lib = Path(pin.__file__.split("cmeel.prefix")[0]) / "cmeel.prefix" / "lib"
    paths = [str(Path(ca.__file__).parent), str(cmeel_lib)]
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = os.pathsep.join(paths + [env.get("LD_LIBRARY_PATH", "")]).rstrip(os.pathsep)
    return env


def _generate_with_symgen(model: pin.Model, out_dir: Path, flags: tuple[str, ...] = ()) -> None:
    """Run ``ssmm-symgen [flags] MODEL_TEXT OUT_DIR`` on ``model`` (e.g. ``("--parametric",)``)."""
    exe = symgen_executable()
    if exe is None:
        raise SymbolicBackendError(
            "no symbolic backend: pinocchio.casadi is not importable and the compiled generator "
            "'ssmm-symgen' is not installed; reinstall with `pip install .` from the ssmm_pin "
            "checkout (it needs a C++17 compiler) or use a Pinocchio built with CasADi (conda-forge)"
        )
    model_txt = out_dir / "model.txt"
    model.saveToText(str(model_txt))
    proc = run_process([str(exe), *flags, str(model_txt), str(out_dir)], env=_runtime_env())
    if proc.returncode != 0:
        raise SymbolicBackendError(
            f"{exe} failed (exit {proc.returncode}) on the model text {model_txt}: {proc.stderr.strip()}"
        )


def _generate_with_pinocchio_casadi(model: pin.Model) -> dict[str, ca.Function]:
    import pinocchio.casadi as cpin

    cmodel = cpin.Model(model)
    cdata = cmodel.createData()
    q, v, x = ca.SX.sym("q", model.nq), ca.SX.sym("v", model.nv), ca.SX.sym("x", model.nv)
    q1 = ca.SX.sym("q1", model.nq)
    fns: dict[str, ca.Function] = {}
    fns["aba"] = ca.Function("aba", [q, v, x], [cpin.aba(cmodel, cdata, q, v, x)], ["q", "v", "tau"], ["a"])
    fns["rnea"] = ca.Function("rnea", [q, v, x], [cpin.rnea(cmodel, cdata, q, v, x)], ["q", "v", "a"], ["tau"])
    M = cpin.crba(cmodel, cdata, q)
    M = ca.triu(M) + ca.triu(M, False).T
    fns["crba"] = ca.Function("crba", [q], [M], ["q"], ["M"])
    fns["coriolis"] = ca.Function(
        "coriolis", [q, v], [cpin.computeCoriolisMatrix(cmodel, cdata, q, v)], ["q", "v"], ["C"]
    )
    fns["gravity"] = ca.Function("gravity", [q], [cpin.computeGeneralizedGravity(cmodel, cdata, q)], ["q"], ["g"])
    fns["nonlinear_effects"] = ca.Function(
        "nonlinear_effects", [q, v], [cpin.nonLinearEffects(cmodel, cdata, q, v)], ["q", "v"], ["nle"]
    )
    fns["kinetic_energy"] = ca.Function(
        "kinetic_energy", [q, v], [cpin.computeKineticEnergy(cmodel, cdata, q, v)], ["q", "v"], ["T"]
    )
    fns["potential_energy"] = ca.Function(
        "potential_energy", [q], [cpin.computePotentialEnergy(cmodel, cdata, q)], ["q"], ["P"]
    )
    fns["integrate"] = ca.Function("integrate", [q, v], [cpin.integrate(cmodel, q, v)], ["q", "v"], ["q_next"])
    fns["difference"] = ca.Function("difference", [q, q1], [cpin.difference(cmodel, q, q1)], ["q0", "q1"], ["dq"])
    cpin.computeJointJacobians(cmodel, cdata, q)
    cpin.updateFramePlacements(cmodel, cdata)
    pos, rot, jac = [], [], []
    for f in range(model.nframes):
        pos.append(cdata.oMf[f].translation)
        rot.append(ca.reshape(cdata.oMf[f].rotation, 9, 1))
        jac.append(cpin.getFrameJacobian(cmodel, cdata, f, pin.LOCAL_WORLD_ALIGNED))
    fns["frames_placement"] = ca.Function(
        "frames_placement", [q], [ca.horzcat(*pos), ca.horzcat(*rot)], ["q"], ["position", "rotation"]
    )
    fns["frames_jacobian"] = ca.Function("frames_jacobian", [q], [ca.vertcat(*jac)], ["q"], ["J"])
    fns["center_of_mass"] = ca.Function(
        "center_of_mass", [q], [cpin.centerOfMass(cmodel, cdata, q, False)], ["q"], ["com"]
    )
    return fns


def _cache_key(model: pin.Model, backend: str) -> str:
    h = hashlib.sha256()
    for part in (model.saveToString(), backend, SYMGEN_VERSION, ca.__version__, pin.__version__):
        h.update(part.encode())
    return h.hexdigest()[:20]


def generate_functions(model: pin.Model) -> tuple[dict[str, ca.Function], str, Path]:
    """The functions of :data:`FUNCTION_NAMES` for ``model``: (functions, backend, cache folder)."""
    backend = backend_name()
    folder = cache_root() / "symbolic" / _cache_key(model, backend)
    with entry_lock(folder):  # a second process generating the same model waits, then loads it
        if not all((folder / f"{n}.casadi").is_file() for n in FUNCTION_NAMES):
            start = time.perf_counter()
            _generate_into(model, backend, folder)
            log_build("symbolic", folder.name, time.perf_counter() - start)
    touch(folder)
    fns = {n: ca.Function.deserialize((folder / f"{n}.casadi").read_text()) for n in FUNCTION_NAMES}
    enforce_limit(keep=(folder,))
    return fns, backend, folder


def _generate_into(model: pin.Model, backend: str, folder: Path) -> None:
    """Generate the functions of ``model`` into ``folder`` (temporary folder, then rename; an
    incomplete entry of an older crash is replaced)."""
    with atomic_folder(folder, cache=True) as tmp:
        if backend == "pinocchio.casadi":
            for name, fn in _generate_with_pinocchio_casadi(model).items():
                (tmp / f"{name}.casadi").write_text(fn.serialize())
        else:
            _generate_with_symgen(model, tmp)
        check_generated(tmp, FUNCTION_NAMES, f"backend {backend}")


def check_generated(folder: Path, names: Iterable[str], producer: str) -> None:
    """Raise :class:`SymbolicBackendError` unless ``folder`` holds ``<name>.casadi`` for every name."""
    missing = [n for n in names if not (folder / f"{n}.casadi").is_file()]
    if missing:
        raise SymbolicBackendError(f"{producer} did not produce {missing} in {folder}")


@dataclass(frozen=True)
class SymbolicDynamics:
    """Named ``casadi.Function`` objects of one robot model.

    Attributes (all ``casadi.Function``; ``q`` of size nq, ``v``/``a``/``tau`` of size nv):
        aba(q, v, tau) -> a; rnea(q, v, a) -> tau; crba(q) -> M (full, symmetric);
        coriolis(q, v) -> C; gravity(q) -> g; nonlinear_effects(q, v) -> nle;
        kinetic_energy(q, v) -> T [J]; potential_energy(q) -> P [J];
        integrate(q, v) -> q_next; difference(q0, q1) -> dq;
        frame_position(q) -> end-effector position [m]; input_map(q) -> B (nv x nu);
        frames_placement(q) -> (positions 3 x nframes, rotations 9 x nframes);
        frames_jacobian(q) -> stacked LOCAL_WORLD_ALIGNED Jacobians (6 nframes x nv);
        center_of_mass(q) -> com [m].
    """

    robot: Robot
    backend: str
    cache_dir: Path
    aba: ca.Function
    rnea: ca.Function
    crba: ca.Function
    coriolis: ca.Function
    gravity: ca.Function
    nonlinear_effects: ca.Function
    kinetic_energy: ca.Function
    potential_energy: ca.Function
    integrate: ca.Function
    difference: ca.Function
    frames_placement: ca.Function
    frames_jacobian: ca.Function
    center_of_mass: ca.Function
    input_map: ca.Function
    frame_position: ca.Function

    _memo: ClassVar[dict[str, SymbolicDynamics]] = {}  # content hash -> SymbolicDynamics (class-level, per process)

    @classmethod
    def for_robot(cls, robot: Robot) -> SymbolicDynamics:
        """Build (or fetch from the caches) the functions of ``robot``'s model.

        Returns:
            The robot's symbolic dynamics (one instance per model, reused).
        """
        key = robot.content_hash
        if key in cls._memo:
            return cls._memo[key]
        fns, backend, folder = generate_functions(robot.model)
        sym = cls(
            robot=robot,
            backend=backend,
            cache_dir=folder,
            input_map=_input_map_function(robot),
            frame_position=_frame_position_function(robot, fns["frames_placement"], robot.ee_frame),
            **fns,
        )
        cls._memo[key] = sym
        return sym

    @property
    def total_mass(self) -> float:
        """The robot's mass [kg] (a number here; an expression of the parameters in
        :class:`~ssmm_pin.dynamics.parametric.ParametricDynamics`)."""
        return self.robot.total_mass

    def frame(self, name: str) -> ca.Function:
        """``frame_position_<name>(q) -> p``: world position [m] of the frame ``name``.

        Returns:
            The ``casadi.Function`` (built once per frame).
        """
        return _frame_position_function(self.robot, self.frames_placement, name)

    def frame_jacobian(self, name: str) -> ca.Function:
        """``frame_jacobian_<name>(q) -> J``: LOCAL_WORLD_ALIGNED Jacobian (6 x nv) of ``name``.

        Returns:
            The ``casadi.Function`` (built once per frame).
        """
        fid = self.robot.frame_id(name)
        q = ca.SX.sym("q", self.robot.nq)
        J = self.frames_jacobian(q)[6 * fid : 6 * fid + 6, :]
        return ca.Function(f"frame_jacobian_{name}", [q], [J], ["q"], ["J"])


def _frame_position_function(robot: Robot, frames_placement: ca.Function, name: str) -> ca.Function:
    fid = robot.frame_id(name)
    q = ca.SX.sym("q", robot.nq)
    pos, _ = frames_placement(q)
    label = "frame_position" if name == robot.ee_frame else f"frame_position_{name}"
    return ca.Function(label, [q], [pos[:, fid]], ["q"], ["p"])


def _input_map_function(robot: Robot) -> ca.Function:
    q = ca.SX.sym("q", robot.nq)
    j = robot.joint("base_yaw")
    c, s = robot.heading(q)
    B = ca.SX.zeros(robot.nv, robot.nu)
    B[j.idx_v, 0] = 1.0
    B[robot.joint("base_x").idx_v, 1] = c
    B[robot.joint("base_y").idx_v, 1] = s
    for k, iv in enumerate(robot.arm_idx_v):
        B[int(iv), 2 + k] = 1.0
    return ca.Function("input_map", [q], [B], ["q"], ["B"])
