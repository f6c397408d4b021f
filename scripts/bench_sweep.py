"""Speed-up of a sweep with 2 workers against 1 (local process pool, and Dask LocalCluster), in one
run: 8 NMPC runs of 10 s on the circle with disturbances.

    python scripts/bench_sweep.py [--runs 8] [--duration 10]
"""

from __future__ import annotations

import argparse
import tempfile
import time

from ssmm_pin.experiments.sweep import SweepSpec, sweep


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--duration", type=float, default=10.0)
    args = ap.parse_args(argv)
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


if __name__ == "__main__":
    raise SystemExit(main())
