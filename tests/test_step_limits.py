"""Every NMPC step bounded and sound: a prediction model too stiff for RK4 is refused (and the
fit keeps its models clear of it), a QP with unusable data is handed to no solver, ProxQP's
iterations are bounded inner ones included, a step at its time limit returns a flagged, valid
command, and a run whose step overran its budget a hundredfold stops, failed, and says why."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import proxsuite
import pytest

from ssmm_pin import load_robot
from ssmm_pin.closed_loop.runner import OVERRUN_FACTOR, run
from ssmm_pin.control import NmpcController, NmpcParams
from ssmm_pin.control.nmpc import active_set
from ssmm_pin.control.nmpc.condensing import INFINITY
from ssmm_pin.control.nmpc.proxqp import DENSE_ONLY, PROXQP, DenseProxQp, ProxQpSettings
from ssmm_pin.control.nmpc.qp import QP_DATA_LIMIT, DenseQp, usable
from ssmm_pin.dynamics.prediction import NominalModel, NominalModelParams, rk4_amplification, rk4_margin
from ssmm_pin.errors import ModelTooStiffError, RunFailedWarning
from ssmm_pin.identification.fitting import IDENTIFIED_RK4_MARGIN, stable
from ssmm_pin.identification.parametrization import ModelParametrization
from ssmm_pin.scenarios import load_scenario
from ssmm_pin.studies.compare import scenario_controller

#: A wheel law a little sharper than the first model identified on MuJoCo with a fixed floor on
#: v_eps (mu 0.903, v_eps 0.123 m/s, b1 and the lateral grip 0, base inertia 0.434 kg m^2): at
#: v_eps 0.11 m/s its friction mode at rest is about -121 1/s, outside RK4's region at 25 ms.
STIFF = {
    "ground.mu": 0.903,
    "ground.v_eps": 0.11,
    "ground.lateral_damping": 0.0,
    "damping[2]": 0.0,
    "base_yaw.Izz": 0.4337,
}


def test_rk4_margin_is_rk4s_stability_limit():
    """On the negative real axis RK4 is stable up to |h lambda| = 2.785; a mode on the imaginary
    axis up to 2.83 (|R(iy)|^2 = 1 - y^6/72 + y^8/576); the margin is where |R| reaches 1."""
    h = 0.025
    margin, mode = rk4_margin(np.array([-100.0, -3.0, 0.0]), h)
    assert mode == -100.0 and margin == pytest.approx(2.7853 / (h * 100.0), rel=1e-3)
    assert rk4_amplification(margin * h * -100.0) == pytest.approx(1.0, abs=2e-3)
    lam = -1e-3 + 50j
    margin, _ = rk4_margin(np.array([lam]), h)
    assert margin * h * abs(lam) == pytest.approx(np.sqrt(8.0), abs=2e-3)
    assert rk4_margin(np.array([0.0, 5.0]), h)[0] == np.inf  # no decaying mode: nothing to keep stable


def test_the_models_modes_at_rest_equal_finite_differences_of_its_dynamics(robot):
    """``rest_modes`` against the eigenvalues of a central-difference Jacobian of the ODE on the
    configuration's tangent space (the model at the sharp wheel law)."""
    model = NominalModel(robot, values=STIFF)
    q = robot.configuration(arm=[0.3, -0.5, 0.8])
    nv, eps = robot.nv, 1e-6
    integ = model.sym.integrate

    def f(z):
        x = np.concatenate([np.asarray(integ(q, z[:nv])).ravel(), z[nv:]])
        return np.asarray(model.ode(x, np.zeros(robot.nu), model.theta_value)).ravel()

    J = np.column_stack([(f(eps * e) - f(-eps * e)) / (2 * eps) for e in np.eye(2 * nv)])
    want = np.sort_complex(np.linalg.eigvals(J))
    got = np.sort_complex(model.rest_modes(q))
    assert np.abs(got - want).max() < 1e-4 * np.abs(want).max()
    assert got.real.min() == pytest.approx(-121.1, abs=0.5)  # the friction mode at rest


