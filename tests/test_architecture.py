"""The package's shape: its import graph has no cycle and no arrow that points up the declared
layers, its errors are all public, and importing a module changes no global state."""

from __future__ import annotations

import ast
import inspect
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import ssmm_pin
from ssmm_pin import errors

PACKAGE = Path(ssmm_pin.__file__).parent

#: The layers, lowest first: a module may import modules of its own layer or of lower ones.
#: Modules are named without the ``ssmm_pin.`` prefix (``""`` is the package itself); the longest
#: matching prefix places a module.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "paper", "files", "angles", "limits", "interrupts"),  # imports nothing of the package but the errors
    ("model",),  # URDF -> Robot
    # Pinocchio's algorithms as CasADi functions and the prediction model, with the wheel-terrain
    # contact law they share with the plants
    ("dynamics", "plant.contact"),
    ("plant", "reference"),  # what the world does; the references to track
    # the controllers; make_controller reads the shipped gains files (scenarios.gains: data)
    ("control", "scenarios.gains"),
    ("viz",),  # figures and 3D views: they draw results, they import no experiment
    ("scenarios", "closed_loop", "identification", "experiments"),  # the scenario, the closed loop, identification
    ("studies",),  # comparisons, sweeps, tunes (they write figures through viz)
    # the command line (``python -m ssmm_pin`` runs it); the package, which hands out what a user
    # calls from every layer (loaded on first use: ``import ssmm_pin`` loads the model only)
    ("cli", "__main__", ""),
)


