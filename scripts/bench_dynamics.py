"""Microseconds per call: numeric Pinocchio (from Python), CasADi functions (from Python), and the
same functions code-generated to C and compiled, as ratios in one run.

    python scripts/bench_dynamics.py [--repeat 2000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from ssmm_pin import load_robot
from ssmm_pin.dynamics.codegen import compiled
from ssmm_pin.dynamics.symbolic import SymbolicDynamics
from ssmm_pin.files import provenance, write_results


def ca_rename(f, name):
    import casadi as ca

    x = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    out = f(*x)
    return ca.Function(name, x, out if isinstance(out, (list, tuple)) else [out])


def per_call_us(fn, n: int) -> float:
    fn()
    best = np.inf
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t) / n)
    return best * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=2000)
    ap.add_argument("--results", metavar="PATH", help="also write the results file (docs/results/bench-dynamics.json)")
    args = ap.parse_args(argv)
    started = provenance(
        None if argv is None else [__file__, *argv]
    )  # what a results file records: how the measurement began
    table = []
    robot = load_robot()
    sym = SymbolicDynamics.for_robot(robot)
    model, data = robot.model, robot.data
    rng = np.random.default_rng(0)
    q = robot.random_configuration(rng)
    v, tau = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
    gen = compiled([sym.aba, sym.rnea, sym.crba], f"bench_{robot.content_hash}")
    batch = 1000  # evaluations inside one call: the per-evaluation cost without Python's call overhead
    mapped = {f.name(): f.map(batch) for f in (sym.aba, sym.rnea, sym.crba)}
    mapped_c = compiled(
        [ca_rename(f.map(batch), f"{f.name()}_map") for f in (sym.aba, sym.rnea, sym.crba)],
        f"benchmap_{robot.content_hash}",
    )
    Q, V, T = np.tile(q, (batch, 1)).T, np.tile(v, (batch, 1)).T, np.tile(tau, (batch, 1)).T
    rows = [
        ("ABA", lambda: pin.aba(model, data, q, v, tau), lambda: sym.aba(q, v, tau), lambda: gen["aba"](q, v, tau)),
        ("RNEA", lambda: pin.rnea(model, data, q, v, tau), lambda: sym.rnea(q, v, tau), lambda: gen["rnea"](q, v, tau)),
        ("CRBA", lambda: pin.crba(model, data, q), lambda: sym.crba(q), lambda: gen["crba"](q)),
    ]
    args_of = {"aba": (Q, V, T), "rnea": (Q, V, T), "crba": (Q,)}
    print(
        f"{'algorithm':8s} {'pinocchio':>10s} {'casadi VM':>10s} {'casadi C':>9s} | {'VM batched':>10s} {'C batched':>9s} | {'C batched / pinocchio':>21s}"
    )
    for name, f_pin, f_sym, f_gen in rows:
        a, b, c = (per_call_us(f, args.repeat) for f in (f_pin, f_sym, f_gen))
        key = name.lower()
        d = per_call_us(lambda: mapped[key](*args_of[key]), 20) / batch  # noqa: B023 (called at once)
        e = per_call_us(lambda: mapped_c[f"{key}_map"](*args_of[key]), 20) / batch  # noqa: B023 (called at once)
        print(f"{name:8s} {a:10.2f} {b:10.2f} {c:9.2f} | {d:10.2f} {e:9.2f} | {e / a:21.2f}")
        table.append(
            {"algorithm": name, "pinocchio": a, "casadi_vm": b, "casadi_c": c, "vm_batched": d, "c_batched": e}
        )
    print("microseconds per evaluation; the first three columns are single calls from Python (a")
    print("casadi.Function call from Python costs ~20-50 us by itself), 'batched' runs 1000 evaluations")
    print("in one call (casadi map), which is how the plant and the NMPC use them.")
    if args.results:
        unit = "us per evaluation; batched: per evaluation of one call of 1000"
        write_results(args.results, {"unit": unit, "batch": batch, "repeat": args.repeat, "rows": table}, started)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
