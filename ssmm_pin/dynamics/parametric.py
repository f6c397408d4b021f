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
x nv, LOCAL_WORLD_ALIGNED)``, ``center_of_mass_p(q, p) -> com``. They come from the compiled
generator (``ssmm-symgen --parametric``) and are cached by :func:`structure_key`.
"""

from __future__ import annotations

import hashlib
import shutil
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from ssmm_pin.dynamics.cache import cache_root, enforce_limit, entry_lock, log_build, touch
from ssmm_pin.dynamics.symbolic import SYMGEN_VERSION, _generate_with_symgen
from ssmm_pin.errors import SymbolicBackendError

#: The functions :func:`parametric_functions` returns.
PARAMETRIC_NAMES = ("aba_p", "rnea_p", "crba_p", "frames_position_p", "frames_jacobian_p", "center_of_mass_p")
#: Parameters per joint in :func:`parameter_vector`: ten dynamic parameters, three of placement.
PER_JOINT = 13


def parameter_vector(model: pin.Model) -> np.ndarray:
    """The parameters of ``model`` in the layout of the parametric functions (see the module)."""
    parts = []
    for j in range(1, model.njoints):
        parts.append(np.asarray(model.inertias[j].toDynamicParameters()).ravel())
        parts.append(np.asarray(model.jointPlacements[j].translation, dtype=float))
    parts.append(np.asarray(model.armature, dtype=float))
    return np.concatenate(parts)


def parameter_names(model: pin.Model) -> list[str]:
    """A name per entry of :func:`parameter_vector`, e.g. ``arm_joint_2.m``, ``arm_joint_2.x``."""
    dyn = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz", "x", "y", "z")
    names = [f"{model.names[j]}.{d}" for j in range(1, model.njoints) for d in dyn]
    return names + [f"armature[{k}]" for k in range(model.nv)]


def with_parameters(model: pin.Model, p: np.ndarray) -> pin.Model:
    """A copy of ``model`` carrying the parameters ``p`` (the numeric reference of the functions)."""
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
    share functions."""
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
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=folder.parent))
    try:
        _generate_with_symgen(model, tmp, ("--parametric",))
        missing = [n for n in PARAMETRIC_NAMES if not (tmp / f"{n}.casadi").is_file()]
        if missing:
            raise SymbolicBackendError(f"ssmm-symgen --parametric did not produce {missing} in {tmp}")
        if folder.exists():
            shutil.rmtree(folder)
        tmp.rename(folder)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
