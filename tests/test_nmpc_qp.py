"""The RTI's QP: RK4 transfer matrices, frozen sensitivities, condensing, buffered calls, each
against an independent computation."""

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from ssmm_pin.closed_loop import run
from ssmm_pin.closed_loop.metrics import input_variation
from ssmm_pin.control import NmpcController, NmpcParams
from ssmm_pin.control.nmpc.linearization import dynamics_linearization, rk4_transfer
from ssmm_pin.dynamics.codegen import BufferedFunction
from ssmm_pin.errors import CompilationError, ControllerError
from ssmm_pin.scenarios import load_scenario


def test_rk4_transfer_is_the_jacobian_of_rk4_on_a_linear_system(rng):
    n, m, h, steps = 4, 2, 0.05, 3
    J, Bc = rng.normal(size=(n, n)), rng.normal(size=(n, m))
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
    f = lambda z: ca.mtimes(J, z) + ca.mtimes(Bc, u)  # noqa: E731
    xk = x
    for _ in range(steps):  # explicit RK4, written out
        k1 = f(xk)
        k2 = f(xk + h / 2 * k1)
        k3 = f(xk + h / 2 * k2)
        k4 = f(xk + h * k3)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    jac = ca.Function("j", [x, u], [ca.jacobian(xk, x), ca.jacobian(xk, u)])
    A_ref, B_ref = (np.array(M) for M in jac(np.zeros(n), np.zeros(m)))
    A, B = rk4_transfer(ca.SX(J), ca.SX(Bc), h, steps)
    assert np.allclose(np.array(ca.DM(A)), A_ref, atol=1e-12)
    assert np.allclose(np.array(ca.DM(B)), B_ref, atol=1e-12)


@pytest.fixture(scope="module")
def problem(circle_start):
    return circle_start


def _tangent_basis(robot, q):
    """Columns: every velocity, every joint, the yaw's tangent (-sin, cos) on its (cos, sin)."""
    T = np.eye(robot.nq + robot.nv)
    i = robot.joint("base_yaw").idx_q
    T[i : i + 2, i] = [-q[i + 1], q[i]]
    return np.delete(T, i + 1, axis=1)


@pytest.mark.slow
def test_frozen_sensitivities_converge_to_the_exact_jacobian_on_the_manifold(robot, rng):
    """Same step; A, B differ from the exact Jacobians by O(dt^2) in every direction on the
    manifold (a quarter of dt: at least 6x smaller)."""
    errors = {}
    for dt in (0.05, 0.0125):
        frozen = NmpcController(robot, NmpcParams(dt=dt, codegen=False))
        fr, theta = dynamics_linearization(frozen.ocp), frozen.model.theta_value
        ex = dynamics_linearization(NmpcController(robot, NmpcParams(dt=dt, sensitivities="exact", codegen=False)).ocp)
        gen = np.random.default_rng(7)
        worst = 0.0
        for _ in range(5):
            q = robot.configuration(yaw=gen.uniform(-np.pi, np.pi), arm=gen.uniform(-0.5, 0.5, robot.n_arm))
            x, u = np.concatenate([q, gen.normal(size=robot.nv) * 0.3]), gen.normal(size=robot.nu) * 5
            F1, A1, B1 = (np.array(M) for M in fr(x, u, theta))
            F2, A2, B2 = (np.array(M) for M in ex(x, u, theta))
            assert np.allclose(F1, F2, atol=1e-12)
            T = _tangent_basis(robot, q)
            worst = max(worst, np.abs((A1 - A2) @ T).max(), np.abs(B1 - B2).max() / dt)
        errors[dt] = worst
    assert errors[0.05] < 0.2, errors
    assert errors[0.0125] < errors[0.05] / 6, errors


@pytest.mark.slow
def test_condensed_qp_step_equals_the_sparse_qp_step(robot, problem):
    """The default condensed QP, and HPIPM on the stage structure, give the sparse QP's step."""
    ref, x0 = problem
    steps = {}
    for qp in ("condensed", "proxqp", "hpipm"):
        ctrl = NmpcController(robot, NmpcParams(qp_solver=qp))
        p, rows = ctrl.ocp.parameters(0.0, x0, ref)
        w0 = ctrl.warm_start(x0, rows)
        sol = ctrl.rti.solve(w0, p)
        assert sol.found
        steps[qp] = sol.w - w0
    scale = np.abs(steps["proxqp"]).max()
    assert scale > 1e-2  # the step is not trivial
    assert np.abs(steps["condensed"] - steps["proxqp"]).max() < 1e-4 * scale
    assert np.abs(steps["hpipm"] - steps["proxqp"]).max() < 1e-4 * scale