def module_name(path: Path, package: Path = PACKAGE) -> str:
    """``path``'s module name without the ``ssmm_pin.`` prefix (a package: its folder's)."""
    parts = list(path.relative_to(package).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph(package: Path = PACKAGE) -> dict[str, dict[str, int]]:
    """Module -> {imported module: line}, for every ``import ssmm_pin...`` and ``from ssmm_pin...``
    anywhere in a module (at its top, in a function, under ``TYPE_CHECKING``): a name imported
    from a package is an import of its submodule when it is one. (The package uses no relative
    imports; ruff's isort keeps them absolute.)"""
    files = {module_name(p, package): p for p in package.rglob("*.py")}

    def target(dotted: str) -> str | None:
        name = dotted.removeprefix("ssmm_pin").removeprefix(".")
        while name not in files:
            if not name:
                return None
            name = name.rpartition(".")[0]
        return name

    graph: dict[str, dict[str, int]] = {}
    for mod, path in files.items():
        edges = graph.setdefault(mod, {})
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [f"{node.module}.{a.name}" for a in node.names]
            for name in names:
                if name == "ssmm_pin" or name.startswith("ssmm_pin."):
                    t = target(name)
                    if t is not None and t != mod:
                        edges.setdefault(t, node.lineno)
    return graph


def layer(mod: str) -> int:
    """Index in :data:`LAYERS` of ``mod`` (its longest matching prefix)."""
    best, where = -1, None
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (mod == p or (p and mod.startswith(p + "."))) and len(p) > best:
                best, where = len(p), i
    if where is None:
        raise AssertionError(f"module ssmm_pin.{mod} is in no layer of LAYERS: add it where it belongs")
    return where


def upward_arrows(graph) -> list[str]:
    """Every import of a module in a higher layer, as ``a:line -> b (layer i -> j)``."""
    return [
        f"ssmm_pin.{a or '__init__'}:{line} -> ssmm_pin.{b or '__init__'} (layer {layer(a)} -> {layer(b)})"
        for a, targets in sorted(graph.items())
        for b, line in sorted(targets.items())
        if layer(b) > layer(a)
    ]


def cycles(graph) -> list[list[str]]:
    """The import cycles: each strongly connected component of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def cycle_edges(graph, comp: list[str]) -> list[str]:
    members = set(comp)
    return [
        f"ssmm_pin.{a or '__init__'}:{line} -> ssmm_pin.{b or '__init__'}"
        for a in comp
        for b, line in sorted(graph[a].items())
        if b in members
    ]


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    found = cycles(graph)
    assert not found, "import cycles:\n" + "\n".join("  " + "; ".join(cycle_edges(graph, c)) for c in found)


def test_every_import_points_down_the_layers():
    arrows = upward_arrows(import_graph())
    assert not arrows, "imports of a higher layer:\n" + "\n".join("  " + a for a in arrows)


def test_the_checks_see_a_new_violation(tmp_path):
    """A copy of the package with one upward arrow (viz -> studies, in a function) and one
    cycle (model.robot -> model.arms, which imports it) added: both checks see them."""
    copy = tmp_path / "ssmm_pin"
    for p in PACKAGE.rglob("*.py"):
        (copy / p.relative_to(PACKAGE)).parent.mkdir(parents=True, exist_ok=True)
        (copy / p.relative_to(PACKAGE)).write_text(p.read_text())
    figures = copy / "viz" / "figures.py"
    figures.write_text(figures.read_text() + "\n\ndef _f():\n    from ssmm_pin.studies.tuning import KNOBS\n")
    robot = copy / "model" / "robot.py"
    robot.write_text(robot.read_text() + "\n\ndef _g():\n    from ssmm_pin.model.arms import load_arm\n")
    graph = import_graph(copy)
    arrows = upward_arrows(graph)
    assert any(a.startswith("ssmm_pin.viz.figures:") and "-> ssmm_pin.studies.tuning " in a for a in arrows)
    assert any({"model.arms", "model.robot"} <= set(c) for c in cycles(graph))
    assert not upward_arrows(import_graph()) and not cycles(import_graph())  # the package itself is clean


def test_every_public_error_is_in_the_errors_module_and_only_there():
    classes = {
        name
        for name, obj in vars(errors).items()
        if inspect.isclass(obj) and issubclass(obj, Exception | Warning) and obj.__module__ == errors.__name__
    }
    public = {n for n in classes if not n.startswith("_")}
    assert public <= set(errors.__all__), sorted(public - set(errors.__all__))
    assert not public & set(ssmm_pin.__all__)  # the package hands out what a user calls, not its errors
    assert not [n for n in public if hasattr(ssmm_pin, n)]


#: What ``import ssmm_pin`` hands out, and ``ssmm_pin.control.nmpc``: the names a user calls.
PUBLIC = {
    "ssmm_pin": [
        "Command", "Controller", "Measurement", "Reference", "ReferenceLike", "Robot", "Trajectory", "__version__",
        "compare", "load_robot", "load_scenario", "make_controller", "run",
    ],
    "ssmm_pin.control.nmpc": ["NmpcController", "NmpcParams", "NmpcStats", "NmpcWeights"],
}  # fmt: skip


@pytest.mark.parametrize("module", sorted(PUBLIC))
def test_the_public_names_are_these_and_the_api_reference_lists_them(module):
    """The curated ``__all__`` of the package and of the NMPC package: each name resolves, and the
    API reference (``docs/reference/api.md``, between two ``<!-- public:MODULE -->`` markers)
    lists exactly these. The internals stay importable from their own modules."""
    import importlib
    import re

    mod = importlib.import_module(module)
    assert sorted(mod.__all__) == sorted(PUBLIC[module])
    assert all(getattr(mod, name) is not None for name in mod.__all__)
    api = (Path(__file__).resolve().parents[1] / "docs" / "reference" / "api.md").read_text()
    parts = api.split(f"<!-- public:{module} -->")
    assert len(parts) == 3, f"docs/reference/api.md: no list of {module}'s public names between two markers"
    assert sorted(re.findall(r"`([A-Za-z_]+)`", parts[1])) == sorted(PUBLIC[module])
    from ssmm_pin.control.nmpc.linearization import rk4_transfer  # an internal, from its module

    assert callable(rk4_transfer)


def test_lookup_errors_share_their_base_and_say_what_exists(robot):
    with pytest.raises(errors.NameNotFoundError) as joint:
        robot.joint("no_such_joint")
    with pytest.raises(errors.NameNotFoundError) as frame:
        robot.frame_id("no_such_frame")
    assert isinstance(joint.value, errors.JointNotFoundError) and isinstance(frame.value, errors.FrameNotFoundError)
    for err, kind, known in ((joint, "joint", "base_yaw"), (frame, "frame", "end_effector")):
        assert isinstance(err.value, KeyError) and isinstance(err.value, errors.UrdfError)
        text = str(err.value)  # not quoted as KeyError's would be; the name, the URDF, what is there
        assert text.startswith(f"no {kind} named 'no_such_{kind}' in ") and str(robot.urdf_path) in text
        assert f"({kind}s: " in text and known in text


def test_only_bad_input_ends_the_cli_with_status_2():
    assert errors.SimulationError("x").exit_status == errors.RunAborted("x").exit_status == 3
    for usage in (errors.ScenarioError, errors.UrdfError, errors.ControllerError, errors.JointNotFoundError):
        assert usage("x").exit_status == 2
    for environment in (
        errors.CompilationError,
        errors.SymbolicBackendError,
        errors.ViewerError,
        errors.PeerSetupError,
    ):
        assert environment("x").exit_status == 1
    assert errors.CompilerInterrupted("x", 15).exit_status == 128 + 15


#: Imports every module of the package (in a fresh interpreter) and prints matplotlib's backend
#: setting as it was before and after (``None``: none chosen yet), and pyplot's figures.
_IMPORT_ALL = """
import importlib, json, pkgutil, sys
import matplotlib
import ssmm_pin
before = matplotlib.rcParams._get_backend_or_none()
names = sorted(m.name for m in pkgutil.walk_packages(ssmm_pin.__path__, "ssmm_pin."))
failed = {}
for name in names:
    if name.endswith("__main__"):
        continue
    try:
        importlib.import_module(name)
    except ImportError as exc:  # an optional dependency that is not installed (the peers' crocoddyl)
        failed[name] = exc.name
after = matplotlib.rcParams._get_backend_or_none()
pyplot = sys.modules.get("matplotlib.pyplot")
figures = pyplot.get_fignums() if pyplot else []
print(json.dumps({"before": before, "after": after, "imported": len(names), "failed": failed, "figures": figures}))
"""


def test_importing_every_module_leaves_the_matplotlib_backend_alone():
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}  # no backend chosen beforehand
    env["PYTHONPATH"] = os.pathsep.join([str(PACKAGE.parent), env.get("PYTHONPATH", "")])
    proc = subprocess.run([sys.executable, "-c", _IMPORT_ALL], capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr[-4000:]
    state = json.loads(proc.stdout.strip().splitlines()[-1])
    optional = {mod: dep for mod, dep in state["failed"].items() if not (dep or "ssmm_pin").startswith("ssmm_pin")}
    assert state["imported"] > 50 and state["failed"] == optional, state["failed"]
    assert state["before"] is None and state["after"] is None, state  # no backend chosen by an import
    assert state["figures"] == []


def test_importing_the_package_loads_no_optional_heavy_dependency():
    """``import ssmm_pin`` (the CLI, every sweep or tune worker) loads the model, not the arm
    composer's yourdfpy and trimesh, MuJoCo, matplotlib or meshcat: those come with their use."""
    heavy = ("yourdfpy", "trimesh", "mujoco", "matplotlib", "meshcat")
    code = f"import sys, ssmm_pin; print([m for m in {heavy!r} if m in sys.modules])"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(PACKAGE.parent), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert proc.stdout.strip() == "[]", proc.stdout
