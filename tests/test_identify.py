"""Identification of the prediction model from logs, model files, and the offset-free NMPC."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ssmm_pin.closed_loop.runner import run
from ssmm_pin.control import make_controller
from ssmm_pin.control.base import Command, Controller, tracking_errors
from ssmm_pin.dynamics.prediction import NominalModel, NominalModelParams
from ssmm_pin.errors import LogNotFiniteError, LogTooShortError, NotExcitedError, ScenarioError
from ssmm_pin.identification import fit, load_log, model_file_text, read_model_file
from ssmm_pin.identification.excitation import ExcitationController, ExcitationParams
from ssmm_pin.plant.nominal_plant import NominalPlant
from ssmm_pin.scenarios import load_scenario
from ssmm_pin.studies.compare import scenario_controller

#: The world's parameters the fit must find (the prediction model's nominal: 0.7, 0.5 m/s, 1, 12 kg);
#: a world the fit can reach: its RK4 margin is 2.8, above the fit's 2.5 (at v_eps 0.3 m/s it is
#: 2.39, and the fit stops on the margin instead).
TRUTH = {"ground.mu": 0.9, "ground.v_eps": 0.35, "damping[2]": 1.5, "base_yaw.m": 14.0}
FITTED = {"mu": "ground.mu", "v_eps": "ground.v_eps", "b1": "damping[2]", "base_mass": "base_yaw.m"}


class _Hold(Controller):
    """The base's inputs zero, the arm's its gravity: the robot stands still (a log that excites
    none of the ground's parameters)."""

    name = "hold"

    def reset(self):
        pass

    def step(self, t, measurement, reference):
        u = np.zeros(self.robot.nu)
        u[2:] = self.robot.gravity(measurement.q)[list(self.robot.arm_idx_v)]
        return Command(u_n=u, u_c=np.zeros_like(u), u=u)


def _log(robot, tmp_path, name, controller, duration, values=None, noise=0.0, seed=0):
    """A run of ``controller`` on the prediction model at ``values`` (a world of known
    parameters), its velocities with white noise of ``noise`` [m/s, rad/s], saved as a run folder."""
    model = NominalModel(robot, NominalModelParams(dt=0.05), values=values)
    scen = load_scenario("circle-disturbance", ["disturbance.enabled=false"]).with_duration(duration)
    res = run(scen, controller, robot, plant=NominalPlant(model, duration), progress=False)
    rng = np.random.default_rng(seed)
    res.series["v"] = res.series["v"] + noise * rng.standard_normal(res.series["v"].shape)
    return res.save(tmp_path / name)


@pytest.mark.slow
def test_identification_recovers_known_parameters_within_their_standard_errors(robot, tmp_path):
    folder = _log(
        robot, tmp_path, "excite", ExcitationController(robot, ExcitationParams(duration=15)), 15, TRUTH, 1e-3
    )
    result, _, par = fit(
        [load_log(folder, robot)], robot, list(FITTED), steps=10, stride=10, progress=False, codegen=False
    )
    truth = np.array([TRUTH[FITTED[n]] for n in result.names])
    assert np.all(np.abs(result.value - truth) <= 3 * result.standard_error), (
        result.value,
        truth,
        result.standard_error,
    )
    assert np.all(np.abs(result.nominal - truth) > 3 * result.standard_error)  # the nominal was far off
    assert result.rms_after < 0.01 * result.rms_before
    assert result.values["base_yaw.m"] == pytest.approx(result.value[result.names.index("base_mass")])


def test_a_bad_log_gets_a_named_error(robot, tmp_path):
    folder = _log(robot, tmp_path, "still", _Hold(robot), 2.0, noise=1e-3)
    with pytest.raises(NotExcitedError, match=r"mu \(information"):
        fit([load_log(folder, robot)], robot, ["mu", "b3"], steps=5, stride=5, progress=False, codegen=False)
    with pytest.raises(LogTooShortError, match="at least 21"):
        load_log(_log(robot, tmp_path, "short", _Hold(robot), 0.5), robot)
    data = dict(np.load(folder / "timeseries.npz"))
    data["v"][7, 2] = np.nan
    np.savez_compressed(folder / "timeseries.npz", **data)
    with pytest.raises(LogNotFiniteError, match="v is not finite at row 7"):
        load_log(folder, robot)


@pytest.mark.slow
def test_a_model_file_sets_what_the_controllers_predict_with(robot, tmp_path):
    model = NominalModel(robot, NominalModelParams(dt=0.05))
    values = {"ground.mu": 1.1, "damping[2]": 2.0}
    path = tmp_path / "model.toml"
    path.write_text(
        model_file_text(
            _FakeResult(values=values, names=["mu"], value=np.array([1.1]), standard_error=np.array([0.01]))
        )
    )
    assert read_model_file(path) == values
    scen = load_scenario("circle-disturbance", [f"model.file={path}"])
    for name in ("rnmpc", "ofnmpc"):  # the R-NMPC holds the plain NMPC
        ctrl = scenario_controller(scen, name, robot)
        nmpc = getattr(ctrl, "nmpc", ctrl)
        th = nmpc.model.theta_value
        for k, v in values.items():
            assert th[nmpc.model.names.index(k)] == v
        others = [i for i, n in enumerate(model.names) if n not in values]
        assert np.array_equal(th[others], model.theta_value[others])
    (tmp_path / "bad.toml").write_text("[values]\nmu = 'x'\n")
    with pytest.raises(ScenarioError, match="is not a finite number"):
        load_scenario("circle-disturbance", [f"model.file={tmp_path / 'bad.toml'}"]).model.values()


@dataclasses.dataclass
class _FakeResult:
    values: dict
    names: list
    value: np.ndarray
    standard_error: np.ndarray
    nominal: np.ndarray = dataclasses.field(default_factory=lambda: np.array([0.7]))
    logs: list = dataclasses.field(default_factory=list)
    holdout: list = dataclasses.field(default_factory=list)
    steps: int = 20
    iterations: int = 1
    rms_before: float = 1.0
    rms_after: float = 0.5
    errors: dict = dataclasses.field(default_factory=dict)


class _Pushed(NominalPlant):
    """The prediction model as the world, with a constant input disturbance."""

    push = np.array([-8.0, -6.0, 0.0, 3.0, 0.0])

    def advance(self, u):
        return super().advance(np.asarray(u) + self.push)


@pytest.mark.slow
def test_offset_free_nmpc_removes_a_constant_input_disturbances_steady_error(robot):
    scen = load_scenario("circle-disturbance", ["disturbance.enabled=false"]).with_duration(15.0)
    ref = scen.build_reference(robot)
    steady = {}
    for name in ("nmpc", "ofnmpc"):
        ctrl = make_controller(name, robot, 0.05, gains="paper")
        res = run(
            scen, ctrl, robot, plant=_Pushed(NominalModel(robot, NominalModelParams(dt=0.05)), 15.0), progress=False
        )
        errs = [tracking_errors(robot, q, v, ref.sample([t])) for q, v, t in zip(res["q"], res["v"], res["t"])][-40:]
        steady[name] = {k: max(float(np.max(np.abs(e[k]))) for e in errs) for k in ("along", "cross", "arm")}
    # the plain NMPC keeps an offset (measured: along 0.016 m, cross 0.048 m, arm 0.086 rad)
    assert steady["nmpc"]["along"] > 0.005 and steady["nmpc"]["cross"] > 0.02 and steady["nmpc"]["arm"] > 0.03
    for k in ("along", "cross", "arm"):
        assert steady["ofnmpc"][k] < 0.1 * steady["nmpc"][k], steady
    assert np.allclose(ctrl.observer.d, _Pushed.push, atol=1e-3)


@pytest.mark.parametrize("world", ["mujoco", "pinocchio"])
def test_a_shipped_model_is_named_by_its_world_and_is_stable_for_the_nmpcs_rk4(world, robot, tmp_path, monkeypatch):
    """``model.file = mujoco | pinocchio`` reads the model identified from that world's excitation
    run (its file says the command that made it), from any working directory; the NMPC's RK4
    step is stable on it (margin >= 1, the fit's floor of 2.5 kept); a name that is neither a
    file nor a shipped model is refused naming both."""
    from ssmm_pin.identification.model_file import HEADER
    from ssmm_pin.scenarios.gains import available_models

    monkeypatch.chdir(tmp_path)
    path = available_models()[world]
    lines = path.read_text().splitlines()
    assert lines[0] == HEADER and "ssmm-pin identify --excite" in lines[1]
    assert ("plant.engine=mujoco" in lines[1]) == (world == "mujoco")
    scen = load_scenario("circle-disturbance", [f"model.file={world}"])
    assert scen.model.path() == path and scen.model.values() == read_model_file(path)
    model = NominalModel(robot, NominalModelParams(dt=scen.timing.control_period), values=scen.model.values())
    assert model.rk4_margin()[0] >= 2.5
    with pytest.raises(ScenarioError, match=r"model.file nope: no such file, nor a shipped model's name \(mujoco"):
        load_scenario("circle-disturbance", ["model.file=nope"]).model.values()