def test_condensed_qp_keeps_bounds_and_passivity_at_every_step(robot, problem):
    ref, x0 = problem
    ctrl = NmpcController(robot, NmpcParams())
    nx, nu = ctrl.model.nx, robot.nu
    x = x0
    for k in range(40):
        step = ctrl.plan(0.05 * k, x, ref)
        assert not step.stats.failed
        plan = ctrl.last_plan[: ctrl.params.horizon * (nx + nu)].reshape(-1, nx + nu)
        assert np.all(np.abs(plan[:, nx:]) <= robot.input_limits + 1e-6)
        x = ctrl.predict(x, step.u)
    assert step.stats.passivity_max <= 1e-3 + 1e-4


def test_unknown_sensitivities_is_a_named_error():
    with pytest.raises(ControllerError, match="sensitivities.*valid: frozen, exact"):
        NmpcParams(sensitivities="secant")


def test_buffered_function_equals_the_casadi_call(rng):
    x = ca.SX.sym("x", 3, 2)
    f = ca.Function("f", [x], [ca.densify(ca.mtimes(x, x.T)), ca.sum2(x)])
    fb = BufferedFunction(f)
    X = rng.normal(size=(3, 2))
    got = fb(X)
    ref = f(X)
    assert np.allclose(got[0], np.array(ref[0])) and np.allclose(got[1], np.array(ref[1]).ravel())
    sparse = ca.Function("g", [x], [ca.diag(ca.vec(x))])
    with pytest.raises(CompilationError, match="sparse"):
        BufferedFunction(sparse)


def test_buffered_inputs_set_once_hold_over_evaluations(rng):
    a, b = ca.SX.sym("a", 4), ca.SX.sym("b", 2)
    f = ca.Function("f", [a, b], [ca.dot(a, a) * b])
    fb = BufferedFunction(f)
    A = rng.normal(size=4)
    fb.set_inputs(0, A)
    for _ in range(3):
        B = rng.normal(size=2)
        fb.set_inputs(1, B)
        assert np.allclose(fb.evaluate()[0], np.array(f(A, B)).ravel(), rtol=1e-14)
    assert np.allclose(fb(2 * A, B)[0], np.array(f(2 * A, B)).ravel(), rtol=1e-14)


def test_a_non_finite_linearization_is_a_counted_failure_and_no_nan_leaves(robot, problem):
    ref, x0 = problem
    ctrl = NmpcController(robot, NmpcParams())
    ctrl.plan(0.0, x0, ref)
    bad = x0.copy()
    bad[-1] = np.inf  # e.g. a broken joint encoder
    plan = ctrl.plan(0.05, bad, ref)
    assert plan.stats.failed and ctrl.failures == 1
    assert np.all(np.isfinite(plan.u)) and np.all(np.abs(plan.u) <= robot.input_limits)
    plan = ctrl.plan(0.10, x0, ref)  # and it recovers on the next good measurement
    assert not plan.stats.failed and np.all(np.isfinite(plan.u))


@pytest.mark.slow
def test_sqp_ipopt_and_fatrop_converge_to_the_same_plan(robot, problem):
    """Three solvers of the same OCP with passivity (our Gauss-Newton SQP on ProxQP with exact
    sensitivities, IPOPT and FATROP with exact Hessians) agree on the optimal inputs."""
    ref, x0 = problem
    plans = {}
    for solver, extra in (("sqp", {"sensitivities": "exact", "sqp_tol": 1e-9}), ("ipopt", {}), ("fatrop", {})):
        ctrl = NmpcController(robot, NmpcParams(solver=solver, **extra))
        stats = ctrl.plan(0.0, x0, ref).stats
        assert not stats.failed, (solver, stats)
        nx, nu = ctrl.model.nx, robot.nu
        U = ctrl.last_plan[: ctrl.params.horizon * (nx + nu)].reshape(-1, nx + nu)[:, nx:]
        plans[solver] = U / robot.input_limits
    assert np.abs(plans["sqp"]).max() > 0.05  # not a trivial plan
    assert np.abs(plans["ipopt"] - plans["sqp"]).max() < 1e-4  # measured: 4e-6 (IPOPT's tol 1e-6)
    assert np.abs(plans["fatrop"] - plans["sqp"]).max() < 1e-4  # measured: 8e-8


