"""The commands that run closed loops in this process: ``run`` (one controller), ``compare``
(the four) and ``demo`` (the Quick start's comparison)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from ssmm_pin.cli.common import (
    ARM_HELP,
    CONTROLLER_HELP,
    GAINS_HELP,
    add_out,
    failed_runs,
    out_folder,
    scenario_of,
)
from ssmm_pin.cli.views import html_for, live_view

if TYPE_CHECKING:
    from ssmm_pin.model.robot import Robot
    from ssmm_pin.scenarios.scenario import Scenario


def _checked(scen: Scenario, robot: Robot, out: Path) -> int:
    """``--check``: say what was checked, run nothing."""
    print(
        f"inputs checked: {scen.source}, the robot ({robot.nq} coordinates, {robot.nu} inputs), "
        f"the output folder {out}; nothing was run"
    )
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from ssmm_pin import load_robot
    from ssmm_pin.closed_loop.checks import check_inputs
    from ssmm_pin.closed_loop.controllers import check_controllers, controller_name
    from ssmm_pin.studies.compare import run_one

    controller_name(args.controller)  # resolved first: the scenario may hold its table
    scen = scenario_of(args)
    (name,) = check_controllers(scen, [args.controller])
    out = out_folder(args, f"{scen.name}-{name}", "run")
    robot = load_robot(arm=args.arm)
    check_inputs(scen, robot, [args.controller])
    if args.check:
        return _checked(scen, robot, out)
    with live_view(args, scen, robot, [name], out.parent / f"{out.name}-meshcat.log") as live:
        observer = live.observer(name) if live else None
        res = run_one(scen, args.controller, robot, out, observer=observer, stop=args.stop)
    html_for(args, [out])
    print(json.dumps(res.metrics, indent=2))
    print(f"run folder: {out}")
    return failed_runs({name: res})


def cmd_compare(args: argparse.Namespace) -> int:
    from ssmm_pin import load_robot
    from ssmm_pin.closed_loop.checks import check_inputs
    from ssmm_pin.closed_loop.controllers import check_controllers, controller_name
    from ssmm_pin.control import CONTROLLERS
    from ssmm_pin.studies.compare import compare

    controllers = args.controller or list(CONTROLLERS)
    for spec in controllers:  # resolved first: the scenario may hold their tables
        controller_name(spec)
    scen = scenario_of(args)
    names = check_controllers(scen, controllers)
    out = out_folder(args, f"{scen.name}-compare", "comparison")
    robot = load_robot(arm=args.arm)
    check_inputs(scen, robot, controllers)
    if args.check:
        return _checked(scen, robot, out)
    with live_view(args, scen, robot, names, out.parent / f"{out.name}-meshcat.log") as live:
        results = compare(scen, robot, out, controllers=controllers, live=live, stop=args.stop)
    html_for(args, [out / name for name in results], together=out / "animation.html")
    print((out / "report.md").read_text())
    print(f"comparison folder: {out}")
    return failed_runs(results)


def cmd_demo(args: argparse.Namespace) -> int:
    from ssmm_pin import load_robot
    from ssmm_pin.closed_loop import Result
    from ssmm_pin.closed_loop.checks import check_inputs
    from ssmm_pin.control import CONTROLLERS
    from ssmm_pin.scenarios import load_scenario
    from ssmm_pin.scenarios.gains import tuned_model, world_gains
    from ssmm_pin.studies.compare import compare
    from ssmm_pin.viz.meshcat import write_html

    scen = load_scenario("circle-disturbance")
    # the MPCs as their shipped weights were tuned: predicting with the model file of the tune
    model = None if args.nominal else tuned_model(world_gains(scen.plant.engine))
    if model is not None:
        scen = load_scenario("circle-disturbance", overrides=[f"model.file={model}"])
    scen = scen.with_duration(args.duration)
    out = out_folder(args, "demo", "comparison")
    predicts = f"the identified model {model}" if model is not None else "the nominal model"
    print(
        f"demo: PID, NMPC, R-NMPC and the offset-free NMPC on {scen.name}, {scen.duration:.0f} s, the MPCs predicting "
        f"with {predicts} (first run compiles the NMPC, ~1 min)"
    )
    robot = load_robot()
    check_inputs(scen, robot, CONTROLLERS)
    results = compare(scen, robot, out, stop=args.stop)
    path = write_html(
        {name: Result.load(out / name) for name in results}, robot, out / "animation.html", terrain=scen.terrain
    )
    print((out / "report.md").read_text())
    print(f"figures: {out / 'tracking.png'}, {out / 'indices.png'}; 3D: {path} (the four controllers)")
    return 0


def _add_view_options(p: argparse.ArgumentParser) -> None:
    """``--view``, ``--view-rate`` and ``--exit-after`` of ``run`` and ``compare``."""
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


def register_run_and_compare(sub: argparse._SubParsersAction) -> None:
    """``ssmm-pin run`` and ``ssmm-pin compare``."""
    for name, func, hlp in (
        ("run", cmd_run, "one controller on a scenario"),
        ("compare", cmd_compare, "PID, NMPC, R-NMPC and the offset-free NMPC on a scenario"),
    ):
        p = sub.add_parser(name, help=hlp)
        p.add_argument("scenario", help="a shipped scenario name (see `ssmm-pin scenarios`) or a TOML path")
        if name == "run":
            p.add_argument("--controller", default="rnmpc", metavar="NAME", help=f"{CONTROLLER_HELP} (default: rnmpc)")
        else:
            p.add_argument(
                "--controller",
                action="append",
                metavar="NAME",
                help=f"{CONTROLLER_HELP}; repeatable (default: pid, nmpc, rnmpc, ofnmpc)",
            )
        p.add_argument("--duration", type=float, default=None, help="run length [s] (default: the scenario's)")
        add_out(p, "output folder (default: runs/<scenario>-...)")
        p.add_argument(
            "--check",
            action="store_true",
            help="check the inputs (scenario, arm, model file, problem size, output folder) and stop: run nothing",
        )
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
        _add_view_options(p)
        p.add_argument(
            "--arm",
            default=None,
            metavar="NAME|PATH",
            help=ARM_HELP,
        )
        p.set_defaults(func=func)


def register_demo(sub: argparse._SubParsersAction) -> None:
    """``ssmm-pin demo``."""
    p = sub.add_parser("demo", help="a short circle-disturbance comparison with figures (the Quick start job)")
    p.add_argument("--duration", type=float, default=30.0)
    p.add_argument(
        "--nominal",
        action="store_true",
        help="the MPCs predict with the nominal model (default: the identified model their shipped weights were tuned with)",
    )
    add_out(p, "output folder (default: runs/demo)")
    p.set_defaults(func=cmd_demo)
