"""Fingerprint of the closed loop: short runs of every controller on both worlds, for a refactoring.

A restructuring of the package must not change what it computes. This script runs, for each
controller (PID, NMPC, R-NMPC, offset-free NMPC) and each world (our plant, MuJoCo), two short
closed loops (the disturbed circle and the mismatched square), with the nominal model and with
the world's identified one (``model.file``), and writes every time series and
every numeric metric into one ``.npz``. Each controller is built as a run builds it, from its
scenario: the world's shipped gains and the scenario's prediction model. Run it before and after a change, then compare:

    python scripts/fingerprint.py --out /tmp/before.npz
    python scripts/fingerprint.py --out /tmp/after.npz
    python scripts/fingerprint.py --compare /tmp/before.npz /tmp/after.npz   # exit 1 if they differ

The comparison is to ``--tol`` (absolute and relative, default 1e-9). Step times and other
wall-clock figures are left out: they are not behaviour.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

CONTROLLERS = ("pid", "nmpc", "rnmpc", "ofnmpc")
WORLDS = ("pinocchio", "mujoco")
SCENARIOS = ("circle-disturbance", "square-mismatch")
#: The controllers' prediction model: the nominal one, or the world's shipped identified model.
MODELS = ("nominal", "identified")
#: Series and metrics that measure time, not behaviour.
TIMING = ("solve_time", "step_time", "time_ms", "wall", "cpu", "_ms", "overrun", "realtime")


def _is_timing(name: str) -> bool:
    return any(t in name for t in TIMING)


def record(duration: float) -> dict[str, np.ndarray]:
    """Run every controller, world and scenario for ``duration`` s; their series and metrics."""
    from tqdm import tqdm

    from ssmm_pin import load_robot, load_scenario, run
    from ssmm_pin.closed_loop.controllers import scenario_controller

    robot = load_robot()
    out: dict[str, np.ndarray] = {}
    cases = [(w, m, s, c) for w in WORLDS for m in MODELS for s in SCENARIOS for c in CONTROLLERS]
    for world, model, name, controller_name in tqdm(cases, desc="fingerprint", unit="run"):
        overrides = [f"plant.engine={world}"] + ([f"model.file={world}"] if model == "identified" else [])
        scenario = load_scenario(name, overrides=overrides).with_duration(duration)
        controller = scenario_controller(scenario, controller_name, robot)  # its world's gains and model
        result = run(scenario, controller, robot, progress=False)
        key = f"{world}/{model}/{name}/{controller_name}"
        for series, values in result.series.items():
            if not _is_timing(series) and np.asarray(values).dtype.kind in "fiub":
                out[f"{key}/series/{series}"] = np.asarray(values)
        for metric, value in result.metrics.items():
            if not _is_timing(metric) and isinstance(value, (int, float)) and not isinstance(value, bool):
                out[f"{key}/metric/{metric}"] = np.asarray(float(value))
    return out


def compare(before: Path, after: Path, tol: float) -> int:
    """Print the differences of two fingerprints; 0 if equal to ``tol``, else 1."""
    a, b = np.load(before), np.load(after)
    differ = 0
    for key in sorted(set(a.files) | set(b.files)):
        if key not in a.files or key not in b.files:
            print(f"only in {'after' if key in b.files else 'before'}: {key}")
            differ += 1
            continue
        x, y = a[key], b[key]
        if x.shape != y.shape:
            print(f"{key}: shape {x.shape} != {y.shape}")
            differ += 1
        elif not np.allclose(x, y, rtol=tol, atol=tol, equal_nan=True):
            print(f"{key}: max |difference| {np.nanmax(np.abs(x - y)):.3g}")
            differ += 1
    print(f"{len(a.files)} entries before, {len(b.files)} after, {differ} differ (tol {tol:g})")
    return 1 if differ else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, help="write the fingerprint here (.npz)")
    parser.add_argument("--duration", type=float, default=5.0, help="length of each run [s]")
    parser.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE", "AFTER"))
    parser.add_argument("--tol", type=float, default=1e-9)
    args = parser.parse_args(argv)
    if args.compare:
        return compare(*args.compare, tol=args.tol)
    if args.out is None:
        parser.error("give --out FILE.npz or --compare BEFORE AFTER")
    if args.out.exists():
        parser.error(f"--out {args.out} exists; give a new path (nothing is overwritten)")
    data = record(args.duration)
    tmp = args.out.with_name(args.out.name + ".part.npz")
    np.savez_compressed(tmp, **data)  # type: ignore[arg-type]  # numpy's stub
    tmp.rename(args.out)
    print(f"{len(data)} entries written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
