"""NMPC of eq. 9: multiple shooting on the nominal model (Pinocchio's symbolic ABA).

Decision variables, interleaved stage by stage: ``w = [x_0, u_0, x_1, u_1, ..., x_N]`` with
``x = [q, v]`` (nq + nv) and ``u`` the paper's input. Constraints: ``x_0 = x_meas``; the gaps
``x_{k+1} - F(x_k, u_k) = 0`` (F: ``substeps`` RK4 steps of the nominal model over ``dt``);
``|u| <= u_max`` (section 6.1); arm joints within their URDF limits; optionally (``passivity="energy"``) the discrete
passivity constraint (eq. 10-14)

    V(x_{k+1}) - V(x_k) <= dt/2 (v_k + v_{k+1})^T B(q_k) u_k + eps,

with the storage ``V = 1/2 v^T M v + P`` from Pinocchio's symbolic energies and the supplied
energy by the trapezoidal rule (``eps`` = 1e-3 J absorbs its discretization error); or
(``passivity="error"``) Raff, Ebenbauer and Allgower's constraint on the first input: the storage
of the tracking error decreases at least as fast as under a passivity-based feedback ``u_p``,

    dV_e/dt(x_0, u_0) <= dV_e/dt(x_0, u_p) + eps,   V_e = 1/2 s^T M(q) s,  s = de + Lambda e,

hard by default, or soft with an L1 penalty (see ``NmpcParams.passivity``).

Cost (Table 2): the paper's outputs ``[theta_b, s, theta_1..3]`` map to our state as the heading
error, the along-track error (for s) and a cross-track error (weighted as s: the paper has no
lateral coordinate); velocities as yaw-rate, forward-speed, lateral-speed (weighted as forward)
and joint-speed errors. ``Q_zeta = diag(60, 100, 150, 70, 90, 0.1, 1, 1, 0.1, 0.1)``,
``Q_u = diag(0.1, 1, 1, 0.1, 0.1)`` on ``(u - u_ref) / u_max`` (inputs normalized by their
bounds; ``u_ref``: what the nominal model needs along the reference: friction, ground resistance,
gravity), ``P_N = diag(60, 100, 150, 70, 90)`` on the terminal positions.

Solvers (``solver=``): ``"rti"`` (default: one Gauss-Newton SQP iteration per control step; per
stage the RK4 step, its sensitivities and the cost and passivity linearizations, the states
condensed out, all in one CasADi-generated C library; the dense QP on its predicted active set,
with proxsuite's ProxQP as the fallback, or the sparse stage-structured QP by a CasADi conic
plugin, see ``NmpcParams.qp_solver``),
``"sqp"`` (the RTI's Gauss-Newton step iterated to convergence: an SQP on the same QP,
full steps from the shifted plan, stopped when the scaled step is below ``NmpcParams.sqp_tol``),
``"ipopt"`` (converged reference, exact Hessian), ``"fatrop"`` (exact Hessian, the passivity row
written with ``x_{k+1} = F(x_k, u_k)`` so that it is stage-wise, as FATROP's structure needs),
``"sqpmethod"`` (CasADi's SQP, exact Hessian, QPs by proxqp).

The package, one idea per file: :mod:`.params` (settings, constants), :mod:`.ocp` (the problem:
layout, residuals, input reference, passivity row, bounds, the NLP), :mod:`.linearization` (the
RTI's stage functions, compiled), :mod:`.condensing` (the states condensed out), :mod:`.kernels`
(its hand-written C sweeps); the solvers, ``solve(w0, p) -> Solution`` each (:mod:`.results`):
:mod:`.condensed` (one RTI step on the condensed QP) with :mod:`.qp`, :mod:`.active_set`,
:mod:`.cholesky`, :mod:`.proxqp` and :mod:`.corrections` (its QP and the passivity rows'
second-order corrections), :mod:`.sparse` (one RTI step by a CasADi conic plugin),
:mod:`.iterations` (the RTI's early stop, the SQP), :mod:`.nlp` (``casadi.nlpsol``);
:mod:`.controller` (warm start, fallback, statistics).

The package hands out the controller, its settings (with its weights, :class:`NmpcWeights`: data
of the compiled OCP, ``NmpcController.set_weights``) and its step statistics; every other part is
imported from its own module (``from ssmm_pin.control.nmpc.params import RTI_SOLVERS``).
"""

from ssmm_pin.control.nmpc.controller import NmpcController
from ssmm_pin.control.nmpc.params import NmpcParams, NmpcWeights
from ssmm_pin.control.nmpc.results import NmpcStats

__all__ = ["NmpcController", "NmpcParams", "NmpcStats", "NmpcWeights"]
