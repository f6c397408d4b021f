"""The ``ssmm-pin`` command line."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import threading
from pathlib import Path

import numpy as np

from ssmm_pin.errors import CompilerInterrupted, ScenarioError, SimulationError, SsmmError


def _cmd_info(args: argparse.Namespace) -> int:
    from ssmm_pin import load_robot
    from ssmm_pin.dynamics import backend_name

    robot = load_robot(args.urdf)
    q0 = robot.configuration()
    print(robot)
    print(f"urdf: {robot.urdf_path}")
    print("joints (name: idx_q, idx_v):")
    for name in robot.base_joint_names + robot.arm_joint_names:
        j = robot.joint(name)
        print(f"  {name}: q[{j.idx_q}:{j.idx_q + j.nq}] v[{j.idx_v}]")
    print(f"inputs u: {list(robot.input_names)}, |u| <= {robot.input_limits.tolist()}")
    print(f"damping (b): {robot.damping.tolist()}")
    print(f"armature: {np.asarray(robot.model.armature).tolist()}")
    print(f"symbolic backend: {backend_name()}")
    from ssmm_pin.experiments.scenario import ENGINES, available_gains, world_gains

    for engine in ENGINES:
        name = world_gains(engine)
        print(
            f"gains on the {engine} world (unless --gains or the scenario says otherwise): {name} ({available_gains()[name]})"
        )
    sym = robot.symbolic()
    print(f"symbolic functions cached in: {sym.cache_dir}")
    with np.printoptions(precision=4, suppress=True, linewidth=120):
        print(f"q0 = {q0}")
        print(f"M(q0) =\n{robot.mass_matrix(q0)}")
        print(f"G(q0) = {robot.gravity(q0)}")
    return 0


def _scenario(args):
    from ssmm_pin.experiments import load_scenario

    scen = load_scenario(args.scenario, args.set or [], gains=args.gains or [])
    return scen.with_duration(args.duration) if args.duration is not None else scen


def _out(args, default: str) -> Path:
    return Path(args.out) if args.out else Path("runs") / default


def _cmd_view(args) -> int:
    import signal
    import time
    import tomllib

    from ssmm_pin import load_robot
    from ssmm_pin.experiments import Result
    from ssmm_pin.experiments.scenario import scenario_from_dict
    from ssmm_pin.viz.meshcat import RobotViewer, ViewServer, page_config, write_html

    run_dir = Path(args.run_dir)
    res = Result.load(run_dir)
    terrain = scenario_from_dict(tomllib.loads(res.scenario_toml), str(run_dir / "scenario.toml")).terrain
    kept = run_dir / Path(res.metadata.get("robot_urdf", "")).name  # the composed URDF kept with the run
    if args.arm is not None:
        robot = load_robot(arm=args.arm)
    elif args.urdf is not None:
        robot = load_robot(args.urdf)
    else:
        robot = load_robot(kept if kept.suffix == ".urdf" and kept.is_file() else res.metadata.get("robot_urdf"))
    if args.html:
        start = time.perf_counter()
        path = write_html(res, robot, args.html, fps=args.fps, terrain=terrain)
        print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB) in {time.perf_counter() - start:.1f} s")
        return 0
    with ViewServer(run_dir / "meshcat.log") as server:
        signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
        viewer = RobotViewer(robot, server.zmq_url)
        viewer.add_terrain(terrain, res)
        frames = viewer.animate(res, args.fps)
        server.set_page(page_config({"ssmm": viewer}, np.column_stack([res["ref_x"], res["ref_y"]])))
        print(f"playing {frames} frames of {run_dir} at {server.url}", flush=True)
        print("stop with Ctrl-C", flush=True)
        try:
            deadline = time.monotonic() + args.exit_after if args.exit_after else None
            while deadline is None or time.monotonic() < deadline:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
    return 0


def _html_for(args, folders: list[Path], together: Path | None = None) -> None:
    """With ``--html``: an animation page per run folder, and with ``together`` one page with
    every run of ``folders`` on the same path (the comparison)."""
    if not getattr(args, "html", False):
        return
    import tomllib

    from ssmm_pin import load_robot
    from ssmm_pin.experiments import Result
    from ssmm_pin.experiments.scenario import scenario_from_dict
    from ssmm_pin.viz.meshcat import write_html

    robot = load_robot(arm=getattr(args, "arm", None))
    runs = {}
    for folder in folders:
        res = runs[folder.name] = Result.load(folder)
        terrain = scenario_from_dict(tomllib.loads(res.scenario_toml), str(folder)).terrain
        print(f"3D view: {write_html(res, robot, folder / 'animation.html', terrain=terrain)}")
    if together is not None:
        print(f"3D view, all controllers: {write_html(runs, robot, together, terrain=terrain)}")


def _stop_at_the_next_step() -> threading.Event:
    """Ctrl-C and SIGTERM set the returned event, which the running closed loop reads to stop at
    its next control step (a ``KeyboardInterrupt`` raised inside CasADi's C code can surface as a
    ``SystemError``); a second Ctrl-C interrupts at once."""
    import signal

    stop = threading.Event()

    def handler(signum, frame):
        if stop.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop


def _serve_until_interrupted(exit_after: float | None, stop: threading.Event | None) -> None:
    """Keep a view up until Ctrl-C / SIGTERM (``stop`` set, or ``exit_after`` seconds)."""
    import time

    deadline = time.monotonic() + exit_after if exit_after else None
    try:
        while (deadline is None or time.monotonic() < deadline) and not (stop is not None and stop.is_set()):
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    if stop is not None:
        stop.clear()


@contextlib.contextmanager
def _live_view(args, scen, robot, names: list[str], log: Path):
    """With ``--view``: the managed meshcat server and the page of a live scene with one robot
    per name; yields the scene (or None without ``--view``)."""
    if not getattr(args, "view", False):
        yield None
        return
    from ssmm_pin.experiments.runner import initial_configuration
    from ssmm_pin.viz.figures import COLORS, LABELS
    from ssmm_pin.viz.meshcat import LiveScene, ViewServer

    ref = scen.build_reference(robot)
    t = np.arange(0.0, scen.duration, scen.timing.control_period)
    rows = ref.sample(t)
    log.parent.mkdir(parents=True, exist_ok=True)
    with ViewServer(log) as server:
        live = LiveScene(
            server,
            robot,
            np.column_stack([rows["x"], rows["y"]]),
            {n: (COLORS.get(n, "tab:gray"), LABELS.get(n, n)) for n in names},
            rate=args.view_rate,
            terrain=scen.terrain,
            q0=initial_configuration(scen, robot, ref),
        )
        print(
            f"live view: {server.url} (at most {args.view_rate:g} updates/s; Ctrl-C stops the run and the view)",
            flush=True,
        )
        yield live
        print("run finished; the view stays up: stop it with Ctrl-C", flush=True)
        _serve_until_interrupted(args.exit_after, args.stop)


def _cmd_sweep(args) -> int:
    from ssmm_pin.experiments.scenario import gains_overrides
    from ssmm_pin.experiments.sweep import SweepSpec, parse_vary, sweep

    if not args.vary:
        raise ScenarioError("sweep: give at least one --vary KEY=LO:HI:N")
    spec = SweepSpec(
        scenario=args.scenario,
        controllers=tuple(args.controller or ["pid", "nmpc", "rnmpc"]),
        vary=dict(parse_vary(v) for v in args.vary),
        samples=args.samples,
        seed=args.seed,
        duration=args.duration,
        overrides=tuple(o for g in args.gains or [] for o in gains_overrides(g)) + tuple(args.set or []),
    )
    out = Path(args.out) if args.out else Path("runs") / f"sweep-{Path(args.scenario).stem}"
    rows = sweep(spec, out, workers=args.workers, scheduler=args.scheduler, dask_local=args.dask_local)
    failed = sum(r["status"] != "ok" for r in rows)
    print(f"{len(rows)} runs ({failed} failed) in {out / 'results.csv'}; figures: {out}/sweep_*.png")
    summary = json.loads((out / "summary.json").read_text())
    for ctrl, c in summary.items():
        print(
            f"  {ctrl}: {c['runs']} runs, {c['failed_runs']} failed, {c['solver_failures']} solver failures, "
            f"{c['input_bound_violations']} bound violations, {c['non_finite_inputs']} non-finite inputs"
        )
    print(f"reliability per controller (with the run ids): {out / 'summary.json'}")
    return 0


#: Exit status of a run that failed (its status, or a SimulationError); 2 is bad input.
EXIT_RUN_FAILED = 3


def _failed_runs(results: dict) -> int:
    """0 when every run is "ok"; else each failure's reason on stderr and :data:`EXIT_RUN_FAILED`."""
    failed = {n: r.metrics for n, r in results.items() if r.metrics.get("status", "ok") != "ok"}
    for name, m in failed.items():
        print(f"ssmm-pin: run failed: {name} on {m['scenario']}: {m['status_reason']}", file=sys.stderr)
    return EXIT_RUN_FAILED if failed else 0


