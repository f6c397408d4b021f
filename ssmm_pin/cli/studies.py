"""The commands of many runs: ``sweep`` (robustness over scenario parameters), ``tune`` (the free
gains on training conditions) and ``identify`` (the prediction model fitted to logs)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from ssmm_pin.cli.common import ARM_HELP, CONTROLLER_HELP, GAINS_HELP, add_out, gains_and_sets, out_folder
from ssmm_pin.errors import ScenarioError
from ssmm_pin.files import refuse_foreign, remove_output


def _check_points(spec, robot) -> None:
    """Every point of the sweep loaded and checked (:func:`~ssmm_pin.closed_loop.checks.check_inputs`,
    but the arm square's reach: an unreachable one is a row of its own) before any run: a bad
    value fails the command, not its rows."""
    from ssmm_pin.closed_loop.checks import check_inputs
    from ssmm_pin.studies.sweep.points import point_scenario

    for point in spec.points():
        check_inputs(point_scenario(spec, point), robot, [point["controller"]], reference=False)


def cmd_sweep(args: argparse.Namespace) -> int:
    from ssmm_pin import load_robot
    from ssmm_pin.studies.sweep import SweepSpec, parse_vary, resumes, sweep

    if not args.vary:
        raise ScenarioError("sweep: give at least one --vary KEY=LO:HI:N")
    if args.workers < 1:
        raise ScenarioError(f"sweep: --workers needs >= 1 processes, got {args.workers}")
    controllers = tuple(args.controller or ["pid", "nmpc", "rnmpc"])
    _check_controllers(args, controllers)
    spec = SweepSpec(
        scenario=args.scenario,
        controllers=controllers,
        vary=dict(parse_vary(v) for v in args.vary),
        samples=args.samples,
        seed=args.seed,
        duration=args.duration,
        overrides=gains_and_sets(args),
        arm=args.arm,
    )
    out = out_folder(args, f"sweep-{Path(args.scenario).stem}", "sweep", resume=lambda f: resumes(f, spec))
    _check_points(spec, load_robot(arm=args.arm))
    if args.overwrite:
        remove_output(out)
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


def _check_controllers(args: argparse.Namespace, controllers) -> None:
    """Every controller resolved and its scenario table read, before any run starts."""
    from ssmm_pin.closed_loop.controllers import check_controllers, controller_name
    from ssmm_pin.scenarios import load_scenario

    for spec in controllers:
        controller_name(spec)
    check_controllers(load_scenario(args.scenario, gains_and_sets(args)), controllers)


def cmd_tune(args: argparse.Namespace) -> int:
    from ssmm_pin.closed_loop.checks import check_inputs
    from ssmm_pin.model import load_robot
    from ssmm_pin.studies.tuning import TrainingSet, neighbours_markdown, tune, write_tune_folder
    from ssmm_pin.studies.tuning.evaluator import resumes
    from ssmm_pin.studies.tuning.knobs import evaluated_by, section_of, tunable

    tunable(args.controller)  # a named error before any run; one from outside resolved
    training = TrainingSet(
        scenarios=tuple(args.scenario),
        n=args.conditions,
        duration=args.duration,
        overrides=gains_and_sets(args),
        arm=args.arm,
    )
    scenarios = training.load()
    world = scenarios[0].plant.engine
    out = out_folder(
        args,
        f"tune-{section_of(args.controller)}-{world}",
        "tune",
        resume=lambda f: resumes(f, args.controller, training, world),
    )
    robot = load_robot(arm=args.arm)
    for i, scen in enumerate(scenarios):
        check_inputs(scen, robot, [evaluated_by(args.controller)], reference=i == 0)
    if args.overwrite:
        remove_output(out)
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


def excitation_folder(out: Path) -> Path:
    """Where ``identify --excite --out OUT`` logs its excitation runs (``fit`` and ``holdout``)."""
    return out.parent / f"{out.stem}-excitation"


def _excitation_logs(args: argparse.Namespace, robot, out: Path) -> tuple[Path, Path]:
    """``--excite``: log an excitation run to fit and a held-out one of half its length."""
    from ssmm_pin.identification.excitation import ExcitationParams, excite
    from ssmm_pin.scenarios import load_scenario

    scen = load_scenario(args.scenario, args.set or [])
    base = excitation_folder(out)
    fit_params = ExcitationParams(duration=args.excite_duration, seed=0)
    held_params = ExcitationParams(duration=args.excite_duration / 2, seed=1)
    print(
        f"excitation in the {scen.plant.engine} world: {fit_params.duration:g} s to fit, {held_params.duration:g} s held out"
    )
    excite(scen, robot, base / "fit", fit_params)
    excite(scen, robot, base / "holdout", held_params)
    print(f"excitation runs: {base / 'fit'}, {base / 'holdout'}")
    return base / "fit", base / "holdout"


def _check_fit_options(args: argparse.Namespace) -> None:
    """``--steps``, ``--stride`` and (with ``--excite``) a held-out excitation run long enough for
    one rollout, checked before the excitation runs.

    Raises:
        ScenarioError: a count below 1, or an excitation too short to fit.
    """
    if args.steps < 1 or args.stride < 1:
        raise ScenarioError(f"identify: --steps and --stride need >= 1 period, got {args.steps} and {args.stride}")
    if args.excite:
        from ssmm_pin.scenarios import load_scenario

        period = load_scenario(args.scenario, args.set or []).with_duration(args.excite_duration).timing.control_period
        instants = int(round(args.excite_duration / 2 / period)) + 1
        if instants < args.steps + 1:
            shortest = 2 * args.steps * period
            raise ScenarioError(
                f"identify: --excite-duration {args.excite_duration:g} s: its held-out half logs {instants} control "
                f"instants, a rollout of --steps {args.steps} needs {args.steps + 1}: give at least {shortest:g} s"
            )


def cmd_identify(args: argparse.Namespace) -> int:
    from ssmm_pin import load_robot
    from ssmm_pin.files import output_file
    from ssmm_pin.identification import identify, summary_markdown
    from ssmm_pin.identification.model_file import is_model_file

    out = output_file(args.out, is_model_file, overwrite=args.overwrite, companions=(".png",))
    if args.excite:  # its run folders: a user's folder there is refused before the excitation runs
        for log in ("fit", "holdout"):
            refuse_foreign(excitation_folder(out) / log)
    _check_fit_options(args)
    robot = load_robot(arm=args.arm)
    folders, holdout = list(args.run_dir), list(args.holdout or [])
    if args.excite:
        fit_log, held_log = _excitation_logs(args, robot, out)
        folders.append(fit_log)
        holdout.append(held_log)
    if not folders:
        raise ScenarioError("identify: give run folders to fit, or --excite to log an excitation run first")
    result = identify(folders, robot, out, params=args.params, holdout=holdout, steps=args.steps, stride=args.stride)
    print(summary_markdown(result))
    print(f"model file: {out} (use with --set model.file={out}); figure: {out.with_suffix('.png')}")
    return 0


def _add_workers(p: argparse.ArgumentParser, workers_help: str | None, scheduler_metavar: str, scheduler_help: str):
    """``--workers``, ``--scheduler`` and ``--dask-local`` (the sweep's and the tuner's)."""
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help=workers_help)
    p.add_argument("--scheduler", default=None, metavar=scheduler_metavar, help=scheduler_help)
    p.add_argument("--dask-local", action="store_true", help="run on a Dask LocalCluster of --workers processes")


def register_sweep(sub) -> None:
    """``ssmm-pin sweep``."""
    p = sub.add_parser("sweep", help="many runs over scenario parameters (local process pool, or Dask)")
    p.add_argument("scenario", help="a shipped scenario name or a TOML path")
    p.add_argument(
        "--controller",
        action="append",
        metavar="NAME",
        help=f"{CONTROLLER_HELP}; repeatable (default: pid, nmpc, rnmpc)",
    )
    p.add_argument("--vary", action="append", metavar="KEY=LO:HI:N", help="a swept parameter (repeatable; grid of all)")
    p.add_argument("--samples", type=int, default=None, help="random draws in the --vary ranges instead of the grid")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=None, help="run length [s] (default: the scenario's)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="fixed override of every run")
    p.add_argument("--gains", action="append", metavar="FILE", help=GAINS_HELP)
    _add_workers(p, None, "ADDRESS", "an existing Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--arm", default=None, metavar="NAME|PATH", help=f"{ARM_HELP} (every run)")
    add_out(
        p,
        "output folder (default: runs/sweep-<scenario>); a sweep into its own folder with the same "
        "settings goes on from its results.csv",
    )
    p.set_defaults(func=cmd_sweep)


def register_tune(sub) -> None:
    """``ssmm-pin tune``."""
    p = sub.add_parser(
        "tune",
        help="tune a controller's free gains (an MPC's: its NMPC weights, with its observer's gains) on random "
        "disturbed and mismatched training conditions",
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
        required=True,
        metavar="NAME",
        help="pid; adrc (run in the R-NMPC) or offset_free (the observer of the offset-free NMPC, run in it); "
        "nmpc, rnmpc or ofnmpc: the MPC's NMPC weights, the R-NMPC's with the ADRC's gains, the offset-free "
        "NMPC's with its observer's; or a controller from outside whose parameters declare knobs (installed, "
        "or module:factory)",
    )
    p.add_argument(
        "--budget",
        type=int,
        default=None,
        help="evaluations (one run per training condition each; default 200, or 20 per knob)",
    )
    p.add_argument(
        "--conditions", type=int, default=12, help="training conditions (seeds 0, 1, ... of the training split)"
    )
    p.add_argument("--duration", type=float, default=60.0, help="length of each training run [s]")
    p.add_argument("--seed", type=int, default=0, help="seed of the Sobol start points")
    p.add_argument("--n-init", type=int, default=8, help="Sobol start points per channel group")
    _add_workers(p, "processes running the evaluations' runs", "ADDR", "a Dask scheduler's address (tcp://host:8786)")
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override of every run, e.g. plant.engine=mujoco, model.file=model.toml (an identified model)",
    )
    p.add_argument(
        "--gains", action="append", metavar="FILE", help="start from these gains (default: the world's shipped ones)"
    )
    p.add_argument("--arm", default=None, metavar="NAME|PATH", help=f"{ARM_HELP} (every run)")
    add_out(
        p,
        "output folder (default: runs/tune-<controller>-<world>); a tune into its own folder "
        "with the same settings resumes from its history.csv",
    )
    p.set_defaults(func=cmd_tune)


def register_identify(sub) -> None:
    """``ssmm-pin identify``."""
    p = sub.add_parser("identify", help="fit the prediction model's parameters to logged runs (a model file)")
    p.add_argument("run_dir", nargs="*", help="run folders to fit (any world's, in the run-folder format)")
    p.add_argument("--out", required=True, help="the model file to write (TOML; its figure beside it, .png)")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an earlier model file of ssmm-pin identify at --out (without it: the next free "
        "NAME.1.toml, ...); a user's file is never touched",
    )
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
    p.set_defaults(func=cmd_identify)
