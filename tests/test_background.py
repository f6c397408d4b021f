"""A new structure's code, built fast and in the background: large generated functions compile in
units of their own (at -O1, in parallel), and a controller whose library is not cached runs its
functions interpreted until a thread has compiled them, then switches to the same plans."""

import time

import casadi as ca
import numpy as np
import pytest

from ssmm_pin.dynamics import background, cache, codegen, units

#: How long a test waits for a build it released [s] (a deadline, not a timing).
DEADLINE_S = 600.0


def _chain(name: str, k: float, n: int = 10) -> ca.Function:
    """Enough straight-line code to be a large function (with a small LARGE_FUNCTION)."""
    x = ca.SX.sym("x", n)
    y = x
    for i in range(20):
        y = ca.sin(y) * ca.cos(y + i) + k * y * 1e-3
    return ca.Function(name, [x], [y])


def _functions(k: float) -> list[ca.Function]:
    """A large SX function, a small one, and an MX function calling both (calls across units)."""
    big, small = _chain("big", k), ca.Function("small", [x := ca.SX.sym("x", 10)], [ca.exp(-x) * k])
    X = ca.MX.sym("x", 10)
    both = ca.Function("both", [X], [big(X) + small(X), ca.sum1(big(2 * X))])
    return [both, big, small]


def _slow_cc(tmp_path, flag, pattern: str) -> str:
    """A C compiler that waits for ``flag`` to exist before it compiles a file whose name has
    ``pattern`` (anything else, and ``--version``, at once)."""
    path = tmp_path / "slowcc"
    path.write_text(
        "#!/bin/sh\n"
        'if [ "$1" = "--version" ]; then exec cc --version; fi\n'
        f'case " $* " in *{pattern}*) while [ ! -e "{flag}" ]; do sleep 0.05; done;; esac\n'
        'exec cc "$@"\n'
    )
    path.chmod(0o755)
    return str(path)


def _builds(tmp_path, prefix: str) -> list[str]:
    log = tmp_path / "codegen" / "build.log"
    return [line for line in log.read_text().splitlines() if f" {prefix}-" in line] if log.is_file() else []


def test_large_functions_compile_in_units_of_their_own_to_the_same_values(tmp_path, monkeypatch, rng):
    """With a small LARGE_FUNCTION, ``big`` gets a unit at -O1, called from the main unit; the
    library's functions equal the interpreted ones; a second library of the same name (other
    functions, the same internal names) loads beside it and keeps its own values."""
    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path))
    monkeypatch.setattr(units, "LARGE_FUNCTION", 20_000)
    x = rng.uniform(-1, 1, 10)
    libs = {}
    for k in (1.0, 3.0):
        funs = _functions(k)
        libs[k] = codegen.compiled(funs, "split")
        manifest = cache.read_manifest(codegen.library_path(funs, "split"))
        levels = {u["file"]: u["level"] for u in manifest["units"]}
        assert sorted(levels.values()) == ["-O1", "-O2"], levels  # the main unit and big's
        assert (manifest["level"], manifest["intended"]) == ("-O2", "-O2")
    for k, lib in libs.items():
        for f in _functions(k):
            want = [np.asarray(o) for o in f(x)] if f.n_out() > 1 else [np.asarray(f(x))]
            got = [np.asarray(o) for o in lib[f.name()](x)] if f.n_out() > 1 else [np.asarray(lib[f.name()](x))]
            for a, b in zip(got, want):
                assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(b).max()), (k, f.name())


def test_a_function_in_no_known_layout_stays_one_unit():
    source = "int main(void) { return 0; }\n"
    assert [u.source for u in units.split(source, large=1)] == [source]


def test_a_background_build_runs_once_and_hands_over_the_compiled_functions(tmp_path, monkeypatch, rng):
    """While the compiler waits the build is pending (a second request gets the same build);
    released, it finishes, its functions equal the interpreted ones, and the next request finds
    the library in the cache: one build in the log."""
    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path))
    flag = tmp_path / "release"
    monkeypatch.setenv("CC", _slow_cc(tmp_path, flag, "slowf"))
    funs = [_chain("slowf", 2.0)]
    build = background.compiled_later(funs, "slowf", label="slowf for the test")
    assert not build.done() and "building slowf for the test" in build.status()
    assert background.compiled_later(funs, "slowf") is build and build in background.pending()
    flag.touch()
    assert build.wait(DEADLINE_S) and build.built
    x = rng.uniform(-1, 1, 10)
    got = np.asarray(build.functions()["slowf"](x)).ravel()
    assert np.abs(got - np.asarray(funs[0](x)).ravel()).max() <= 1e-12
    again = background.compiled_later(funs, "slowf")
    assert again.done() and not again.built and build not in background.pending()
    assert len(_builds(tmp_path, "slowf")) == 1


def test_finish_waits_for_the_builds_still_running(tmp_path, monkeypatch):
    """What a command ends with: the build released later is waited for, and its library cached."""
    import threading

    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path))
    flag = tmp_path / "release"
    monkeypatch.setenv("CC", _slow_cc(tmp_path, flag, "late"))
    build = background.compiled_later([_chain("late", 1.0)], "late")
    assert background.pending() == [build]
    threading.Timer(0.2, flag.touch).start()
    background.finish(progress=False)
    assert build.done() and background.pending() == [] and build.lib.is_file()