def test_a_prediction_model_too_stiff_for_rk4_is_refused_with_the_cure(robot):
    """The sharp law's mode at rest lies outside RK4's region at h = 25 ms (margin 0.91): refused
    before any code is built, with the substeps that cure it; with those it is stable."""
    with pytest.raises(ModelTooStiffError, match=r"-122\.\d 1/s.*margin 0\.91 < 1.*control\.substeps = 3"):
        NmpcController(robot, NmpcParams(), model_values=STIFF)
    assert NominalModel(robot, NominalModelParams(substeps=3), values=STIFF).rk4_margin()[0] > 1.0
    assert NominalModel(robot).rk4_margin()[0] > 4.0  # the nominal model is far from it


def test_a_model_file_too_stiff_is_refused_naming_the_file(robot, tmp_path):
    path = tmp_path / "model.toml"
    path.write_text("[values]\n" + "".join(f'"{k}" = {v}\n' for k, v in STIFF.items()))
    scen = load_scenario("circle-disturbance", [f"model.file={path}"])
    with pytest.raises(ModelTooStiffError, match=f"model.file {path}: nmpc: the prediction model is too stiff"):
        scenario_controller(scen, "ofnmpc", robot)


def test_the_fit_raises_the_smoothing_speed_until_the_model_keeps_its_rk4_margin(robot):
    model = NominalModel(robot)
    par = ModelParametrization(model, ["mu", "v_eps", "base_inertia"])
    s = np.array([0.903, 0.11, 0.4337])  # the sharp law: margin 0.91
    kept = stable(par, s)
    assert kept is not None and kept[1] > s[1] and np.array_equal(kept[[0, 2]], s[[0, 2]])
    margin = model.rk4_margin(np.asarray(par.theta(kept)).ravel())[0]
    assert IDENTIFIED_RK4_MARGIN <= margin < 1.1 * IDENTIFIED_RK4_MARGIN  # raised just enough
    assert stable(par, np.array([0.7, 0.5, 0.5])) is not None  # the nominal needs nothing
    no_veps = ModelParametrization(model, ["mu", "base_inertia"])
    assert stable(no_veps, np.array([6.0, 0.05])) is None  # only v_eps can be raised: the step is refused


def _never(*args, **kwargs):
    raise AssertionError("a QP solver was called")


def test_a_qp_with_unusable_data_is_a_failed_step_handed_to_no_solver(robot, circle_start, monkeypatch):
    """Overflowing (past QP_DATA_LIMIT) or non-finite QP data: the step fails at once, ProxQP and
    the active-set solve never see it, and the command stays finite within its bounds."""
    ref, x0 = circle_start
    ctrl = NmpcController(robot, NmpcParams())
    linearize = ctrl.rti.linearize
    monkeypatch.setattr(DenseProxQp, "solve", _never)
    monkeypatch.setattr(active_set, "on_working_set", _never)
    for bad in (1e3 * QP_DATA_LIMIT, np.nan):

        def spoiled(w0, p, bad=bad):
            data = linearize(w0, p)
            H = data.H.copy()
            H[0, 0] = bad
            return dataclasses.replace(data, H=H)

        monkeypatch.setattr(ctrl.rti, "linearize", spoiled)
        plan = ctrl.plan(0.0, x0, ref)
        assert plan.stats.failed and plan.stats.status == "non-finite linearization"
        assert np.all(np.isfinite(plan.u)) and np.all(np.abs(plan.u) <= robot.input_limits)
    assert ctrl.failures == 2


def test_an_input_without_an_effort_limit_is_unbounded_in_usable_qp_data(circle_start):
    """A joint whose URDF gives no effort limit (Pinocchio's inf; bravo7 has three): its input's box
    in the condensed QP is INFINITY wide, not inf, so the QP data are usable and the step is
    planned, not failed as a non-finite linearization."""
    ref, x0 = circle_start
    robot = load_robot()  # its own: the session's robot keeps its limits
    unlimited = 2 + 1  # the arm's second joint (inputs: tau_b, F_b, the arm's torques)
    robot.model.effortLimit[robot.arm_idx_v[1]] = np.inf
    assert not np.isfinite(robot.input_limits[unlimited])
    ctrl = NmpcController(robot, NmpcParams(codegen=False))
    nu = robot.nu
    pvec, ref_rows = ctrl.ocp.parameters(0.0, x0, ref)
    w0 = ctrl.warm_start(x0, ref_rows)
    data = ctrl.rti.linearize(w0, pvec)
    assert usable(data.H, data.g, data.C_T, data.lo, data.hi, data.lb, data.ub)
    u0 = w0[: ctrl.ocp.N * ctrl.ocp.nz].reshape(ctrl.ocp.N, ctrl.ocp.nz)[:, ctrl.ocp.nx :]
    np.testing.assert_allclose(data.ub[unlimited::nu], INFINITY - u0[:, unlimited])
    np.testing.assert_allclose(data.ub[2::nu], robot.input_limits[2] - u0[:, 2])  # a limited joint keeps its bound
    for k in range(3):
        plan = ctrl.plan(0.05 * k, x0, ref)
        assert not plan.stats.failed, plan.stats.status
    assert ctrl.failures == 0