def _cmd_scenarios(args) -> int:
    from ssmm_pin.experiments import available_scenarios, load_scenario

    for name in available_scenarios():
        s = load_scenario(name)
        print(f"{name:24s} {s.duration:6.0f} s  {s.description}")
    return 0


def _cmd_run(args) -> int:
    from ssmm_pin import load_robot
    from ssmm_pin.experiments.compare import run_one

    scen = _scenario(args)
    out = _out(args, f"{scen.name}-{args.controller}")
    robot = load_robot(arm=args.arm)
    with _live_view(args, scen, robot, [args.controller], out.parent / f"{out.name}-meshcat.log") as live:
        observer = live.observer(args.controller) if live else None
        res = run_one(scen, args.controller, robot, out, observer=observer, stop=args.stop)
    _html_for(args, [out])
    print(json.dumps(res.metrics, indent=2))
    print(f"run folder: {out}")
    return _failed_runs({args.controller: res})


def _cmd_compare(args) -> int:
    from ssmm_pin import load_robot
    from ssmm_pin.control import CONTROLLERS
    from ssmm_pin.experiments.compare import compare

    scen = _scenario(args)
    out = _out(args, f"{scen.name}-compare")
    robot = load_robot(arm=args.arm)
    with _live_view(args, scen, robot, list(CONTROLLERS), out / "meshcat.log") as live:
        results = compare(scen, robot, out, live=live, stop=args.stop)
    _html_for(args, [out / name for name in results], together=out / "animation.html")
    print((out / "report.md").read_text())
    print(f"comparison folder: {out}")
    return _failed_runs(results)


