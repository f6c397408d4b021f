"""Our OCP in the field's own solvers (Crocoddyl's FDDP and BoxFDDP, mim-solvers' CSQP), run in
their own virtual environment and driven from ours (``scripts/bench_peers.py``, ``docs/peers.md``).

A benchmark, not part of the package: ``scripts/bench_peers.py`` and ``tests/test_peers.py`` put
``benchmarks/`` on ``sys.path`` and import this folder as ``peers``.

Why a second environment: crocoddyl 3.2.1's wheel installed beside pin 4.1.0 (ours: the symbolic
generator is built against it) silently drops gravity from its forward dynamics (a binary
mismatch: its ABA differs from Pinocchio's by the gravity term at any state); with pin 4.0.0 it
is Pinocchio's to the last bit. :func:`peers_python` makes that environment once, under
``$SSMM_PIN_CACHE/peers-venv`` (``~/.cache/ssmm_pin``), with :data:`PEER_REQUIREMENTS` pinned.

The peers' side (:mod:`.crocoddyl_side`, run there as a script) gets from ours what it cannot
build itself without ssmm_pin: our prediction model's resistance and our cost residuals as CasADi
functions with their tangent Jacobians (:func:`export_problem`, one compiled library); it rebuilds the
robot from the same URDF with Pinocchio and integrates the same dynamics. :class:`PeerProcess`
talks to it through a pipe, :class:`PeerController` is one of its solvers as a controller of ours.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ssmm_pin.control.base import Command, Controller, StepStats
from ssmm_pin.control.nmpc.linearization import FAST_CFLAGS
from ssmm_pin.dynamics.cache import cache_root, entry_lock
from ssmm_pin.dynamics.codegen import compiled_library
from ssmm_pin.errors import ControllerError, PeerSetupError

from .protocol import SOLVERS, read_message, write_message

#: The peers' environment's pinned requirements (``requirements.txt`` beside this file: pin 4.0.0,
#: see the module docstring; numpy and casadi as ours).
PEER_REQUIREMENTS = tuple(
    line.strip()
    for line in Path(__file__).with_name("requirements.txt").read_text().splitlines()
    if line.strip() and not line.lstrip().startswith("#")
)
#: The peers' side, run by the peers' interpreter as a script.
PEER_SCRIPT = Path(__file__).with_name("crocoddyl_side.py")
__all__ = [
    "PEER_REQUIREMENTS",
    "SOLVERS",
    "PeerSetupError",
    "PeerController",
    "PeerProcess",
    "export_problem",
    "peers_python",
]


def peers_venv() -> Path:
    """Folder of the peers' virtual environment."""
    return cache_root() / "peers-venv"


