"""Wall time per simulated second of the plant alone (1 ms RK4 steps), as a ratio to real time:
compiled C (default) against CasADi's virtual machine, in one run.

    python scripts/bench_plant.py [--seconds 20]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ssmm_pin import load_robot
from ssmm_pin.plant import Plant, SpeedDisturbance


def simulate(plant, robot, seconds: float) -> float:
    q0 = robot.configuration(arm=[0.1, 0.5, -0.3])
    plant.reset(q0)
    u = np.zeros(robot.nu)
    u[:2] = (5.0, 10.0)
    u[2:] = robot.gravity(q0)[robot.arm_idx_v]
    n = int(round(seconds / plant.control_period))
    t = time.perf_counter()
    for _ in range(n):
        plant.advance(u)
    return time.perf_counter() - t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args(argv)
    robot = load_robot()
    dist = SpeedDisturbance()
    for label, codegen in (("compiled C", True), ("CasADi VM", False)):
        plant = Plant(robot, disturbance=dist, duration=args.seconds, codegen=codegen)
        wall = simulate(plant, robot, args.seconds)
        print(
            f"{label:11s}: {args.seconds:.0f} s simulated in {wall:.3f} s wall -> {args.seconds / wall:7.1f}x real time "
            f"({wall / args.seconds * 1e3:.2f} ms per simulated second, {wall / (args.seconds / plant.dt) * 1e6:.2f} us per 1 ms step)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