def _cmd_tune(args) -> int:
    from ssmm_pin.experiments.scenario import gains_overrides
    from ssmm_pin.experiments.tuning import TrainingSet, neighbours_markdown, tune, write_tune_folder

    training = TrainingSet(
        scenarios=tuple(args.scenario),
        n=args.conditions,
        duration=args.duration,
        overrides=tuple(o for g in args.gains or [] for o in gains_overrides(g)) + tuple(args.set or []),
    )
    world = training.load()[0].plant.engine
    out = Path(args.out) if args.out else Path("runs") / f"tune-{args.controller}-{world}"
    result = tune(
        args.controller,
        training,
        budget=args.budget,
        seed=args.seed,
        n_init=args.n_init,
        workers=args.workers,
        scheduler=args.scheduler,
        dask_local=args.dask_local,
        folder=out,
    )
    write_tune_folder(result, out)
    print(neighbours_markdown(result))
    worst = result.worst_neighbour()
    print(
        f"{result.settings['evaluations']} evaluations ({result.settings['replayed']} replayed from {out / 'history.csv'}); "
        f"best ±20 % neighbour: {worst.knob} x{worst.factor} ({worst.change:+.2%}); gains: {out / 'gains.toml'} "
        f"(use with --gains), figure: {out / 'tuning.png'}"
    )
    return 0


def _cmd_arms(args) -> int:
    from ssmm_pin.model.arms import registry_arms

    arms = registry_arms()
    near = ("does not load",)  # serial arms that could be mounted but for this
    shown = {n: i for n, i in arms.items() if args.all or i.mountable or i.status.startswith(near)}
    print(f"{'name':28s} {'DoF':>3s}  {'tool link':28s} mountable")
    for name, info in shown.items():
        why = "yes" if info.mountable else f"no: {info.status}"
        if info.mountable and info.continuous:
            why += f" ({info.continuous} continuous joint(s))"
        if info.note:
            why += f" ({info.note})"
        print(f"{name:28s} {info.dof:3d}  {info.tool or '-':28s} {why}")
    hidden = len(arms) - len(shown)
    if hidden:
        print(
            f"({hidden} more robots of example-robot-data's registry are not fixed-base serial arms: --all lists them)"
        )
    print("mount one with --arm NAME (run, compare, sweep) or load_robot(arm=NAME, tool=LINK)")
    return 0