def peers_python(progress=print) -> Path:
    """The peers' interpreter: made once (``python -m venv`` of our base interpreter, then pip with
    :data:`PEER_REQUIREMENTS`), checked, and reused while its recorded requirements are these.

    Raises:
        PeerSetupError: venv or pip failed (its output in the message), e.g. no wheel of a pinned
            version for this Python.
    """
    venv = peers_venv()
    python = venv / "bin" / "python"
    marker = venv / "ssmm-peers.json"
    want = {"requirements": list(PEER_REQUIREMENTS), "python": sys.version.split()[0]}
    venv.parent.mkdir(parents=True, exist_ok=True)
    with entry_lock(venv):
        if marker.is_file() and json.loads(marker.read_text()) == want and python.is_file():
            return python
        progress(f"peers: making {venv} with {' '.join(PEER_REQUIREMENTS)} (once)")
        base = getattr(sys, "_base_executable", sys.executable)
        for cmd in (
            [base, "-m", "venv", "--clear", str(venv)],
            [str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check", *PEER_REQUIREMENTS],
        ):
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                raise PeerSetupError(
                    f"peers: '{' '.join(cmd[:4])} ...' failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}"
                )
        tmp = marker.with_suffix(".tmp")
        tmp.write_text(json.dumps(want))
        tmp.replace(marker)
    return python


def _tangent_jacobian(sym, fn_of_x, nq: int, nv: int):
    """``x -> (f(x), df/d[dq, dv])``: ``f`` and its Jacobian in tangent coordinates (``x`` moved by
    ``dq`` on the configuration manifold, Pinocchio's integrate) at ``dq = dv = 0``."""
    x, d = ca.SX.sym("x", nq + nv), ca.SX.sym("d", 2 * nv)
    moved = ca.vertcat(sym.integrate(x[:nq], d[:nv]), x[nq:] + d[nv:])
    f = fn_of_x(moved)
    J = ca.jacobian(f, d)
    zero = ca.SX.zeros(2 * nv)
    return x, ca.substitute(f, d, zero), ca.substitute(J, d, zero)


def export_problem(ctrl) -> dict:
    """What the peers' side needs of our OCP (a default :class:`~ssmm_pin.control.NmpcController`
    ``ctrl``): the robot's URDF, gravity and armature, indices, bounds, weights, and our
    resistance and residuals with their tangent Jacobians as one compiled library
    (``peer_resistance(x)``, ``peer_stage(x, ref)``, ``peer_terminal(x, ref)``). Returns the spec."""
    robot, model, ocp = ctrl.robot, ctrl.model, ctrl.ocp
    if robot.joint("base_yaw").nq != 2:
        raise ControllerError(f"peers: {robot.urdf_path}: the base yaw must be a continuous joint (cos, sin)")
    nq, nv, th = robot.nq, robot.nv, ca.DM(model.theta_value)
    xs, r, J = _tangent_jacobian(model.sym, lambda xm: model.resistance(xm, th), nq, nv)
    fns = [ca.Function("peer_resistance", [xs], [r, ca.densify(J)], ["x"], ["r", "J"])]
    ref, wts = ca.SX.sym("ref", ocp.nref), ca.DM(ocp.weights_value)  # the controller's weights, compiled in
    for name, res in (("stage", ocp.stage_residual), ("terminal", ocp.terminal_residual)):
        xs, r, J = _tangent_jacobian(model.sym, lambda xm, res=res: res(xm, ref, wts), nq, nv)
        fns.append(ca.Function(f"peer_{name}", [xs, ref], [ca.densify(r), ca.densify(J)], ["x", "ref"], ["r", "J"]))
    # Compiled as our own stage functions are: the peers' model calls them from Python, where an
    # interpreted CasADi call would cost more than Pinocchio's ABA and its derivatives (docs/peers.md).
    library = compiled_library(fns, "peer_problem", FAST_CFLAGS)
    lim_q = [int(i) for i in robot.limited_arm_idx_q]
    q_to_v = {robot.joint(n).idx_q: robot.joint(n).idx_v for n in robot.arm_joint_names}
    p = ctrl.params
    return {
        "urdf": str(robot.urdf_path),
        "gravity": robot.model.gravity.linear.tolist(),
        "armature": np.asarray(robot.model.armature).tolist(),
        "indices": {
            "yaw_q": robot.joint("base_yaw").idx_q,
            "x_v": robot.joint("base_x").idx_v,
            "y_v": robot.joint("base_y").idx_v,
            "yaw_v": robot.joint("base_yaw").idx_v,
            "arm_v": [int(i) for i in robot.arm_idx_v],
        },
        "limits": {
            "idx_q": lim_q,
            "idx_v": [q_to_v[i] for i in lim_q],
            "lower": robot.model.lowerPositionLimit[lim_q].tolist(),
            "upper": robot.model.upperPositionLimit[lim_q].tolist(),
        },
        "u_max": ocp.u_max.tolist(),
        "input_weights": np.asarray(ocp.input_weights).tolist(),
        "dt": p.dt,
        "substeps": p.substeps,
        "horizon": p.horizon,
        "nref": ocp.nref,
        "nr_stage": ocp.stage_residual.size1_out(0),
        "nr_terminal": ocp.terminal_residual.size1_out(0),
        "library": str(library),
    }


class PeerProcess:
    """The peers' side (:mod:`.crocoddyl_side`) in the peers' interpreter, behind a pipe.

    Args:
        python: the peers' interpreter (:func:`peers_python`).
    """

    def __init__(self, python: Path):
        env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": ""}
        self.proc = subprocess.Popen(
            [str(python), str(PEER_SCRIPT)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env
        )
        self._lock = threading.Lock()

    def request(self, cmd: str, **fields) -> dict:
        """Send one request, return its answer.

        Raises:
            PeerSetupError: the peers' process ended (its exit code) or answered with an error.
        """
        with self._lock:
            try:
                write_message(self.proc.stdin, {"cmd": cmd, **fields})
                out = read_message(self.proc.stdout)
            except BrokenPipeError:
                out = None
        if out is None:
            raise PeerSetupError(f"peers: the Crocoddyl process ended (exit code {self.proc.poll()}) on '{cmd}'")
        if "error" in out:
            raise PeerSetupError(f"peers: {out['error']}")
        return out

    def close(self) -> None:
        if self.proc.poll() is None and self.proc.stdin is not None:
            self.proc.stdin.close()
            self.proc.wait(timeout=30)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@dataclass(frozen=True)
class PeerStats(StepStats):
    """One step of a peer solver (:class:`PeerController`): ``model_time`` [s] (in the peers'
    Python action models, wall time), ``converged``, ``cpu_time`` [s] (the peers' process's CPU
    time of the step)."""

    model_time: float = 0.0
    converged: bool = False
    cpu_time: float = 0.0


class PeerController(Controller):
    """One peer solver (a name of :data:`SOLVERS`) as a controller: the same parameters and
    references as our NMPC ``ctrl`` builds (``Ocp.parameters``, ``u_ref``), the plan in the
    peers' process. ``stats["solve_time"]`` is the peers' step as timed there (references set,
    warm start, solve); the pipe is not counted. A failed solve (non-finite plan) is counted and
    ``u_ref`` applied instead. Further stats: ``iterations``, ``model_time`` [s] (in the peers'
    Python action models, wall time), ``converged``, ``cpu_time`` [s] (the peers' process's CPU
    time of the step)."""

    def __init__(self, robot, ctrl, process: PeerProcess, solver: str):
        if solver not in SOLVERS:
            raise ControllerError(f"peers: unknown solver '{solver}' (valid: {', '.join(SOLVERS)})")
        super().__init__(robot)
        self.ctrl, self.process, self.solver = ctrl, process, solver
        self.name = f"crocoddyl-{solver}"
        self.reset()

    def reset(self) -> None:
        self.process.request("reset", solver=self.solver)
        self.failures = 0

    def step(self, t, measurement, reference) -> Command:
        ocp = self.ctrl.ocp
        x0 = self.ctrl.model.state(measurement.q, measurement.v)
        _, rows = ocp.parameters(t, x0, reference)
        urefs = np.asarray(ocp.uref_map(rows[:-1].T, ocp.theta_value)).T
        out = self.process.request("step", solver=self.solver, x0=x0, rows=rows, urefs=urefs)
        failed = bool(out["failed"])
        self.failures += failed
        u = self.saturate(urefs[0] if failed else out["u"])
        stats = PeerStats(
            solve_time=out["time"],
            failed=failed,
            **{k: out[k] for k in ("iterations", "model_time", "converged", "cpu_time")},
        )
        return Command(u_n=u, u_c=np.zeros_like(u), u=u, stats=stats)
