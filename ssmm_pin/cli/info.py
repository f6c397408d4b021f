"""The commands that say what is installed: ``info`` (the model and the symbolic backend),
``scenarios``, ``arms`` (the mountable arms) and ``cache`` (the generated code)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from pathlib import Path


def cmd_info(args: argparse.Namespace) -> int:
    from ssmm_pin import load_robot
    from ssmm_pin.dynamics import SymbolicDynamics, backend_name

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
    from ssmm_pin.scenarios.gains import available_models
    from ssmm_pin.scenarios.scenario import ENGINES, available_gains, read_gains, world_gains

    for engine in ENGINES:
        name = world_gains(engine)
        tuned = [f"{m}{_tuned_with(available_gains()[name], m)}" for m in sorted(read_gains(name).get("weights", {}))]
        weights = (
            f"tuned weights of {', '.join(tuned)} (--gains paper: Table 2's)"
            if tuned
            else "no MPC weights: the MPCs run on Table 2's"
        )
        print(
            f"gains on the {engine} world (unless --gains or the scenario says otherwise): {name} "
            f"({available_gains()[name]}; {weights})"
        )
    models = ", ".join(f"{n} ({p})" for n, p in available_models().items())
    print(f"identified models (--set model.file=NAME): {models}")
    print_controllers()
    sym = SymbolicDynamics.for_robot(robot)
    print(f"symbolic functions cached in: {sym.cache_dir}")
    with np.printoptions(precision=4, suppress=True, linewidth=120):
        print(f"q0 = {q0}")
        print(f"M(q0) =\n{robot.mass_matrix(q0)}")
        print(f"G(q0) = {robot.gravity(q0)}")
    return 0


def _tuned_with(path: Path, mpc: str) -> str:
    """`` with model.file=...`` when the tune record of ``mpc``'s weights in the gains file at
    ``path`` predicted with a model file, else empty."""
    from ssmm_pin.files import read_toml
    from ssmm_pin.scenarios.gains import tune_model_file

    file = tune_model_file(read_toml(path, str(path), "a gains file").get(f"tune_{mpc}", {}))
    return "" if file is None else f" (tuned with model.file={file})"


def print_controllers() -> None:
    """The controllers ``--controller`` takes: the shipped ones and those installed packages
    register (entry point group ``ssmm_pin.controllers``), with their factories and knobs."""
    from ssmm_pin.control.registry import ENTRY_POINT_GROUP, SHIPPED, installed_controllers, resolve
    from ssmm_pin.errors import ControllerError

    print(f"controllers (--controller NAME): shipped {', '.join(SHIPPED)}")
    installed = installed_controllers()
    for name, value in installed.items():
        try:
            entry = resolve(name)
            params = entry.params_class.__name__ if entry.params_class else "no parameters"
            knobs = f", tunable: {', '.join(k.name for k in entry.knobs)}" if entry.knobs else ""
            print(f"  {name}: {value} ({params}, table [{entry.name}]{knobs})")
        except ControllerError as exc:
            print(f"  {name}: {value} (does not load: {exc})")
    if not installed:
        print(f"  none installed (a package registers one under the entry point group {ENTRY_POINT_GROUP})")
    print("  or your own as module:factory (factory(robot, period[, params]) -> Controller)")


def cmd_scenarios(args: argparse.Namespace) -> int:
    from ssmm_pin.scenarios import available_scenarios, load_scenario

    for name in available_scenarios():
        s = load_scenario(name)
        print(f"{name:24s} {s.duration:6.0f} s  {s.description}")
    return 0


def cmd_arms(args: argparse.Namespace) -> int:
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


def cmd_cache(args: argparse.Namespace) -> int:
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


def register_info(sub: argparse._SubParsersAction) -> None:
    """``ssmm-pin info`` and ``ssmm-pin scenarios``."""
    p = sub.add_parser("info", help="print the model, the symbolic backend, M(q0) and G(q0)")
    p.add_argument("--urdf", default=None, help="an SSMM URDF (default: the paper's robot)")
    p.set_defaults(func=cmd_info)
    p = sub.add_parser("scenarios", help="list the shipped scenarios")
    p.set_defaults(func=cmd_scenarios)


def register_arms(sub: argparse._SubParsersAction) -> None:
    """``ssmm-pin arms``."""
    p = sub.add_parser("arms", help="the arms of example-robot-data's registry that mount on the base (DoF, tool link)")
    p.add_argument("--all", action="store_true", help="also the registry's robots that are not fixed-base serial arms")
    p.set_defaults(func=cmd_arms)


def register_cache(sub: argparse._SubParsersAction) -> None:
    """``ssmm-pin cache``."""
    p = sub.add_parser("cache", help="the generated-code cache: size and entries, or clear it")
    p.add_argument("action", choices=["info", "clear"])
    p.set_defaults(func=cmd_cache)