GOLDEN = Path(__file__).with_name("data") / "nmpc_golden.npz"


def golden_parameters(ocp, p: np.ndarray) -> np.ndarray:
    """The golden file's parameter vector ``p`` in the OCP's layout. A shorter recorded vector
    (measurement, reference rows, then a leading part of the model's parameters) is completed with
    the OCP's weights (Table 2's, as recorded) and the rest of ``theta`` from the model; a vector
    of the OCP's size is returned as it is."""
    if p.size == ocp.nparameters:
        return p
    head = ocp.nx + (ocp.N + 1) * ocp.nref
    theta = p[head:]
    if theta.size < ocp.ntheta:
        theta = np.concatenate([theta, ocp.theta_value[theta.size :]])
    return ocp.parameter_vector(p[: ocp.nx], p[ocp.nx : head], theta)


def test_the_nmpc_reproduces_its_recorded_step_and_closed_loop(robot):
    """``tests/data/nmpc_golden.npz`` (``tests/data/record_nmpc_golden.py``): the same step at a
    state where a passivity correction is active, and the same 3 s closed loop under the paper's
    disturbances. It guards the controller against unintended change: an intended change of the
    plan records the vector again."""
    gold = np.load(GOLDEN)
    ctrl = NmpcController(robot)
    p = golden_parameters(ctrl.ocp, gold["p"])
    sol = ctrl.rti.solve(gold["w0"], p)
    assert sol.found and sol.socs > 0
    assert np.abs(sol.w - gold["w"]).max() < 1e-7 * np.abs(gold["w"]).max()
    scen = load_scenario("circle-disturbance").with_duration(3.0)
    res = run(scen, ctrl, robot, progress=False)
    assert np.abs(res["u"] - gold["u"]).max() < 1e-6 * robot.input_limits.max()


def test_the_corrections_move_the_rows_their_tangent_held_back_toward_their_bound(robot):
    """At the recorded step where a correction is active: the first QP stops on the tangents of two
    energy rows whose nonlinear values are far below the bound (the rows are concave in u); the
    corrections (a settled :class:`SocResult`) bring both at least 5x closer to it, none past it,
    and give the recorded plan."""
    from ssmm_pin.control.nmpc.active_set import solve_qp
    from ssmm_pin.control.nmpc.corrections import PassivityCorrections, SocResult, StepRows
    from ssmm_pin.control.nmpc.params import PASSIVITY_EPS
    from ssmm_pin.control.nmpc.proxqp import DenseProxQp
    from ssmm_pin.control.nmpc.qp import ACTIVE_TOL

    gold = np.load(GOLDEN)
    ctrl = NmpcController(robot)
    rti, p, w0 = ctrl.rti, golden_parameters(ctrl.ocp, gold["p"]), gold["w0"]
    data = rti.linearize(w0, p)
    qp = rti.dense_qp(data)
    n_inputs = ctrl.ocp.N * ctrl.ocp.nu
    states = lambda du: rti.states(data.A, data.B, data.c, du[:n_inputs])[0].copy()  # noqa: E731
    first = solve_qp(qp, (), DenseProxQp())
    rows = StepRows(ctrl.ocp, rti.passivity_stage, rti.error_stage, w0, p)
    soc = PassivityCorrections(qp, DenseProxQp(), rows, states, rti.n_passivity, n_inputs, 10).run(first.du, first.z)
    assert isinstance(soc, SocResult) and soc.found and soc.settled and soc.corrections > 0
    n_rows = qp.C.shape[0]
    held = np.flatnonzero(first.z[n_rows - rti.n_passivity : n_rows] > ACTIVE_TOL)
    assert held.size >= 1
    before = ctrl.passivity_rows(rti.plan_of_step(w0, p, first.du, states(first.du)), p)
    w = rti.plan_of_step(w0, p, soc.du, states(soc.du))
    after = ctrl.passivity_rows(w, p)
    assert np.all(PASSIVITY_EPS - before[held] > 0.1)  # the tangent held them back [J]
    assert np.all(PASSIVITY_EPS - after[held] < (PASSIVITY_EPS - before[held]) / 5)
    assert after.max() <= PASSIVITY_EPS + 1e-9
    assert np.abs(w - gold["w"]).max() < 1e-7 * np.abs(gold["w"]).max()


