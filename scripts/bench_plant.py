"""Wall time per simulated second of the worlds alone, as a ratio to real time, in one run: our
plant (1 ms RK4 steps) compiled to C and on CasADi's virtual machine, and the MuJoCo world at its
own time step (1 ms, the default) and at 2 ms, on flat and rough ground; with the paper's slip
disturbance on and a constant input.

    python scripts/bench_plant.py [--seconds 20] [--repeats 3]

Each line is the best of ``--repeats`` (the machine is shared); the ratio column is against our
compiled plant in the same run.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from ssmm_pin import load_robot
from ssmm_pin.files import provenance, write_results
from ssmm_pin.plant import Plant, SpeedDisturbance, Terrain, WorldSetup
from ssmm_pin.plant.mujoco import MujocoParams, MujocoPlant


def simulate(plant, robot, seconds: float) -> float:
    q0 = robot.configuration(arm=[0.1, 0.5, -0.3])
    plant.reset(q0)
    u = np.zeros(robot.nu)
    u[:2] = (15.0, 3.0)  # a slow turning drive (stays on the rough terrain's 160 m square)
    u[2:] = robot.gravity(q0)[robot.arm_idx_v]
    n = int(round(seconds / plant.control_period))
    t = time.perf_counter()
    for _ in range(n):
        plant.advance(u)
    return time.perf_counter() - t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--results", metavar="PATH", help="also write the results file (docs/results/bench-plant.json)")
    args = ap.parse_args(argv)
    started = provenance(
        None if argv is None else [__file__, *argv]
    )  # what a results file records: how the measurement began
    table = []
    robot = load_robot()
    dist = SpeedDisturbance()
    rough = Terrain(rough_amplitude=0.005, rough_wavelength=2.0)
    flat = WorldSetup(disturbance=dist, duration=args.seconds)
    worlds = {
        "ours, compiled C (1 ms RK4)": lambda: Plant(robot, flat),
        "ours, CasADi VM (1 ms RK4)": lambda: Plant(robot, flat, codegen=False),
        "MuJoCo, 1 ms (default)": lambda: MujocoPlant(robot, flat),
        "MuJoCo, 2 ms": lambda: MujocoPlant(robot, flat, params=MujocoParams(timestep=0.002)),
        "MuJoCo, 1 ms, rough 5 mm RMS": lambda: MujocoPlant(robot, dataclasses.replace(flat, terrain=rough)),
    }
    baseline = None
    print(f"{'world':32s} {'x real time':>12s} {'ms / sim. s':>12s} {'vs ours (C)':>12s}")
    for label, make in worlds.items():
        plant = make()
        wall = min(simulate(plant, robot, args.seconds) for _ in range(args.repeats))
        baseline = wall if baseline is None else baseline
        print(
            f"{label:32s} {args.seconds / wall:12.1f} {wall / args.seconds * 1e3:12.2f} {baseline / wall:11.2f}x",
            flush=True,
        )
        table.append(
            {
                "world": label,
                "realtime_factor": args.seconds / wall,
                "ms_per_simulated_s": wall / args.seconds * 1e3,
                "vs_ours_compiled": baseline / wall,
            }
        )
    if args.results:
        write_results(args.results, {"seconds": args.seconds, "repeats": args.repeats, "rows": table}, started)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
