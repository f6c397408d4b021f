"""Controllers: one contract, bounds, NMPC tracking on its own model, ESO estimation, R-NMPC gain."""

import numpy as np
import pytest

from ssmm_pin.closed_loop import run
from ssmm_pin.control import AdrcParams, Command, NmpcController, PidController, RobustNmpcController, fal
from ssmm_pin.plant.nominal_plant import NominalPlant
from ssmm_pin.scenarios import load_scenario


@pytest.fixture(scope="module")
def disturbed():
    return load_scenario("circle-disturbance")


class ControllerContract:
    """Every controller: bounds at every step under the paper's disturbances, no NaN, reset."""

    def make(self, robot):
        raise NotImplementedError

    def test_bounds_and_finite_under_disturbances(self, robot, disturbed):
        scen = disturbed.with_duration(8.0)  # the 8 s run sees every disturbance level
        ctrl = self.make(robot)
        res = run(scen, ctrl, robot, progress=False)
        u = res["u"]
        assert np.all(np.isfinite(u)) and np.all(np.isfinite(res["q"]))
        assert np.all(np.abs(u) <= robot.input_limits + 1e-9)  # the runner applies u as returned
        assert res.metrics["input_bound_violations"] == 0 and res.metrics["non_finite_inputs"] == 0
        assert np.all(np.abs(res["u_n"] + res["u_c"] - u) < 1e-9)
        assert np.max(np.abs(res["slip"][:, 0])) == pytest.approx(0.45)

    def test_reset_restores(self, robot, disturbed):
        scen = disturbed.with_duration(1.0)
        ctrl = self.make(robot)
        first = run(scen, ctrl, robot, progress=False)["u"]
        second = run(scen, ctrl, robot, progress=False)["u"]  # run() resets the controller
        assert np.allclose(first, second, atol=1e-9)


class _Misbehaving(PidController):
    """A PID whose command leaves the bounds at step 3 and is NaN at step 5."""

    name = "misbehaving"

    def reset(self):
        super().reset()
        self.k = 0

    def step(self, t, measurement, reference):
        cmd = super().step(t, measurement, reference)
        self.k += 1
        u = cmd.u.copy()
        if self.k == 3:
            u[0] = 2 * self.u_max[0]
        if self.k == 5:
            u[1] = np.nan
        return Command(u_n=u, u_c=cmd.u_c, u=u, stats=cmd.stats)


def test_runner_applies_the_command_as_returned_and_counts_bad_ones(robot, disturbed):
    res = run(disturbed.with_duration(0.5), _Misbehaving(robot), robot, progress=False)
    assert res.metrics["input_bound_violations"] == 1 and res.metrics["non_finite_inputs"] == 1
    assert res["bound_violation"].tolist()[2] == 1 and res["non_finite"].tolist()[4] == 1
    assert res["u"][2, 0] == pytest.approx(2 * robot.input_limits[0])  # applied, not clipped
    assert res["u"][4, 1] == 0.0 and np.all(np.isfinite(res["q"]))  # a NaN cannot be applied: 0


class TestPid(ControllerContract):
    def make(self, robot):
        return PidController(robot)


@pytest.mark.slow
class TestNmpc(ControllerContract):
    def make(self, robot):
        return NmpcController(robot)


@pytest.mark.slow
class TestRnmpc(ControllerContract):
    def make(self, robot):
        return RobustNmpcController(robot)


def test_fal_branches():
    assert fal(0.01, 0.5, 0.1) == pytest.approx(0.01 / 0.1**0.5)
    assert fal(-4.0, 0.5, 0.1) == pytest.approx(-2.0)
    assert fal(0.3, 1.0, 0.1) == pytest.approx(0.3)


@pytest.mark.slow
def test_nmpc_tracks_circle_on_its_own_model(robot):
    scen = load_scenario("circle-disturbance", ["disturbance.enabled=false"]).with_duration(40.0)
    ctrl = NmpcController(robot)
    res = run(scen, ctrl, robot, plant=NominalPlant(ctrl.model, scen.duration), progress=False)
    err = np.hypot(res["base_pose"][:, 0] - res["ref_x"], res["base_pose"][:, 1] - res["ref_y"])
    after = res["t"] >= 10.0
    assert np.sqrt(np.mean(err[after] ** 2)) < 0.05
    assert res.metrics["solver_failures"] == 0


class _OffsetPlant(NominalPlant):
    """The nominal model with a constant generalized input disturbance added to u."""

    def __init__(self, model, duration, offset):
        super().__init__(model, duration)
        self.offset = np.asarray(offset, dtype=float)

    def advance(self, u):
        return super().advance(np.asarray(u) + self.offset)


@pytest.mark.slow
def test_eso_estimates_a_constant_disturbance(robot):
    scen = load_scenario("circle-disturbance", ["disturbance.enabled=false"]).with_duration(30.0)
    ctrl = RobustNmpcController(robot, adrc=AdrcParams(resync_error=(10.0, 3.0)))
    d = np.array([0.0, 3.0, 0.0, 0.8, 0.0])
    res = run(scen, ctrl, robot, plant=_OffsetPlant(ctrl.nmpc.model, scen.duration, d), progress=False)
    settled = res["t"] >= 20.0
    u_c = res["u_c"][settled].mean(axis=0)
    for i in np.flatnonzero(d):
        assert u_c[i] == pytest.approx(-d[i], rel=0.05), (i, u_c)


@pytest.mark.slow
def test_rnmpc_beats_nmpc_under_disturbances(robot, disturbed):
    """The compensator rejects the slip the NMPC's model does not know: with the hand-placed ADRC
    bandwidths (observer 6 rad/s, the dataclass's defaults) R-NMPC tracks the base 30 % better
    than NMPC on 40 s."""
    scen = disturbed.with_duration(40.0)
    hand = load_scenario("circle-disturbance", gains=["hand-tuned"]).adrc
    nmpc = run(scen, NmpcController(robot), robot, progress=False).metrics
    rnmpc = run(scen, RobustNmpcController(robot, adrc=hand), robot, progress=False).metrics
    assert rnmpc["C_zeta_b"] <= 0.7 * nmpc["C_zeta_b"], (rnmpc["C_zeta_b"], nmpc["C_zeta_b"])


@pytest.mark.slow
def test_passivity_constraint_holds_at_converged_steps(robot, disturbed):
    scen = disturbed.with_duration(5.0)
    ctrl = NmpcController(robot)
    worst = []
    from ssmm_pin.closed_loop.runner import build_plant, initial_configuration

    ref = scen.build_reference(robot)
    plant = build_plant(scen, robot)
    m = plant.reset(initial_configuration(scen, robot, ref))
    ctrl.reset()
    for _ in range(100):
        cmd = ctrl.step(m.t, m, ref)
        if not cmd.stats.failed:
            worst.append(cmd.stats.passivity_max)
        m = plant.advance(cmd.u)
    assert len(worst) >= 95
    assert max(worst) <= 1e-3 + 1e-6