def _cmd_cache(args) -> int:
    from ssmm_pin.dynamics import cache

    if args.action == "clear":
        n = cache.clear()
        print(f"removed {n} entries from {cache.cache_root()}")
        return 0
    info = cache.info()
    print(
        f"cache: {info['root']} ($SSMM_PIN_CACHE), {info['bytes'] / 1e6:.1f} MB of {info['limit_bytes'] / 1e6:.0f} MB "
        "($SSMM_PIN_CACHE_MAX_MB; least recently used entries go first)"
    )
    for part, p in info["parts"].items():
        print(f"  {part:9s} {p['entries']:4d} entries, {p['bytes'] / 1e6:8.1f} MB")
    if info["oldest"]:
        print(f"least recently used: {info['oldest']}")
    for fb in info["fallbacks"]:
        print(f"fallback build: {fb['path']} at {fb['level']} (intended {fb['intended']}; rebuilt at it later)")
    return 0


def _cmd_demo(args) -> int:
    from ssmm_pin import load_robot
    from ssmm_pin.experiments import Result, load_scenario
    from ssmm_pin.experiments.compare import compare
    from ssmm_pin.viz.meshcat import write_html

    scen = load_scenario("circle-disturbance").with_duration(args.duration)
    out = Path(args.out) if args.out else Path("runs") / "demo"
    print(
        f"demo: PID, NMPC, R-NMPC and the offset-free NMPC on {scen.name}, {scen.duration:.0f} s (first run compiles the NMPC, ~1 min)"
    )
    robot = load_robot()
    results = compare(scen, robot, out, stop=args.stop)
    path = write_html(
        {name: Result.load(out / name) for name in results}, robot, out / "animation.html", terrain=scen.terrain
    )
    print((out / "report.md").read_text())
    print(f"figures: {out / 'tracking.png'}, {out / 'indices.png'}; 3D: {path} (the four controllers)")
    return 0


def _cmd_identify(args) -> int:
    from ssmm_pin import load_robot
    from ssmm_pin.experiments import load_scenario
    from ssmm_pin.experiments.excitation import ExcitationParams, excite
    from ssmm_pin.experiments.identify import identify, summary_markdown

    robot = load_robot(arm=args.arm)
    out = Path(args.out)
    folders, holdout = list(args.run_dir), list(args.holdout or [])
    if args.excite:
        scen = load_scenario(args.scenario, args.set or [])
        base = out.parent / f"{out.stem}-excitation"
        fit_params = ExcitationParams(duration=args.excite_duration, seed=0)
        held_params = ExcitationParams(duration=args.excite_duration / 2, seed=1)
        print(
            f"excitation in the {scen.plant.engine} world: {fit_params.duration:g} s to fit, {held_params.duration:g} s held out"
        )
        excite(scen, robot, base / "fit", fit_params)
        excite(scen, robot, base / "holdout", held_params)
        folders.append(base / "fit")
        holdout.append(base / "holdout")
        print(f"excitation runs: {base / 'fit'}, {base / 'holdout'}")
    if not folders:
        raise ScenarioError("identify: give run folders to fit, or --excite to log an excitation run first")
    result = identify(folders, robot, out, params=args.params, holdout=holdout, steps=args.steps, stride=args.stride)
    print(summary_markdown(result))
    print(f"model file: {out} (use with --set model.file={out}); figure: {out.with_suffix('.png')}")
    return 0


