"""Speed-up of a sweep with 2 workers against 1 (local process pool, and Dask LocalCluster), in one
run: 8 NMPC runs of 10 s on the circle with disturbances.

    python scripts/bench_sweep.py [--runs 8] [--duration 10]
    python scripts/bench_sweep.py --mismatch [--runs 4] [--duration 10]

``--mismatch`` measures the cost of model mismatch in a sweep instead: a sweep of random model
mismatch (``mismatch.base_mass``, ``mismatch.arm_mass``: every run a new mismatched model) against
the same sweep over a key that is not a model parameter (``disturbance.angular_amplitude``), same
scenario, runs and workers, on a cache warmed with the scenario's own models. The goal is a ratio
of at most 1.3: a mismatched model is the nominal structure's generated code with other parameter
values, so no run generates or compiles code.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from ssmm_pin.studies.sweep import SweepSpec, sweep


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--mismatch", action="store_true", help="mismatch sweep against a sweep without mismatch keys")
    args = ap.parse_args(argv)
    if args.mismatch:
        return mismatch_ratio(args.runs, args.duration)
    spec = SweepSpec(
        scenario="circle-disturbance",
        controllers=("nmpc",),
        vary={"disturbance.angular_amplitude": (0.0, 0.3, args.runs)},
        duration=args.duration,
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
    return 0


def mismatch_ratio(runs: int, duration: float) -> int:
    """Wall time of a random-mismatch sweep over that of a sweep without mismatch keys."""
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
    print(f"ratio (goal <= 1.3): {times['random mismatch'] / times['without mismatch keys']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
