"""The ``ssmm-pin`` command line."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ssmm_pin.errors import SsmmError


def _cmd_info(args: argparse.Namespace) -> int:
    from ssmm_pin import load_robot
    from ssmm_pin.dynamics import backend_name

    robot = load_robot(args.urdf)
    q0 = robot.configuration()
    print(robot)
    print(f"urdf: {robot.urdf_path}")
    print(f"joints (name: idx_q, idx_v):")
    for name in robot.base_joint_names + robot.arm_joint_names:
        j = robot.joint(name)
        print(f"  {name}: q[{j.idx_q}:{j.idx_q + j.nq}] v[{j.idx_v}]")
    print(f"inputs u: {list(robot.input_names)}, |u| <= {robot.input_limits.tolist()}")
    print(f"damping (b): {robot.damping.tolist()}")
    print(f"armature: {np.asarray(robot.model.armature).tolist()}")
    print(f"symbolic backend: {backend_name()}")
    sym = robot.symbolic()
    print(f"symbolic functions cached in: {sym.cache_dir}")
    with np.printoptions(precision=4, suppress=True, linewidth=120):
        print(f"q0 = {q0}")
        print(f"M(q0) =\n{robot.mass_matrix(q0)}")
        print(f"G(q0) = {robot.gravity(q0)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ssmm-pin``."""
    parser = argparse.ArgumentParser(prog="ssmm-pin", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("info", help="print the model, the symbolic backend, M(q0) and G(q0)")
    p.add_argument("--urdf", default=None, help="an SSMM URDF (default: the paper's robot)")
    p.set_defaults(func=_cmd_info)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ssmm-pin``."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except SsmmError as exc:
        print(f"ssmm-pin: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