def test_proxqps_iterations_are_bounded_inner_ones_included(rng):
    """A QP that cannot reach its tolerance stops at ``max_iter`` outer iterations of at most
    ``max_iter_in`` inner ones each; the NMPC's settings bound both (not proxsuite's 10 000 and
    1 500)."""
    n, m = 8, 4
    A = rng.normal(size=(n, n))
    qp = DenseQp(
        A @ A.T + np.eye(n),
        rng.normal(size=n),
        rng.normal(size=(m, n)),
        -np.ones(m),
        np.ones(m),
        -np.ones(n),
        np.ones(n),
    )
    tight = DenseProxQp(ProxQpSettings(eps_abs=1e-300, max_iter=5, max_iter_in=3))
    result = tight.solve(qp)
    info = tight.qp.results.info
    assert result.du is None and result.status == proxsuite.proxqp.PROXQP_MAX_ITER_REACHED.name
    assert info.iter_ext <= 5 and info.iter <= 5 * (3 + 1)
    solver = DenseProxQp()
    solver.solve(qp)
    assert (solver.qp.settings.max_iter, solver.qp.settings.max_iter_in) == (PROXQP.max_iter, PROXQP.max_iter_in)
    assert PROXQP.max_iter * (PROXQP.max_iter_in + 1) <= 2000
    assert not set(DENSE_ONLY) & set(PROXQP.casadi_options())  # CasADi's plugin does not take them


#: Two condensed QPs of MuJoCo runs with the identified model that ProxQP, at proxsuite's default
#: infeasibility tolerances, called primal infeasible (each a failed step): the offset-free NMPC on
#: Table 2's weights at t = 51.2 s of square-mismatch, the base turning in place at its second
#: corner, and the NMPC at t = 26.6 s of held-out condition 100012 (circle-disturbance, 60 s).
FEASIBLE_QPS = Path(__file__).parent / "data" / "proxqp_feasible_qp.npz"


@pytest.mark.parametrize("case", ["square", "circle"])
def test_proxqp_solves_the_feasible_qps_it_called_infeasible_at_proxsuites_default_tolerance(case):
    """At proxsuite's default ``eps_primal_inf`` = 1e-4, ProxQP stops on a false certificate of
    primal infeasibility (the energy rows' gradients are as small as that tolerance); with the
    NMPC's settings it solves the same QP, from the same cold start, to a point within every row
    and bound (so the QP is feasible) whose cost is within 1 % of the optimum's, that of the QP
    solved to 1e-10 (``H``'s condition number is 5e7: at ProxQP's ``eps_abs`` of 1e-6 the cost
    is 0.3 % above it on the circle's QP)."""
    data = np.load(FEASIBLE_QPS)
    qp = DenseQp(*(data[f"{case}_{k}"] for k in ("H", "g", "C", "lo", "hi", "lb", "ub")))
    default = ProxQpSettings(eps_primal_inf=1e-4, eps_dual_inf=1e-4)
    assert DenseProxQp(default).solve(qp).status == proxsuite.proxqp.PROXQP_PRIMAL_INFEASIBLE.name
    result = DenseProxQp(PROXQP).solve(qp)
    assert result.found and result.status == proxsuite.proxqp.PROXQP_SOLVED.name
    assert qp.excess(result.du).max() <= PROXQP.eps_abs
    tight = DenseProxQp(dataclasses.replace(PROXQP, eps_abs=1e-10, max_iter=1000)).solve(qp)
    assert tight.found and qp.excess(tight.du).max() <= 1e-10

    def cost(du):
        return 0.5 * du @ qp.H @ du + qp.g @ du

    assert cost(result.du) == pytest.approx(cost(tight.du), rel=0.01)


