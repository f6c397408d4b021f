"""Speed-up of a sweep with 2 workers against 1 (local process pool, and Dask LocalCluster), in one
run: 8 NMPC runs of 10 s on the circle with disturbances.

    python scripts/bench_sweep.py [--runs 8] [--duration 10]
    python scripts/bench_sweep.py --mismatch [--runs 4] [--duration 10]

``--mismatch`` measures the cost of model mismatch in a sweep instead: a sweep of random model
mismatch (``mismatch.base_mass``, ``mismatch.arm_mass``: every run a new mismatched model) against
the same sweep over a key that is not a model parameter (``disturbance.angular_amplitude``), same
scenario, runs and workers, on a cache warmed with the scenario's own models. The criterion is a
ratio of at most 1.3: a mismatched model is the nominal structure's generated code with other parameter
values, so no run generates or compiles code.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from ssmm_pin.files import provenance, write_results
from ssmm_pin.studies.sweep import SweepSpec, sweep


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--mismatch", action="store_true", help="mismatch sweep against a sweep without mismatch keys")
    ap.add_argument(
        "--results",
        metavar="PATH",
        help="also write the results file (command, date, machine, commit and the figures, as JSON)",
    )
    args = ap.parse_args(argv)
    started = provenance(None if argv is None else [__file__, *argv])  # what a results file records
    if args.mismatch:
        times = mismatch_ratio(args.runs, args.duration)
    else:
        times = speed_up(args.runs, args.duration)
    if args.results:
        data = {"runs": args.runs, "duration": args.duration, "mismatch": args.mismatch}
        write_results(args.results, {**data, "wall_s": times}, started)
    return 0


def speed_up(runs: int, duration: float) -> dict[str, float]:
    """Wall times [s] of the same sweep on 1 and 2 workers, local pool and Dask."""
    spec = SweepSpec(
        scenario="circle-disturbance",
        controllers=("nmpc",),
        vary={"disturbance.angular_amplitude": (0.0, 0.3, runs)},
        duration=duration,
    )
    sweep(
        SweepSpec(spec.scenario, spec.controllers, {"terrain.mu": (0.7, 0.7, 1)}, duration=1.0),
        tempfile.mkdtemp(),
        progress=False,
    )  # warm the code-generation cache
    times = {}
    for label, kw in (
        ("local, 1 worker", {"workers": 1}),
        ("local, 2 workers", {"workers": 2}),
        ("dask, 1 worker", {"workers": 1, "dask_local": True}),
        ("dask, 2 workers", {"workers": 2, "dask_local": True}),
    ):
        start = time.perf_counter()
        rows = sweep(spec, tempfile.mkdtemp(), progress=False, **kw)
        times[label] = time.perf_counter() - start
        print(f"{label:17s}: {times[label]:6.1f} s for {len(rows)} runs", flush=True)
    print(
        f"speed-up with 2 workers: local {times['local, 1 worker'] / times['local, 2 workers']:.2f}x, "
        f"dask {times['dask, 1 worker'] / times['dask, 2 workers']:.2f}x"
    )
    return times


def mismatch_ratio(runs: int, duration: float) -> dict[str, float]:
    """Wall times [s] of a random-mismatch sweep and of a sweep without mismatch keys."""
    common = {"scenario": "lemniscate-mismatch", "controllers": ("nmpc",), "samples": runs, "duration": duration}
    sweep(SweepSpec(**{**common, "samples": 1}, vary={"terrain.mu": (0.7, 0.7, 1)}), tempfile.mkdtemp(), progress=False)
    times = {}
    for label, vary in (
        ("without mismatch keys", {"disturbance.angular_amplitude": (0.0, 0.5, 2)}),
        ("random mismatch", {"mismatch.base_mass": (0.0, 0.6, 2), "mismatch.arm_mass": (0.0, 0.3, 2)}),
    ):
        start = time.perf_counter()
        rows = sweep(
            SweepSpec(**common, vary=vary, seed=int(time.time())), tempfile.mkdtemp(), workers=1, progress=False
        )
        times[label] = time.perf_counter() - start
        ok = sum(r["status"] == "ok" for r in rows)
        print(f"{label:22s}: {times[label]:6.1f} s for {len(rows)} runs ({ok} ok)", flush=True)
    print(f"ratio (criterion <= 1.3): {times['random mismatch'] / times['without mismatch keys']:.2f}")
    return times


if __name__ == "__main__":
    raise SystemExit(main())
