"""The passivity modes of the NMPC: the "error" row against an independent NumPy computation, where
it is active, what it does to a short-horizon closed loop; the modes' validation."""

import numpy as np
import pytest

from ssmm_pin.closed_loop import run
from ssmm_pin.control import NmpcController, NmpcParams
from ssmm_pin.control.nmpc.params import PASSIVITY_EPS
from ssmm_pin.errors import ControllerError, ScenarioError
from ssmm_pin.scenarios import load_scenario


def composite_error_numpy(robot, params: NmpcParams, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``s = (v_ref - v) + Lambda e`` from Pinocchio's numeric difference."""
    q, v = x[: robot.nq], x[robot.nq :]
    ix, iy, iw = (robot.joint(n).idx_v for n in ("base_x", "base_y", "base_yaw"))
    c = np.zeros(robot.nv)
    c[[ix, iy, iw]] = ref[:3]
    c[robot.arm_idx_v] = ref[5:]
    e = robot.difference(robot.integrate(q, np.zeros(robot.nv)), robot.integrate(robot.configuration(), c))
    e[iw] += params.error_lateral * (-np.sin(ref[2]) * e[ix] + np.cos(ref[2]) * e[iy])
    v_ref = np.zeros(robot.nv)
    v_ref[[ix, iy, iw]] = ref[3] * np.cos(ref[2]), ref[3] * np.sin(ref[2]), ref[4]
    return v_ref - v + params.error_lambda * e


def error_row_numpy(robot, params: NmpcParams, x, u, ref, u_ref) -> float:
    """``dV/dt(x, u) - dV/dt(x, u_p)`` with ``V = 1/2 s^T M s``: its gradient in ``v`` by central
    differences, times the accelerations' difference ``M^-1 B (u - u_p)`` (ABA is affine in the
    input), ``u_p = sat(u_ref + K B^T M s)``, all from Pinocchio's numeric CRBA."""
    q = robot.integrate(x[: robot.nq], np.zeros(robot.nv))
    M, B = robot.mass_matrix(q), robot.input_map(q)

    def V(xx):
        s = composite_error_numpy(robot, params, xx, ref)
        return 0.5 * s @ M @ s

    h, grad = 1e-6, np.zeros(robot.nv)
    for i in range(robot.nv):
        d = np.zeros_like(x)
        d[robot.nq + i] = h
        grad[i] = (V(x + d) - V(x - d)) / (2 * h)
    s = composite_error_numpy(robot, params, x, ref)
    u_p = np.clip(u_ref + params.error_gain * B.T @ M @ s, -robot.input_limits, robot.input_limits)
    return float(grad @ np.linalg.solve(M, B @ (u - u_p)))


def test_error_row_equals_its_definition_at_a_random_plan(robot, circle_start, rng):
    ref, x0 = circle_start
    params = NmpcParams(horizon=3, passivity="error")
    ctrl = NmpcController(robot, params)
    nx, nu = ctrl.model.nx, robot.nu
    for _ in range(3):
        x = x0.copy()
        x[: robot.nq] = robot.integrate(x0[: robot.nq], rng.normal(size=robot.nv) * 0.3)
        x[robot.nq :] = rng.normal(size=robot.nv) * 0.4
        p, rows = ctrl.ocp.parameters(float(rng.uniform(0, 50)), x, ref)
        w = ctrl.warm_start(x, rows)
        u = rng.uniform(-1, 1, nu) * robot.input_limits  # a random u_0
        w[nx : nx + nu] = u
        u_ref = np.asarray(ctrl.ocp.uref(rows[0], ctrl.ocp.theta_value)).ravel()
        expected = error_row_numpy(robot, params, x, u, rows[0], u_ref)
        got = ctrl.passivity_rows(w, p)
        assert got.shape == (1,)
        assert abs(got[0] - expected) <= 1e-6 * max(1.0, abs(expected)), (got, expected)


@pytest.mark.slow
def test_error_row_is_active_where_the_plan_would_dissipate_less_than_the_feedback(robot, circle_start, rng):
    """A nominal closed loop at N = 3 kicked by random base velocities (a slip the model does not
    know): at each step the same QP step with and without the "error" row, from the same warm
    start. Where the step without it would dissipate the error's storage more slowly than the
    feedback ``u_p`` (its row > eps), the row holds on its bound (active) and the step changes;
    where it would not, the row is inactive and the step is the one without it."""
    ref, x = circle_start
    free = NmpcController(robot, NmpcParams(horizon=3, passivity=False))
    ctrl = NmpcController(robot, NmpcParams(horizon=3, passivity="error"))
    ix, iy = (robot.nq + robot.joint(n).idx_v for n in ("base_x", "base_y"))
    seen = {True: 0, False: 0}
    for k in range(60):
        p, rows = ctrl.ocp.parameters(0.05 * k, x, ref)
        w0 = ctrl.warm_start(x, rows)
        steps = {c: c.rti.solve(w0, p) for c in (free, ctrl)}
        assert all(sol.found for sol in steps.values())
        row_free = ctrl.passivity_rows(steps[free].w, p)[0]
        row = ctrl.passivity_rows(steps[ctrl].w, p)[0]
        change = np.abs(steps[ctrl].w - steps[free].w).max()
        if row_free > PASSIVITY_EPS + 1e-6:
            assert abs(row - PASSIVITY_EPS) < 1e-6, (row_free, row)  # on its bound
            assert change > 1e-6
            seen[True] += 1
        elif row_free < PASSIVITY_EPS - 1e-6:
            assert row < PASSIVITY_EPS and change < 1e-6 * np.abs(w0).max(), (row, change)
            seen[False] += 1
        ctrl.set_plan(steps[ctrl].w)
        x = ctrl.predict(x, ctrl.ocp.first_input(steps[ctrl].w))
        x[[ix, iy]] += rng.normal(size=2) * 0.1  # the slip
    assert seen[True] >= 3 and seen[False] >= 3, seen  # both cases were met


@pytest.mark.slow
def test_short_horizon_closed_loop_with_the_error_row_is_no_worse(robot):
    """N = 3 on the disturbed circle, 10 s: the "error" row tracks the base no worse than no
    passivity constraint, without failed solves."""
    scen = load_scenario("circle-disturbance").with_duration(10.0)
    m = {
        mode: run(scen, NmpcController(robot, NmpcParams(horizon=3, passivity=mode)), robot, progress=False).metrics
        for mode in (False, "error")
    }
    assert m["error"]["solver_failures"] == 0
    assert m["error"]["C_zeta_b"] <= m[False]["C_zeta_b"], m


def test_passivity_modes_are_validated_and_set_from_a_scenario(robot):
    assert NmpcParams(passivity=True).passivity == "energy"
    assert NmpcParams(passivity=False).passivity is False
    with pytest.raises(ControllerError, match=r"passivity: unknown mode 'lyapunov'.*'energy', 'error'"):
        NmpcParams(passivity="lyapunov")
    with pytest.raises(ControllerError, match=r"'error' is built on the condensed QP"):
        NmpcParams(passivity="error", qp_solver="hpipm")
    scen = load_scenario("circle-disturbance", ["control.passivity=error", "control.error_gain=2.0"])
    assert scen.control.nmpc_options()["passivity"] == "error"
    assert 'passivity = "error"' in scen.to_toml()
    assert load_scenario("circle-disturbance", ["control.passivity=true"]).control.passivity == "energy"
    with pytest.raises(ScenarioError, match=r"control.*unknown mode 'lyapunov'"):
        load_scenario("circle-disturbance", ["control.passivity=lyapunov"])
    with pytest.raises(ScenarioError, match=r"control.passivity: expected true, false or a string"):
        load_scenario("circle-disturbance", ["control.passivity=3"])
