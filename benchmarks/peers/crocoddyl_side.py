"""The peers' side of ``scripts/bench_peers.py``: our OCP in Crocoddyl, solved by its FDDP and
BoxFDDP and by mim-solvers' CSQP.

This file runs in the peers' own virtual environment (:mod:`peers` makes it:
crocoddyl 3.2.1 next to pin 4.1.0 drops gravity from its forward dynamics, so the peers run on
pin 4.0.0), as ``python crocoddyl_side.py``: it imports only NumPy, CasADi, Pinocchio, Crocoddyl
and mim-solvers, never ``ssmm_pin``. It reads requests from stdin and answers on stdout (pickled
dicts, each behind its 8-byte length; see :func:`read_message`).

The model (one Crocoddyl action model per shooting interval, :class:`ShootingInterval`): the
robot from the same URDF (Pinocchio 4.0.0, the same gravity and armature); the forward dynamics
``a = ABA(q, v, B(q) u - r(q, v))`` with Pinocchio's ABA and its analytical derivatives, the
skid-steer input map ``B(q)`` (tau_b about the yaw axis, F_b along the heading, the arm torques on
their joints) as the actuation, and ``r`` our prediction model's resistance (viscous friction,
lateral grip, the smoothed wheel-ground resistance; a CasADi function of ours, exported to a file,
with its Jacobian); ``substeps`` RK4 steps per interval of ``dt``; the stage cost our residuals
(Table 2, exported the same way) at the interval's first state, input residual on ``u - u_ref``.

The modules beside this one (imported as top-level modules, from this file's folder):
``side_model`` (the dynamics and our RK4), ``side_exact`` (exactly our OCP in Python action
models), ``side_native`` (the OCP on Crocoddyl's own integrator), ``side_solvers`` (the peer
solvers), and ``protocol`` (shared with our side).
"""

from __future__ import annotations

import sys
import traceback
from importlib import metadata

import crocoddyl
import numpy as np
import pinocchio as pin
from protocol import read_message, write_message  # next to this file
from side_exact import ShootingInterval
from side_model import RobotDynamics
from side_native import CrocoddylHorizon
from side_solvers import PeerController, cpp_floor, plan_cost


class Server:
    """The peers' state between requests: the robot's dynamics, the spec, the solvers. Each
    request ``cmd`` is answered by the method ``on_<cmd>``."""

    def __init__(self):
        self.dyn: RobotDynamics | None = None
        self.spec: dict | None = None
        self.peers: dict[str, PeerController] = {}

    def _problem(self) -> tuple[RobotDynamics, dict]:
        """The robot's dynamics and the spec of the last ``setup``."""
        if self.dyn is None or self.spec is None:
            raise RuntimeError("no problem yet: send a 'setup' request first")
        return self.dyn, self.spec

    def answer(self, msg: dict) -> dict:
        """The answer to one request: ``versions`` (of ``names``), ``setup`` (``spec``, ``solvers``), ``reset``
        (one ``solver`` or all), ``step``, ``aba``, ``rk4`` and ``native_step`` (at ``x``,
        ``u``), ``free_fwd`` (Crocoddyl's and Pinocchio's forward dynamics at ``x``, ``tau``),
        ``cpp_floor``, ``cost`` (of a plan)."""
        cmd = msg["cmd"]
        handler = getattr(self, f"on_{cmd}", None)
        if handler is None:
            return {"error": f"unknown request '{cmd}'"}
        return handler(msg)

    def on_versions(self, msg: dict) -> dict:
        """The installed versions of the packages ``names`` (default: the peers' main ones)."""
        names = msg.get("names") or ("pin", "crocoddyl", "mim-solvers", "casadi", "numpy")
        return {name: metadata.version(name) for name in names}

    def on_setup(self, msg: dict) -> dict:
        self.spec, self.dyn = msg["spec"], RobotDynamics(msg["spec"])
        self.peers = {name: PeerController(name, self.dyn, self.spec) for name in msg["solvers"]}
        return {"solvers": list(self.peers)}

    def on_reset(self, msg: dict) -> dict:
        for name, peer in self.peers.items():
            if msg.get("solver") in (None, name):
                peer.reset()
        return {}

    def on_step(self, msg: dict) -> dict:
        return self.peers[msg["solver"]].step(msg["x0"], msg["rows"], msg["urefs"])

    def on_aba(self, msg: dict) -> dict:
        dyn, _ = self._problem()
        return {"a": dyn.acceleration(msg["x"], msg["u"])}

    def on_rk4(self, msg: dict) -> dict:
        m = ShootingInterval(*self._problem(), False, False, False)
        d = m.createData()
        m.calc(d, msg["x"], msg["u"])
        m.calcDiff(d, msg["x"], msg["u"])
        return {"x_next": np.array(d.xnext), "Fx": np.array(d.Fx), "Fu": np.array(d.Fu)}

    def on_native_step(self, msg: dict) -> dict:
        """Crocoddyl's own RK4 (one step of dt) on the same dynamics."""
        return {"x_next": CrocoddylHorizon(*self._problem(), False).predict(msg["x"], msg["u"])}

    def on_free_fwd(self, msg: dict) -> dict:
        """Crocoddyl's own forward dynamics (the gravity pitfall) and Pinocchio's ABA."""
        dyn, _ = self._problem()
        state = crocoddyl.StateMultibody(dyn.model)
        dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(
            state, crocoddyl.ActuationModelFull(state), crocoddyl.CostModelSum(state, dyn.nv)
        )
        d = dam.createData()
        q, v = msg["x"][: dyn.nq], msg["x"][dyn.nq :]
        dam.calc(d, msg["x"], msg["tau"])
        return {"crocoddyl": np.array(d.xout), "pinocchio": pin.aba(dyn.model, dyn.data, q, v, msg["tau"]).copy()}

    def on_cpp_floor(self, msg: dict) -> dict:
        return cpp_floor(*self._problem(), msg["x0"])

    def on_cost(self, msg: dict) -> dict:
        return {"cost": plan_cost(*self._problem(), msg["xs"], msg["us"], msg["rows"], msg["urefs"])}


def serve(stdin, stdout) -> None:
    """Answer requests (:meth:`Server.answer`) until EOF."""
    server = Server()
    while True:
        msg = read_message(stdin)
        if msg is None:
            return
        try:
            out = server.answer(msg)
        except Exception:  # noqa: BLE001 (sent back: our side raises it as a PeerSetupError with this traceback)
            out = {"error": traceback.format_exc()}
        write_message(stdout, out)


if __name__ == "__main__":
    serve(sys.stdin.buffer, sys.stdout.buffer)