@pytest.mark.slow
def test_default_nmpc_input_does_not_chatter_against_the_converged_ocp(robot):
    """20 s of the paper's disturbed circle: the default (one RTI step, passivity corrections) and
    the OCP solved to convergence track alike and change their inputs alike (the acceptance bound of scripts/reproduce_paper.py:
    mean |du| per step <= 1.5x the converged one's + 0.05 N m or N, C_zeta_b within 10 %).
    Without the corrections the RTI's tau_b flips by ~17 N m every step here (measured)."""
    scen = load_scenario("circle-disturbance").with_duration(20.0)
    results = {s: run(scen, NmpcController(robot, NmpcParams(solver=s)), robot, progress=False) for s in ("rti", "sqp")}
    du = {s: input_variation(r["u"]) for s, r in results.items()}
    assert np.all(du["rti"] <= 1.5 * du["sqp"] + 0.05), du
    czb = {s: r.metrics["C_zeta_b"] for s, r in results.items()}
    assert abs(czb["rti"] - czb["sqp"]) <= 0.1 * czb["sqp"], czb
    assert results["rti"].metrics["solver_failures"] == 0
    assert results["rti"].metrics["input_bound_violations"] == 0 and results["rti"].metrics["non_finite_inputs"] == 0


@pytest.mark.slow
def test_without_passivity_corrections_the_rti_chatters(robot):
    """The cause, kept measurable: the plain real-time iteration (one step, ``rti_max_iter=1``)
    without passivity corrections (``passivity_soc=0``) swings the input (what the default
    fixes); the same short run with the corrections does not."""
    scen = load_scenario("circle-disturbance").with_duration(25.0)
    du = {
        n: input_variation(
            run(scen, NmpcController(robot, NmpcParams(passivity_soc=n, rti_max_iter=1)), robot, progress=False)["u"]
        )[0]
        for n in (0, 3)
    }
    assert du[0] > 2.0 and du[3] < 0.5, du


def test_a_further_rti_iteration_runs_only_past_rti_step_tol(robot):
    """The step-time tail's switch: under the angular slip the default ``rti_step_tol`` gives some
    steps a second SQP iteration (never more than ``rti_max_iter``); ``rti_step_tol = inf`` gives
    every step one."""
    scen = load_scenario("circle-disturbance").with_duration(4.0)  # the angular slip from 2.4 s

    def iterations(**params) -> np.ndarray:
        ctrl = NmpcController(robot, NmpcParams(**params))
        counts, plan = [], ctrl.plan

        def counted(*args):
            out = plan(*args)
            counts.append(out.stats.iterations)
            return out

        ctrl.plan = counted  # type: ignore[method-assign]
        run(scen, ctrl, robot, progress=False)
        return np.array(counts)

    default = iterations()
    assert default.size == 80 and np.any(default == 2) and default.max() <= NmpcParams().rti_max_iter
    assert np.all(iterations(rti_step_tol=float("inf")) == 1)


def test_per_iteration_active_sets_take_fewer_solves_for_the_same_plans(robot, monkeypatch):
    """``per_iteration_active_set``: under the angular slip each SQP iteration's QP starts from the
    active set its iteration ended with a step earlier, so the two-iteration steps need fewer
    active-set solves; the QPs' solutions, and with them the inputs, are the default's."""
    from ssmm_pin.control.nmpc import active_set

    scen = load_scenario("circle-disturbance").with_duration(4.0)  # the angular slip from 2.4 s
    solve, calls = active_set.on_working_set, [0]

    def counted(*args):
        calls[0] += 1
        return solve(*args)

    monkeypatch.setattr(active_set, "on_working_set", counted)
    runs = {}
    for each in (False, True):
        calls[0] = 0
        u = run(scen, NmpcController(robot, NmpcParams(per_iteration_active_set=each)), robot, progress=False)["u"]
        runs[each] = (calls[0], np.asarray(u))
    assert runs[True][0] < 0.9 * runs[False][0], runs
    assert np.allclose(runs[True][1], runs[False][1], atol=1e-6, rtol=0)


