"""The commands of many runs: ``sweep`` (robustness over scenario parameters), ``tune`` (the free
gains on training conditions) and ``identify`` (the prediction model fitted to logs)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from ssmm_pin.cli.common import ARM_HELP, GAINS_HELP, gains_and_sets
from ssmm_pin.errors import ScenarioError


def cmd_sweep(args: argparse.Namespace) -> int:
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
        overrides=gains_and_sets(args),
        arm=args.arm,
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


def cmd_tune(args: argparse.Namespace) -> int:
    from ssmm_pin.experiments.tuning import TrainingSet, neighbours_markdown, tune, write_tune_folder

    training = TrainingSet(
        scenarios=tuple(args.scenario),
        n=args.conditions,
        duration=args.duration,
        overrides=gains_and_sets(args),
        arm=args.arm,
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


def _excitation_logs(args: argparse.Namespace, robot, out: Path) -> tuple[Path, Path]:
    """``--excite``: log an excitation run to fit and a held-out one of half its length."""
    from ssmm_pin.experiments import load_scenario
    from ssmm_pin.experiments.excitation import ExcitationParams, excite

    scen = load_scenario(args.scenario, args.set or [])
    base = out.parent / f"{out.stem}-excitation"
    fit_params = ExcitationParams(duration=args.excite_duration, seed=0)
    held_params = ExcitationParams(duration=args.excite_duration / 2, seed=1)
    print(
        f"excitation in the {scen.plant.engine} world: {fit_params.duration:g} s to fit, {held_params.duration:g} s held out"
    )
    excite(scen, robot, base / "fit", fit_params)
    excite(scen, robot, base / "holdout", held_params)
    print(f"excitation runs: {base / 'fit'}, {base / 'holdout'}")
    return base / "fit", base / "holdout"


def cmd_identify(args: argparse.Namespace) -> int:
    from ssmm_pin import load_robot
    from ssmm_pin.experiments.identify import identify, summary_markdown

    robot = load_robot(arm=args.arm)
    out = Path(args.out)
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
    from ssmm_pin.control import CONTROLLERS

    p = sub.add_parser("sweep", help="many runs over scenario parameters (local process pool, or Dask)")
    p.add_argument("scenario", help="a shipped scenario name or a TOML path")
    p.add_argument("--controller", action="append", choices=CONTROLLERS, help="repeatable (default: all three)")
    p.add_argument("--vary", action="append", metavar="KEY=LO:HI:N", help="a swept parameter (repeatable; grid of all)")
    p.add_argument("--samples", type=int, default=None, help="random draws in the --vary ranges instead of the grid")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=None, help="run length [s] (default: the scenario's)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="fixed override of every run")
    p.add_argument("--gains", action="append", metavar="FILE", help=GAINS_HELP)
    _add_workers(p, None, "ADDRESS", "an existing Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--arm", default=None, metavar="NAME|PATH", help=f"{ARM_HELP} (every run)")
    p.add_argument("--out", default=None)
    p.set_defaults(func=cmd_sweep)


def register_tune(sub) -> None:
    """``ssmm-pin tune``."""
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
    _add_workers(p, "processes running the evaluations' runs", "ADDR", "a Dask scheduler's address (tcp://host:8786)")
    p.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="override of every run, e.g. plant.engine=mujoco"
    )
    p.add_argument(
        "--gains", action="append", metavar="FILE", help="start from these gains (default: the world's shipped ones)"
    )
    p.add_argument("--arm", default=None, metavar="NAME|PATH", help=f"{ARM_HELP} (every run)")
    p.add_argument(
        "--out",
        default=None,
        help="output folder (default: runs/tune-<controller>-<world>); a tune into a folder "
        "with the same settings resumes from its history.csv",
    )
    p.set_defaults(func=cmd_tune)


def register_identify(sub) -> None:
    """``ssmm-pin identify``."""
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
    p.set_defaults(func=cmd_identify)
