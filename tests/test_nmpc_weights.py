"""The OCP's weights are data of the compiled NMPC: a new set plans as if it were the controller's
own, its cost is the weighted sum of the errors, and it compiles nothing."""

import numpy as np
import pytest

from ssmm_pin.control import NmpcController, NmpcParams
from ssmm_pin.control.nmpc import NmpcWeights
from ssmm_pin.control.nmpc.params import PAPER_WEIGHTS
from ssmm_pin.dynamics import codegen
from ssmm_pin.errors import ControllerError

#: A weight set far from Table 2's (every field changed; terminal velocity weights too).
OTHER = NmpcWeights(
    q_pos=(20.0, 300.0, 40.0, 200.0, 30.0),
    q_vel=(1.0, 0.2, 0.5, 0.3, 0.05),
    q_u=(0.01, 0.05, 3.0, 0.5, 0.02),
    p_n=(10.0, 30.0, 60.0, 5.0, 80.0),
    p_n_vel=(0.2, 0.1, 0.0, 0.4, 0.3),
)


@pytest.fixture(scope="module")
def disturbed(circle_start, robot):
    """The circle's reference and a state off it, moving (a plan with every term at work)."""
    ref, x0 = circle_start
    x = x0.copy()
    x[robot.nq :] = [0.3, -0.2, 0.4, 0.5, -0.3, 0.2]
    x[0] += 0.4
    return ref, x


def _expected_weights(robot, w: NmpcWeights) -> np.ndarray:
    """Per residual entry, the weight of the squared error (not its square root), written out for
    the 3R: heading, along, cross (the along weight), arm joints; the same for velocities; the
    inputs over their bounds squared; the terminal ones."""
    assert robot.n_arm == 3
    per_dof = lambda v: [v[0], v[1], v[1], v[2], v[3], v[4]]  # noqa: E731
    inputs = np.array(w.q_u) / robot.input_limits**2
    return np.concatenate([per_dof(w.q_pos), per_dof(w.q_vel), inputs, per_dof(w.p_n), per_dof(w.p_n_vel)])


def test_the_cost_is_the_errors_weighted_by_the_weights_given_at_run_time(robot, disturbed):
    """``objective(w, p) = 1/2 sum_i W_i e_i^2`` with the errors ``e`` of unit weights and ``W``
    written out from the fields (numpy, not the OCP's own mapping), for Table 2's and another set."""
    ref, x0 = disturbed
    ctrl = NmpcController(robot, NmpcParams(codegen=False))
    ocp = ctrl.ocp
    p, rows = ocp.parameters(1.0, x0, ref)
    w = ctrl.warm_start(x0, rows) + np.random.default_rng(3).normal(scale=0.05, size=ocp.nw)
    ocp.weights_value = np.ones(ocp.nweights)
    unit = ocp.parameters(1.0, x0, ref)[0]
    N, nv, nu = ocp.N, robot.nv, robot.nu
    e = np.asarray(ocp.residuals(w, unit)).ravel()
    stage = e[: N * 2 * nv].reshape(N, 2 * nv)
    inputs = e[N * 2 * nv : N * (2 * nv + nu)].reshape(N, nu)
    terminal = e[N * (2 * nv + nu) :]
    for weights in (PAPER_WEIGHTS, OTHER):
        ctrl.set_weights(weights)
        W = _expected_weights(robot, weights)
        expected = 0.5 * (
            np.sum(stage**2 @ W[: 2 * nv])
            + np.sum(inputs**2 @ W[2 * nv : 2 * nv + nu])
            + terminal**2 @ W[2 * nv + nu :]
        )
        got = float(ocp.objective(w, ocp.parameters(1.0, x0, ref)[0]))
        assert got == pytest.approx(expected, rel=1e-12)
    assert not np.allclose(_expected_weights(robot, OTHER), _expected_weights(robot, PAPER_WEIGHTS))
    assert np.array_equal(ocp.weights(p), ocp.residual_weights(PAPER_WEIGHTS))


