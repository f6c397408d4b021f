"""The paper's performance indices (section 6, after its ref. [30]) and tracking statistics.

With ``e_b = [e_yaw, e_along, e_cross]`` the base errors (heading [rad], position error along and
across the reference heading [m]) and ``e_a`` the arm joint errors [rad], ``u_b = [tau_b, F_b]``,
``u_a`` the arm torques, all integrated over the run with the control period ``dt``:

- ``C_zeta_b = int ||e_b||^2 dt``, ``C_zeta_a = int ||e_a||^2 dt``;
- ``C_u_b = int ||u_b||^2 dt``, ``C_u_a = int ||u_a||^2 dt``;
- ``C_tot_x = int (e_x^T Q_x e_x + u_x^T R_x u_x) dt`` with Table 2's weights:
  ``Q_b = diag(60, 100, 100)`` (theta_b, s and our cross-track term, weighted as s),
  ``R_b = diag(0.1, 1)``, ``Q_a = diag(150, 70, 90)``, ``R_a = diag(1, 0.1, 0.1)``;
- ``C_track_x = int e_x^T Q_x e_x dt``, the tracking part of ``C_tot_x``, and ``C_var_x``, the
  total variation of its inputs ``sum_k sum_i |u_i,k+1 - u_i,k|`` [N m and N alike]: the terms of
  the tuner's objective (:mod:`ssmm_pin.studies.tuning`); :func:`excess_effort` gives the
  effort above the holding effort;
- ``rms_position_error_b``, ``max_position_error_b``: Euclidean base position error [m];
- input variation (chattering) indices, the mean absolute change of an input per control step,
  ``mean_k |u_{k+1} - u_k|``: ``du_tau_b`` [N m], ``du_F_b`` [N], ``du_a`` (mean over the arm
  joints) [N m] and ``du_a_max`` (the arm joint that changes most) [N m].
"""

from __future__ import annotations

import numpy as np

from ssmm_pin.paper import Q_POS_3R, Q_U_3R
from ssmm_pin.paper import arm_weights as layout_arm_weights
from ssmm_pin.reference.errors import base_errors

#: The indices a report, a comparison table and a sweep's results.csv show, in this order.
REPORTED = (
    "C_zeta_b", "C_u_b", "C_tot_b", "C_zeta_a", "C_u_a", "C_tot_a",
    "rms_position_error_b", "max_position_error_b", "du_tau_b", "du_F_b", "du_a",
    "solve_time_ms_median", "solve_time_ms_p95", "solve_time_ms_p99", "solve_time_ms_max",
    "solver_failures", "time_limited_steps", "input_bound_violations", "non_finite_inputs", "realtime_factor",
)  # fmt: skip

#: Table 2's weights, from their one definition (:mod:`ssmm_pin.paper`): base
#: heading, along-track and our cross-track term (weighted as s); base inputs tau_b, F_b.
Q_BASE = np.array([Q_POS_3R[0], Q_POS_3R[1], Q_POS_3R[1]])
R_BASE = np.array(Q_U_3R[:2])


def arm_weights(n_arm: int) -> tuple[np.ndarray, np.ndarray]:
    """Table 2's arm weights (Q on the joint errors, R on the torques) for ``n_arm`` joints, the
    last one repeated for arms with more than 3 joints (the NMPC's rule)."""
    return np.array(layout_arm_weights(Q_POS_3R, n_arm)), np.array(layout_arm_weights(Q_U_3R, n_arm))


def input_variation(u: np.ndarray) -> np.ndarray:
    """Mean absolute change of each input per control step, ``mean_k |u_{k+1} - u_k|`` (nu,),
    in the inputs' units [N m, N, N m...]; zeros for fewer than two steps."""
    u = np.asarray(u, dtype=float)
    if len(u) < 2:
        return np.zeros(u.shape[1])
    return np.mean(np.abs(np.diff(u, axis=0)), axis=0)


def compute_metrics(base_pose: np.ndarray, ref: dict, arm_q: np.ndarray, u: np.ndarray, dt: float) -> dict[str, float]:
    """Metrics of one run.

    Args:
        base_pose: (K, 3) robot x [m], y [m], yaw [rad] at the control instants where ``u`` was applied.
        ref: reference rows at those instants (``x, y, yaw, arm``).
        arm_q: (K, n_arm) arm joint angles [rad].
        u: (K, nu) applied inputs.
        dt: control period [s].
    """
    eb = base_errors(base_pose[:, 0], base_pose[:, 1], base_pose[:, 2], ref["x"], ref["y"], ref["yaw"])
    ea = ref["arm"] - arm_q
    ub, ua = u[:, :2], u[:, 2:]
    qa, ra = arm_weights(ea.shape[1])
    pos = np.hypot(eb[:, 1], eb[:, 2])
    du = input_variation(u)
    return {
        "C_zeta_b": float(np.sum(eb**2) * dt),
        "C_u_b": float(np.sum(ub**2) * dt),
        "C_tot_b": float((np.sum(eb**2 * Q_BASE) + np.sum(ub**2 * R_BASE)) * dt),
        "C_zeta_a": float(np.sum(ea**2) * dt),
        "C_u_a": float(np.sum(ua**2) * dt),
        "C_tot_a": float((np.sum(ea**2 * qa) + np.sum(ua**2 * ra)) * dt),
        "C_track_b": float(np.sum(eb**2 * Q_BASE) * dt),
        "C_track_a": float(np.sum(ea**2 * qa) * dt),
        "C_var_b": float(np.sum(np.abs(np.diff(ub, axis=0)))),
        "C_var_a": float(np.sum(np.abs(np.diff(ua, axis=0)))),
        "rms_position_error_b": float(np.sqrt(np.mean(pos**2))),
        "max_position_error_b": float(np.max(pos)),
        "du_tau_b": float(du[0]),
        "du_F_b": float(du[1]),
        "du_a": float(np.mean(du[2:])) if len(du) > 2 else 0.0,
        "du_a_max": float(np.max(du[2:])) if len(du) > 2 else 0.0,
    }


def excess_effort(u: np.ndarray, u_hold: np.ndarray, dt: float) -> dict[str, float]:
    """The effort above the holding effort, with Table 2's input weights:
    ``C_excess_b = int (u_b - h_b)^T R_b (u_b - h_b) dt`` and ``C_excess_a`` likewise, for the
    applied inputs ``u`` and the holding inputs ``u_hold`` (K, nu) at the same instants
    (:func:`~ssmm_pin.closed_loop.effort.holding_inputs`); ``dt`` the control period [s]."""
    d = np.asarray(u, dtype=float) - np.asarray(u_hold, dtype=float)
    _, ra = arm_weights(d.shape[1] - 2)
    return {
        "C_excess_b": float(np.sum(d[:, :2] ** 2 * R_BASE) * dt),
        "C_excess_a": float(np.sum(d[:, 2:] ** 2 * ra) * dt),
    }