def test_a_step_at_its_time_limit_before_its_qp_returns_the_shifted_plan_flagged(robot, circle_start, monkeypatch):
    """A forced slow solve: the predicted active set fails, so the QP needs ProxQP, and the time
    limit has passed. ProxQP is not started; the step returns the warm start (the shifted
    previous plan), flagged and not failed, with a finite command within its bounds."""
    ref, x0 = circle_start
    ctrl = NmpcController(robot, NmpcParams(time_limit=1e-9))
    first = ctrl.plan(0.0, x0, ref)  # the QP solved on its predicted set: the best plan so far
    assert first.stats.time_limited and not first.stats.failed
    monkeypatch.setattr(active_set, "on_working_set", lambda qp, ws, hi: (None, ()))
    monkeypatch.setattr(DenseProxQp, "solve", _never)
    x1 = ctrl.predict(x0, first.u)
    shifted = ctrl.warm_start(x1, ctrl.ocp.parameters(0.05, x1, ref)[1])
    plan = ctrl.plan(0.05, x1, ref)
    assert plan.stats.time_limited and not plan.stats.failed and ctrl.failures == 0
    assert plan.stats.status == "time limit" and np.array_equal(plan.w, shifted)
    assert np.all(np.isfinite(plan.u)) and np.all(np.abs(plan.u) <= robot.input_limits)
    assert np.array_equal(plan.u, ctrl.saturate(ctrl.ocp.first_input(shifted)))


def test_a_run_whose_steps_reach_the_time_limit_counts_them_and_keeps_its_bounds(robot):
    """control.time_limit tiny: every step of the run is flagged and counted, none failed, every
    command applied within its bounds; the run's metrics report p95, p99 and max step times."""
    scen = load_scenario("circle-disturbance", ["control.time_limit=1e-9"]).with_duration(0.5)
    res = run(scen, scenario_controller(scen, "nmpc", robot), robot, progress=False)
    m = res.metrics
    assert m["time_limited_steps"] == m["steps"] == 10 and res["time_limited"].sum() == 10
    assert m["solver_failures"] == 0 and m["input_bound_violations"] == 0 and m["non_finite_inputs"] == 0
    assert m["solve_time_ms_median"] <= m["solve_time_ms_p95"] <= m["solve_time_ms_p99"] <= m["solve_time_ms_max"]
    assert m["status"] == "ok"


def test_a_step_that_overran_its_budget_a_hundredfold_stops_the_run_as_failed(robot):
    """A PID whose 4th step reports it took OVERRUN_FACTOR + 1 control periods: the run stops after
    that step's row, failed, with the named error in its reason."""
    scen = load_scenario("circle-disturbance").with_duration(1.0)
    ctrl = scenario_controller(scen, "pid", robot)
    step, calls = ctrl.step, []

    def overrunning(t, meas, ref):
        cmd = step(t, meas, ref)
        calls.append(t)
        took = (OVERRUN_FACTOR + 1) * scen.timing.control_period if len(calls) == 4 else 0.0
        return dataclasses.replace(cmd, stats=dataclasses.replace(cmd.stats, solve_time=took))

    ctrl.step = overrunning
    with pytest.warns(RunFailedWarning, match="step overrun: StepOverrunError: .*t = 0.15 s took 5.05 s"):
        res = run(scen, ctrl, robot, progress=False)
    m = res.metrics
    assert m["status"] == "failed" and "100 times its budget of 0.05 s" in m["status_reason"]
    assert m["steps"] == 4 and m["steps_planned"] == 20 and len(res["t"]) == 4
    assert np.isnan(res["slip"][-1]).all()  # the world never ran the period after it
    assert np.all(np.isfinite(res["u"]))


def test_the_fit_never_asks_for_a_smoother_law_than_its_nominal_model():
    """ur10's heavy arm makes its nominal model's margin 1.5: the fit keeps that, not 2.5 (which
    would move v_eps away from the nominal whatever the data)."""
    from ssmm_pin import load_robot
    from ssmm_pin.identification.fitting import target_margin

    par = ModelParametrization(NominalModel(load_robot(arm="ur10_limited")), ["mu", "v_eps"])
    margin = target_margin(par)
    assert 1.0 < margin < IDENTIFIED_RK4_MARGIN
    assert np.array_equal(stable(par, par.nominal.copy(), margin), par.nominal)