def test_weights_set_at_run_time_plan_as_the_controllers_own_and_compile_nothing(robot, disturbed, monkeypatch):
    """A controller on Table 2's weights given ``OTHER`` by ``set_weights`` plans the plan of a
    controller built with ``OTHER`` in its params (to 1e-9), which is far from Table 2's plan;
    building the second compiles nothing (the generated library is the first one's)."""
    ref, x0 = disturbed
    first = NmpcController(robot)
    assert first.codegen
    builds = []
    monkeypatch.setattr(codegen, "_build", lambda *a, **k: builds.append(a[1]))
    own = NmpcController(robot, NmpcParams(**OTHER.as_dict()))
    assert builds == [] and own.codegen
    paper_plan = first.plan(1.0, x0, ref).w.copy()
    first.reset()
    first.set_weights(OTHER)
    assert first.params.weights == OTHER
    given, built = first.plan(1.0, x0, ref), own.plan(1.0, x0, ref)
    assert not (given.stats.failed or built.stats.failed)
    scale = np.abs(built.w).max()
    assert np.abs(given.w - built.w).max() <= 1e-9 * scale
    assert np.abs(given.w - paper_plan).max() > 1e-3 * scale  # the weights matter
    first.reset()
    first.set_weights(PAPER_WEIGHTS)
    assert np.abs(first.plan(1.0, x0, ref).w - paper_plan).max() <= 1e-9 * scale


def test_bad_weights_are_named():
    with pytest.raises(ControllerError, match=r"q_u: needs >= 3 finite weights >= 0.*Table 2's"):
        NmpcWeights(q_u=(0.1, -1.0, 1.0))
    with pytest.raises(ControllerError, match=r"p_n: needs >= 3"):
        NmpcParams(p_n=(1.0, 2.0))


def test_set_weights_refuses_what_is_not_a_weight_set(robot):
    ctrl = NmpcController(robot, NmpcParams(codegen=False))
    with pytest.raises(ControllerError, match="set_weights: needs NmpcWeights, got dict"):
        ctrl.set_weights({"q_pos": (1.0, 1.0, 1.0)})


def _gains_file(tmp_path, mpc: str, weights: NmpcWeights):
    import tomli_w

    path = tmp_path / f"{mpc}-weights.toml"
    path.write_text(tomli_w.dumps({"weights": {mpc: {k: list(v) for k, v in weights.as_dict().items()}}}))
    return path


def test_the_paper_gains_are_table_2s_weights_for_every_mpc():
    from ssmm_pin.scenarios.gains import read_gains

    tables = read_gains("paper")["weights"]
    assert sorted(tables) == ["nmpc", "ofnmpc", "rnmpc"]
    assert all(NmpcWeights(**t) == PAPER_WEIGHTS for t in tables.values())


def test_a_gains_files_weights_reach_their_mpc_and_the_run_says_where_they_came_from(robot, tmp_path):
    """A gains file's ``[weights.rnmpc]`` is the R-NMPC's (built from the scenario, and in its
    run's metadata with the file's name); the NMPC, which the file has no weights for, runs on
    its world's shipped weights and its metadata names that file; ``--gains paper`` puts Table
    2's in (and says so); the file as ``--set`` overrides gives the same weights."""
    from ssmm_pin.closed_loop import run
    from ssmm_pin.closed_loop.controllers import scenario_controller
    from ssmm_pin.scenarios import load_scenario
    from ssmm_pin.scenarios.gains import gains_overrides

    path = _gains_file(tmp_path, "rnmpc", OTHER)
    scen = load_scenario("circle-disturbance", ["control.codegen=false"], gains=[path]).with_duration(0.1)
    world = load_scenario("circle-disturbance").weights.nmpc  # tuned-pinocchio's [weights.nmpc]
    assert scen.weights.rnmpc == OTHER and scen.weights.nmpc == world != PAPER_WEIGHTS
    rnmpc = scenario_controller(scen, "rnmpc", robot)
    assert rnmpc.nmpc.params.weights == OTHER
    meta = run(scen, rnmpc, robot, progress=False).metadata
    assert meta["nmpc_weights_source"] == f"gains file {path} ([weights.rnmpc])"
    assert NmpcWeights(**meta["nmpc_weights"]) == OTHER
    meta = run(scen, scenario_controller(scen, "nmpc", robot), robot, progress=False).metadata
    assert meta["nmpc_weights_source"] == "gains file tuned-pinocchio ([weights.nmpc])"
    assert NmpcWeights(**meta["nmpc_weights"]) == world
    paper = load_scenario("circle-disturbance", ["control.codegen=false"], gains=["paper"]).with_duration(0.1)
    meta = run(paper, scenario_controller(paper, "nmpc", robot), robot, progress=False).metadata
    assert meta["nmpc_weights_source"] == "gains file paper ([weights.nmpc])"
    assert NmpcWeights(**meta["nmpc_weights"]) == PAPER_WEIGHTS
    assert load_scenario("circle-disturbance", gains=[path, "paper"]).weights.rnmpc == PAPER_WEIGHTS
    assert load_scenario("circle-disturbance", gains_overrides(path)).weights.rnmpc == OTHER