def test_a_failing_background_build_says_why_when_asked(tmp_path, monkeypatch):
    from ssmm_pin.errors import CompilationError

    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "false")
    build = background.compiled_later([_chain("nocc", 1.0)], "nocc")
    assert build.wait(DEADLINE_S)
    with pytest.raises(CompilationError, match="false failed on nocc.c"):
        build.functions()
    assert [p.suffix for p in (tmp_path / "codegen").glob("nocc-*")] == [".lock"]  # nothing cached
    assert not list((tmp_path / "codegen").glob(".tmp-*"))  # its sources are gone


@pytest.mark.slow
def test_a_controller_whose_compile_is_slow_steps_at_once_and_switches_to_the_same_plans(robot, tmp_path, monkeypatch):
    """An empty cache and a compiler that waits: the NMPC is built and steps with its interpreted
    functions (the run counts those steps); released, the build finishes while it steps, it
    switches, and a controller compiled from the start gives the same plans, to 1e-9, on the
    same measurements; the library was built once."""
    from ssmm_pin.closed_loop import run
    from ssmm_pin.closed_loop.runner import build_plant, initial_configuration
    from ssmm_pin.control import NmpcController
    from ssmm_pin.scenarios import load_scenario

    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path))
    flag = tmp_path / "release"
    monkeypatch.setenv("CC", _slow_cc(tmp_path, flag, "nmpc_nmpc_qp_condensed"))
    scen = load_scenario("circle-disturbance").with_duration(0.5)
    ctrl = NmpcController(robot)
    assert not ctrl.codegen and ctrl.building.startswith("building the NMPC of")
    result = run(scen, ctrl, robot, progress=False)  # 10 steps, all before the compiler may start
    assert result.metrics["interpreted_steps"] == result.metrics["steps"] == 10
    ref = scen.build_reference(robot)
    plant = build_plant(scen.with_duration(60.0), robot)
    meas = plant.reset(initial_configuration(scen, robot, ref))
    ctrl.reset()
    history, start = [], time.monotonic()
    flag.touch()
    while len(history) < 1200 and not (ctrl.codegen and history[-3:] and all(h[2] for h in history[-3:])):
        assert time.monotonic() - start < DEADLINE_S, "the released build did not finish"
        cmd = ctrl.step(meas.t, meas, ref)
        history.append((meas, ctrl.last_plan.copy(), ctrl.codegen))
        meas = plant.advance(cmd.u)
    assert not history[0][2] and history[-1][2] and ctrl.building == ""
    twin = NmpcController(robot)  # the library is in the cache now
    assert twin.codegen and len(_builds(tmp_path, "nmpc_nmpc_qp_condensed")) == 1
    twin.reset()
    for meas, plan, _ in history:
        twin.step(meas.t, meas, ref)
        assert np.abs(twin.last_plan - plan).max() <= 1e-9 * max(1.0, np.abs(plan).max())


@pytest.mark.slow
def test_a_sweep_of_two_workers_on_an_empty_cache_builds_each_library_once(tmp_path, monkeypatch):
    """Two pool workers start NMPC runs of one structure at once on an empty cache: each runs
    while one of them compiles, and every library is in the build log once."""
    from ssmm_pin.studies.sweep import SweepSpec, sweep

    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path / "cache"))
    spec = SweepSpec(
        scenario="circle-disturbance",
        controllers=("nmpc",),
        vary={"disturbance.angular_amplitude": (0.0, 0.3, 4)},
        duration=0.3,
    )
    rows = sweep(spec, tmp_path / "out", workers=2, progress=False)
    assert [r["status"] for r in rows] == ["ok"] * 4
    assert any(r["interpreted_steps"] > 0 for r in rows)  # they ran before the library was there
    names = [
        line.split()[1].split("-")[0]
        for line in (tmp_path / "cache" / "codegen" / "build.log").read_text().splitlines()
    ]
    assert sorted(set(names)) == sorted(names) and "nmpc_nmpc_qp_condensed" in names, names


def test_a_run_counts_the_steps_its_controller_ran_before_its_code_was_built(robot):
    """The runner asks the controller what it builds before each step: the steps while it says
    something are ``interpreted_steps`` in the metrics, and a controller that builds nothing has 0."""
    from ssmm_pin.closed_loop import run
    from ssmm_pin.control import PidController
    from ssmm_pin.scenarios import load_scenario

    class Building(PidController):
        """A PID that says it is building for its first 3 steps."""

        def reset(self) -> None:
            super().reset()
            self.steps = 0

        @property
        def building(self) -> str:
            return "building the test's code (1 s)" if self.steps < 3 else ""

        def step(self, t, measurement, reference):
            self.steps += 1
            return super().step(t, measurement, reference)

    scen = load_scenario("circle-disturbance").with_duration(0.5)
    assert run(scen, Building(robot), robot, progress=False).metrics["interpreted_steps"] == 3
    assert run(scen, PidController(robot), robot, progress=False).metrics["interpreted_steps"] == 0