GAINS_HELP = "a gains file ([pid] / [adrc] tables, e.g. from `ssmm-pin tune`) over the scenario's (repeatable)"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ssmm-pin``."""
    parser = argparse.ArgumentParser(prog="ssmm-pin", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("info", help="print the model, the symbolic backend, M(q0) and G(q0)")
    p.add_argument("--urdf", default=None, help="an SSMM URDF (default: the paper's robot)")
    p.set_defaults(func=_cmd_info)
    p = sub.add_parser("scenarios", help="list the shipped scenarios")
    p.set_defaults(func=_cmd_scenarios)
    from ssmm_pin.control import CONTROLLERS

    for name, func, hlp in (
        ("run", _cmd_run, "one controller on a scenario"),
        ("compare", _cmd_compare, "PID, NMPC, R-NMPC and the offset-free NMPC on a scenario"),
    ):
        p = sub.add_parser(name, help=hlp)
        p.add_argument("scenario", help="a shipped scenario name (see `ssmm-pin scenarios`) or a TOML path")
        if name == "run":
            p.add_argument("--controller", choices=CONTROLLERS, default="rnmpc")
        p.add_argument("--duration", type=float, default=None, help="run length [s] (default: the scenario's)")
        p.add_argument("--out", default=None, help="output folder (default: runs/<scenario>-...)")
        p.add_argument(
            "--set",
            action="append",
            metavar="KEY=VALUE",
            help="override a scenario value, e.g. disturbance.angular_amplitude=0.2 (repeatable)",
        )
        p.add_argument(
            "--html",
            action="store_true",
            help="also write animation.html (self-contained 3D view) per run; compare: also one page with all of them",
        )
        p.add_argument("--gains", action="append", metavar="FILE", help=GAINS_HELP)
        p.add_argument("--view", action="store_true", help="watch the run(s) live in the browser (prints the URL)")
        p.add_argument(
            "--view-rate",
            type=float,
            default=10.0,
            metavar="HZ",
            help="most live-view updates per second of wall time (default 10)",
        )
        p.add_argument(
            "--exit-after",
            type=float,
            default=None,
            metavar="S",
            help="with --view: stop serving S seconds after the run (default: at Ctrl-C)",
        )
        p.add_argument(
            "--arm",
            default=None,
            metavar="NAME|PATH",
            help="mount another arm: an example-robot-data name (z1, panda, ur5, ...) or a fixed-base arm URDF",
        )
        p.set_defaults(func=func)
    p = sub.add_parser("sweep", help="many runs over scenario parameters (local process pool, or Dask)")
    p.add_argument("scenario", help="a shipped scenario name or a TOML path")
    p.add_argument("--controller", action="append", choices=CONTROLLERS, help="repeatable (default: all three)")
    p.add_argument("--vary", action="append", metavar="KEY=LO:HI:N", help="a swept parameter (repeatable; grid of all)")
    p.add_argument("--samples", type=int, default=None, help="random draws in the --vary ranges instead of the grid")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=None, help="run length [s] (default: the scenario's)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="fixed override of every run")
    p.add_argument("--gains", action="append", metavar="FILE", help=GAINS_HELP)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://host:8786"
    )
    p.add_argument("--dask-local", action="store_true", help="run on a Dask LocalCluster of --workers processes")
    p.add_argument("--out", default=None)
    p.set_defaults(func=_cmd_sweep)
    p = sub.add_parser("view", help="play a run folder in the browser (meshcat), or write it as HTML")
    p.add_argument("run_dir", help="a run folder (from `ssmm-pin run` or `compare`)")
    p.add_argument("--html", default=None, metavar="FILE", help="write a self-contained HTML page instead of serving")
    p.add_argument("--fps", type=float, default=10.0, help="animation frame rate [frames/s] (subsampling)")
    p.add_argument("--urdf", default=None, help="robot URDF (default: the one recorded in the run)")
    p.add_argument(
        "--arm", default=None, metavar="NAME|PATH", help="the arm the run was made with (default: the recorded URDF)"
    )
    p.add_argument("--exit-after", type=float, default=None, metavar="S", help="stop serving after S seconds")
    p.set_defaults(func=_cmd_view)
    p = sub.add_parser(
        "tune", help="tune the PID's or the ADRC's free gains on random disturbed and mismatched training conditions"
    )
    p.add_argument(
        "scenario",
        nargs="*",
        default=["circle-disturbance", "lemniscate-disturbance", "square-mismatch"],
        help="scenarios whose path kinds the training conditions take in turn (default: the circle, lemniscate "
        "and square tests; their disturbance, friction and mismatch are drawn, never their values)",
    )
    p.add_argument(
        "--controller",
        choices=["pid", "adrc", "offset_free"],
        required=True,
        help="pid, adrc (run in the R-NMPC) or offset_free (the observer of the offset-free NMPC, run in it)",
    )
    p.add_argument("--budget", type=int, default=150, help="evaluations (one run per training condition each)")
    p.add_argument(
        "--conditions", type=int, default=12, help="training conditions (seeds 0, 1, ... of the training split)"
    )
    p.add_argument("--duration", type=float, default=60.0, help="length of each training run [s]")
    p.add_argument("--seed", type=int, default=0, help="seed of the Sobol start points")
    p.add_argument("--n-init", type=int, default=8, help="Sobol start points per channel group")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes running the evaluations' runs")
    p.add_argument("--scheduler", default=None, metavar="ADDR", help="a Dask scheduler's address (tcp://host:8786)")
    p.add_argument("--dask-local", action="store_true", help="run on a Dask LocalCluster of --workers processes")
    p.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="override of every run, e.g. plant.engine=mujoco"
    )
    p.add_argument(
        "--gains", action="append", metavar="FILE", help="start from these gains (default: the world's shipped ones)"
    )
    p.add_argument(
        "--out",
        default=None,
        help="output folder (default: runs/tune-<controller>-<world>); a tune into a folder "
        "with the same settings resumes from its history.csv",
    )
    p.set_defaults(func=_cmd_tune)
    p = sub.add_parser("identify", help="fit the prediction model's parameters to logged runs (a model file)")
    p.add_argument("run_dir", nargs="*", help="run folders to fit (any world's, in the run-folder format)")
    p.add_argument("--out", required=True, help="the model file to write (TOML; its figure beside it, .png)")
    p.add_argument(
        "--params",
        action="append",
        metavar="NAMES",
        help="parameters or groups to fit, comma-separated (default: ground, b1, arm_friction, base_mass, "
        "base_inertia, arm_mass, payload_mass; see docs/identification.md)",
    )
    p.add_argument(
        "--holdout", action="append", metavar="RUN_DIR", help="held-out run folders (default: each log's last 25 %%)"
    )
    p.add_argument(
        "--steps", type=int, default=20, help="rollout length of the fit [control periods] (default 20 = 1 s)"
    )
    p.add_argument("--stride", type=int, default=5, help="periods between rollout starts (default 5)")
    p.add_argument("--excite", action="store_true", help="first log an excitation run (and a held-out one) and fit it")
    p.add_argument("--excite-duration", type=float, default=60.0, help="excitation run length [s] (held out: half)")
    p.add_argument("--scenario", default="circle-disturbance", help="the world of --excite (its disturbances off)")
    p.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="with --excite: override, e.g. plant.engine=mujoco"
    )
    p.add_argument("--arm", default=None, metavar="NAME|PATH", help="the arm the logs were made with")
    p.set_defaults(func=_cmd_identify)
    p = sub.add_parser("arms", help="the arms of example-robot-data's registry that mount on the base (DoF, tool link)")
    p.add_argument("--all", action="store_true", help="also the registry's robots that are not fixed-base serial arms")
    p.set_defaults(func=_cmd_arms)
    p = sub.add_parser("cache", help="the generated-code cache: size and entries, or clear it")
    p.add_argument("action", choices=["info", "clear"])
    p.set_defaults(func=_cmd_cache)
    p = sub.add_parser("demo", help="a short circle-disturbance comparison with figures (the Quick start job)")
    p.add_argument("--duration", type=float, default=30.0)
    p.add_argument("--out", default=None)
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ssmm-pin``."""
    args = build_parser().parse_args(argv)
    args.stop = _stop_at_the_next_step() if args.command in ("run", "compare", "demo") else None
    try:
        return int(args.func(args) or 0)
    except SimulationError as exc:
        print(f"ssmm-pin: run failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    except CompilerInterrupted as exc:
        print(f"ssmm-pin: interrupted: {exc}", file=sys.stderr)
        return 128 + exc.signal
    except SsmmError as exc:
        print(f"ssmm-pin: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        why = str(exc) or "the servers are stopped; an unfinished run leaves no folder"
        print(f"ssmm-pin: interrupted: {why}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