@pytest.mark.slow
def test_the_rti_on_weights_given_at_run_time_converges_to_the_nlps_plan_on_those_weights(robot, disturbed):
    """The compiled RTI's QP iterated to convergence (exact sensitivities) on ``OTHER`` given by
    ``set_weights`` lands on IPOPT's plan of the whole NLP built with ``OTHER`` in its params (the
    expression graph, exact Hessian): the two routes carry the weights alike."""
    ref, x0 = disturbed
    sqp = NmpcController(robot, NmpcParams(solver="sqp", sensitivities="exact", sqp_tol=1e-9))
    sqp.set_weights(OTHER)
    ipopt = NmpcController(robot, NmpcParams(solver="ipopt", **OTHER.as_dict()))
    plans = {}
    for name, ctrl in (("sqp", sqp), ("ipopt", ipopt)):
        plan = ctrl.plan(1.0, x0, ref)
        assert not plan.stats.failed, (name, plan.stats)
        nz = ctrl.model.nx + robot.nu
        plans[name] = plan.w[: ctrl.params.horizon * nz].reshape(-1, nz)[:, ctrl.model.nx :] / robot.input_limits
    assert np.abs(plans["sqp"]).max() > 0.05
    assert np.abs(plans["ipopt"] - plans["sqp"]).max() < 1e-4


def test_make_controller_takes_each_mpcs_weights_from_the_gains_file(robot, tmp_path):
    """``make_controller(gains=FILE)``: the R-NMPC gets the file's ``[weights.rnmpc]``, the NMPC
    (which the file has none for) Table 2's, given weights go over the file's, "nmpc" with the
    input-disturbance model takes ``[weights.ofnmpc]``; an unknown key is named."""
    import tomli_w

    from ssmm_pin.control import make_controller

    tables = {m: {k: list(v) for k, v in OTHER.as_dict().items()} for m in ("rnmpc", "ofnmpc")}
    path = tmp_path / "gains.toml"
    path.write_text(tomli_w.dumps({"weights": tables}))
    off = {"codegen": False}
    assert make_controller("rnmpc", robot, gains=path, **off).nmpc.params.weights == OTHER
    assert make_controller("nmpc", robot, gains=path, **off).params.weights == PAPER_WEIGHTS
    given = make_controller("rnmpc", robot, gains=path, q_u=(1.0, 1.0, 1.0), **off).nmpc.params
    assert given.q_u == (1.0, 1.0, 1.0) and given.q_pos == OTHER.q_pos
    assert make_controller("nmpc", robot, gains=path, disturbance_model="input", **off).params.weights == OTHER
    tables["rnmpc"]["q_posx"] = [1.0, 1.0, 1.0]
    path.write_text(tomli_w.dumps({"weights": tables}))
    with pytest.raises(ControllerError, match=r"gains \[weights.rnmpc\]: unknown key\(s\) \['q_posx'\]"):
        make_controller("rnmpc", robot, gains=path, **off)


def test_the_model_a_gains_file_was_tuned_with_is_read_from_its_tune_records(tmp_path):
    """tuned-<world> names the world's shipped identified model (as a name that resolves where
    the package is installed); Table 2's weights name none; records that disagree name none."""
    from ssmm_pin.scenarios.gains import available_models, tuned_model

    assert tuned_model("tuned-pinocchio") == "pinocchio" and tuned_model("tuned-mujoco") == "mujoco"
    assert {"pinocchio", "mujoco"} <= set(available_models())
    assert tuned_model("paper") is None
    mixed = tmp_path / "mixed.toml"
    mixed.write_text(
        '[tune_nmpc.training]\noverrides = ["model.file=pinocchio"]\n'
        '[tune_rnmpc.training]\noverrides = ["model.file=mine.toml"]\n'
    )
    assert tuned_model(mixed) is None and tuned_model(mixed, ("rnmpc",)) == "mine.toml"