def test_equality_step_of_the_corrections_equals_proxqp_on_the_inequality_qp(rng):
    """The corrections' direct solve (active rows as equalities, a row whose multiplier turns
    negative dropped) against ProxQP on the same inequality-constrained QP."""
    import proxsuite
    from scipy.linalg import cho_factor

    from ssmm_pin.control.nmpc.active_set import ActiveSetSystem
    from ssmm_pin.control.nmpc.qp import DenseQp

    n, m = 12, 6
    L = rng.normal(size=(n, n))
    H, g = L @ L.T + n * np.eye(n), rng.normal(size=n)
    C = rng.normal(size=(m, n))
    free = -np.linalg.solve(H, g)
    b = C @ free + rng.uniform(0.2, 1.0, m)  # every row slack at the unconstrained minimum ...
    b[:2] -= 2.0  # ... but two, which must hold the step back
    qp = proxsuite.proxqp.dense.QP(n, 0, m)
    qp.settings.eps_abs = 1e-10
    qp.init(H, g, None, None, C, -1e20 * np.ones(m), b)
    qp.solve()
    active = np.flatnonzero(qp.results.z > 1e-8)
    assert active.size >= 1
    candidates = np.union1d(active, [m - 1])  # one row more than ProxQP's active set
    du = ActiveSetSystem(cho_factor(H), g, C, candidates).step(b[candidates])
    assert np.abs(du - qp.results.x).max() < 1e-7
    assert DenseQp(H, g, C, -1e20 * np.ones(m), b, -1e20 * np.ones(n), 1e20 * np.ones(n)).feasible(du)


def test_the_predicted_active_set_solve_equals_proxqp_with_rows_and_box_active(rng):
    """``solve_qp`` (the QP on a predicted active set, amended one constraint at a time, ProxQP as
    the fallback) against ProxQP alone, on random QPs whose solutions hold rows at their upper and
    lower bounds and inputs on their box: the same solution and active set from the right guess,
    from none and from a wrong one; without ProxQP from the right guess, and from none when the
    active set is at most ``ACTIVE_SET_CHANGES`` constraints away."""
    import proxsuite

    from ssmm_pin.control.nmpc.active_set import ACTIVE_SET_CHANGES, solve_qp
    from ssmm_pin.control.nmpc.proxqp import DenseProxQp
    from ssmm_pin.control.nmpc.qp import PREDICTED, DenseQp, working_set

    n, m = 14, 6
    predicted, sides = 0, set()
    for trial in range(20):
        L = rng.normal(size=(n, n))
        H, g = L @ L.T + n * np.eye(n), 5.0 * rng.normal(size=n)
        C = rng.normal(size=(m, n))
        free = -np.linalg.solve(H, g)
        hi = C @ free + rng.uniform(0.2, 1.0, m)
        lo = C @ free - rng.uniform(0.2, 1.0, m)
        hi[0], lo[1] = lo[0] + 0.1, hi[1] - 0.1  # row 0 holds the step back from above, row 1 from below
        lb, ub = free - 1.0, free + 1.0
        ub[trial % n] = free[trial % n] - 0.2  # and an input sits on its box
        qp = proxsuite.proxqp.dense.QP(n, 0, m, True)
        qp.settings.eps_abs = 1e-10
        qp.init(H, g, None, None, C, lo, hi, lb, ub)
        qp.solve()
        assert qp.results.info.status == proxsuite.proxqp.PROXQP_SOLVED
        truth = working_set(qp.results.z)
        sides.update(truth)
        for guess in (truth, (), ((m - 1, 1), (m + 3, -1))):
            result = solve_qp(DenseQp(H, g, C, lo, hi, lb, ub), guess, DenseProxQp())
            du, z, status = result.du, result.z, result.status
            if guess == truth or (guess == () and len(truth) <= ACTIVE_SET_CHANGES):
                assert status == PREDICTED, (trial, guess)
            predicted += status == PREDICTED
            tol = 1e-7 if status == PREDICTED else 1e-5  # the fallback's ProxQP runs at eps_abs = 1e-6
            assert np.abs(du - qp.results.x).max() < tol, (trial, guess, status)
            assert working_set(z) == truth, (trial, guess, status)
    assert predicted < 60  # some wrong guesses did need ProxQP: the fallback was exercised
    assert {(0, 1), (1, -1)} <= sides and any(j >= m for j, _ in sides)  # rows at both sides, the box


@pytest.mark.slow
def test_the_hand_written_condensing_kernels_equal_their_sx_twins(robot, problem):
    """The compiled QP data (the condensing's two sweeps in kernels.condensing_columns and
    condensing_backward, hand-written C) and the interpreted one (the same sweeps as SX
    ``mapaccum`` s) give the same QP, to round-off, at a plan of a closed loop under the paper's
    disturbances."""
    ref, x0 = problem
    compiled, interpreted = NmpcController(robot), NmpcController(robot, NmpcParams(codegen=False))
    assert compiled.switch_when_built(wait=True) and not interpreted.codegen
    reference = BufferedFunction(interpreted.rti.qp_data.function)
    scen = load_scenario("circle-disturbance").with_duration(1.5)
    run(scen, compiled, robot, progress=False)  # a disturbed plan to linearize at
    p, rows = compiled.ocp.parameters(1.5, x0, ref)
    w0 = compiled.warm_start(x0, rows)
    got = [np.array(o) for o in compiled.rti.qp_data(w0, p)]
    want = [np.array(o) for o in reference(w0, p)]
    names = [compiled.rti.qp_data.function.name_out(i) for i in range(len(got))]
    for name, a, b in zip(names, got, want):
        assert np.abs(a - b).max() <= 1e-10 * max(1.0, np.abs(b).max()), name
    H = got[0]
    assert np.abs(H - H.T).max() <= 1e-12 * np.abs(H).max() and np.abs(np.tril(H, -compiled.ocp.nu)).max() > 0


@pytest.mark.slow
def test_without_a_working_c_compiler_the_nmpc_runs_interpreted_and_says_so(robot, problem, tmp_path, monkeypatch):
    """``CC`` fails (an empty cache, so nothing compiled is found): the condensing kernel and the QP
    data library both fall back, each with a RuntimeWarning naming the compiler's failure, and
    the interpreted step gives the compiled step's plan."""
    ref, x0 = problem
    compiled = NmpcController(robot)
    compiled.switch_when_built(wait=True)
    p, rows = compiled.ocp.parameters(0.0, x0, ref)
    w0 = compiled.warm_start(x0, rows)
    want = compiled.rti.solve(w0, p).w
    monkeypatch.setenv("CC", "false")
    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path))
    with pytest.warns(RuntimeWarning) as caught:
        ctrl = NmpcController(robot)
        ctrl.switch_when_built(wait=True)  # its library's build failed in the background
    said = " ".join(str(w.message) for w in caught)
    assert "condenses with generated code only" in said and "runs its QP data interpreted" in said
    assert "false failed" in said
    assert not ctrl.codegen
    sol = ctrl.rti.solve(w0, p)
    assert sol.found and np.abs(sol.w - want).max() < 1e-9 * np.abs(want).max()


def test_a_qp_whose_hessian_has_no_cholesky_factor_goes_to_proxqp(rng):
    """A Hessian that is not numerically positive definite has no factor: ``solve_qp`` hands the
    QP to ProxQP (here convex but singular, so ProxQP's proximal method still solves it)."""
    import proxsuite

    from ssmm_pin.control.nmpc.active_set import solve_qp
    from ssmm_pin.control.nmpc.cholesky import cho_factor
    from ssmm_pin.control.nmpc.proxqp import DenseProxQp
    from ssmm_pin.control.nmpc.qp import DenseQp

    n, m = 6, 2
    H, g = np.diag([2.0, 1.0, 3.0, 1.0, 0.5, 0.0]), rng.normal(size=n)  # positive semidefinite, singular
    assert cho_factor(H) is None and cho_factor(H + np.eye(n)) is not None
    C, lo, hi = rng.normal(size=(m, n)), -np.ones(m), np.ones(m)
    lb, ub = -np.ones(n), np.ones(n)
    result = solve_qp(DenseQp(H, g, C, lo, hi, lb, ub), (), DenseProxQp())
    du, status = result.du, result.status
    assert status == proxsuite.proxqp.PROXQP_SOLVED.name
    assert np.all(du >= lb - 1e-6) and np.all(du <= ub + 1e-6) and np.all(np.abs(C @ du) <= 1 + 1e-6)
