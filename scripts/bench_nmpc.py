"""NMPC solver modes on a disturbed scenario, in one run: wall time per control step, tracking and
input variation, each against the OCP solved to convergence (mode ``sqp``) of the same run.

    python scripts/bench_nmpc.py [--scenario circle-disturbance] [--duration 30] [--repeats 3]
                                 [--modes rti,rti-nosoc,...] [--out runs/bench_nmpc]

Per mode: the median / p95 of the wall time of the whole control step (parameters, warm start,
solve) as the runner records it, C_zeta_b, the input-variation indices (mean |u_{k+1} - u_k| per
control step: tau_b [N m], F_b [N], the arm's worst joint [N m]), failures, and the ratios of
C_zeta_b and of each input variation to the converged mode's. The modes on the RTI's QP pool
their step times over ``--repeats`` identical closed-loop runs (the machine's noise is about the
size of the figures); the NLP solvers (``ipopt``, ``fatrop``, ``opti``: seconds per step, not in
the default set) run once. ``opti`` is the same OCP in a plain ``casadi.Opti`` + IPOPT, as a user
would write it. The table is also written to ``OUT/bench_nmpc.md``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import casadi as ca
import numpy as np

from ssmm_pin import load_robot
from ssmm_pin.closed_loop import run
from ssmm_pin.closed_loop.metrics import input_variation
from ssmm_pin.control import Command, Controller, NmpcController, NmpcParams, StepStats
from ssmm_pin.control.nmpc.params import QP_SOLVERS
from ssmm_pin.scenarios import available_scenarios, load_scenario
from ssmm_pin.studies.compare import controller_robot

#: Benchmark modes: NmpcParams overrides (and "opti", the plain baseline).
MODES = {
    "rti": {},
    "rti-nosoc": {"passivity_soc": 0},
    "rti-1it": {"rti_max_iter": 1},
    "rti-nostep": {"rti_step_tol": float("inf")},
    "rti-nopass": {"passivity": False},
    "rti-exact": {"sensitivities": "exact"},
    "rti-hpipm": {"qp_solver": "hpipm"},
    "rti-sparse": {"qp_solver": "proxqp"},
    "sqp": {"solver": "sqp"},
    "sqp-exact": {"solver": "sqp", "sensitivities": "exact"},
    "ipopt": {"solver": "ipopt"},
    "fatrop": {"solver": "fatrop"},
    "sqpmethod": {"solver": "sqpmethod"},
    "opti": None,
}
DEFAULT_MODES = ["rti", "rti-nostep", "rti-nosoc", "rti-1it", "rti-nopass", "rti-exact", "rti-hpipm", "sqp"]
#: The converged reference the ratios are taken against.
CONVERGED = "sqp"


class OptiBaseline(Controller):
    """The same OCP in casadi.Opti with IPOPT, warm-started by the shifted plan."""

    name = "opti-ipopt"

    def __init__(self, robot, ref_ctrl: NmpcController):
        super().__init__(robot)
        self.ref_ctrl = ref_ctrl
        ocp = ref_ctrl.ocp
        self.opti = ca.Opti()
        self.w = self.opti.variable(ocp.nw)
        self.p = self.opti.parameter(ocp.np_)
        self.opti.minimize(ocp.objective(self.w, self.p))
        self.opti.subject_to(self.opti.bounded(ocp.lbg, ocp.constraints(self.w, self.p), ocp.ubg))
        idx = np.flatnonzero(np.isfinite(ocp.lbx) | np.isfinite(ocp.ubx))
        self.opti.subject_to(self.opti.bounded(ocp.lbx[idx], self.w[idx.tolist()], ocp.ubx[idx]))
        self.opti.solver(
            "ipopt", {"print_time": False}, {"print_level": 0, "max_iter": ocp.params.max_iter, "sb": "yes"}
        )

    def reset(self):
        self.ref_ctrl.reset()

    def step(self, t, measurement, reference):
        start = time.perf_counter()
        ctrl = self.ref_ctrl
        x0 = ctrl.model.state(measurement.q, measurement.v)
        pvec, rows = ctrl.ocp.parameters(t, x0, reference)
        self.opti.set_value(self.p, pvec)
        self.opti.set_initial(self.w, ctrl.warm_start(x0, rows))
        try:
            sol = self.opti.solve()
            w, failed = sol.value(self.w), False
        except RuntimeError:
            w, failed = self.opti.debug.value(self.w), True
        elapsed = time.perf_counter() - start
        ctrl.set_plan(w)
        u = self.saturate(ctrl.ocp.first_input(ctrl.last_plan))
        return Command(u_n=u, u_c=np.zeros_like(u), u=u, stats=StepStats(solve_time=elapsed, failed=failed))


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="circle-disturbance", help="a shipped scenario (default: circle-disturbance)")
    ap.add_argument("--duration", type=float, default=30.0, help="closed-loop length [s] (default 30)")
    ap.add_argument("--modes", default=",".join(DEFAULT_MODES), help=f"comma-separated, of: {', '.join(MODES)}")
    ap.add_argument(
        "--repeats", type=int, default=3, help="closed-loop runs pooled per mode on the RTI's QP (default 3)"
    )
    ap.add_argument("--out", default="runs/bench_nmpc", help="folder of bench_nmpc.md (default runs/bench_nmpc)")
    return ap


def _measure(mode: str, scen, robot, model, repeats: int) -> dict:
    """One mode's step times (pooled over ``repeats`` runs on the RTI's QP), failures, C_zeta_b, du."""
    if mode == "opti":
        ctrl = OptiBaseline(robot, NmpcController(model, NmpcParams(solver="ipopt")))
    else:
        ctrl = NmpcController(model, NmpcParams(**MODES[mode]))
        ctrl.wait_for_build()  # the step times are the compiled code's
    fast = mode != "opti" and ctrl.params.solver in QP_SOLVERS
    results = [run(scen, ctrl, robot, progress=True, label=mode) for _ in range(repeats if fast else 1)]
    times = 1e3 * np.concatenate([r["solve_time"] for r in results])
    res = results[0]
    du = input_variation(res["u"])
    return {
        "median": float(np.median(times)),
        "p95": float(np.percentile(times, 95)),
        "fail": res.metrics["solver_failures"],
        "czb": res.metrics["C_zeta_b"],
        "du": np.array([du[0], du[1], du[2:].max()]),
        "steps": len(times),
    }


def _table(rows: dict, args) -> str:
    ref = rows[CONVERGED]
    lines = [
        f"{args.scenario}, {args.duration:.0f} s, N = 20, dt = 0.05 s; ratios against `{CONVERGED}` (the OCP to convergence); "
        f"RTI modes' times pooled over {args.repeats} runs",
        "",
        "| mode | median [ms] | p95 [ms] | median / converged's | failures | C_zeta_b | ratio | du tau_b [N m] | ratio | "
        "du F_b [N] | ratio | du arm, worst [N m] | ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for mode, r in rows.items():
        q = r["du"] / np.maximum(ref["du"], 1e-12)
        lines.append(
            f"| `{mode}` | {r['median']:.2f} | {r['p95']:.2f} | {r['median'] / ref['median']:.2f} | {r['fail']} | "
            f"{r['czb']:.4g} | {r['czb'] / ref['czb']:.2f} | "
            f"{r['du'][0]:.3f} | {q[0]:.2f} | {r['du'][1]:.3f} | {q[1]:.2f} | {r['du'][2]:.4f} | {q[2]:.2f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats: need at least 1 run, got {args.repeats}")
    if args.scenario not in available_scenarios():
        ap.error(f"--scenario: unknown scenario '{args.scenario}' (valid: {', '.join(available_scenarios())})")
    modes = args.modes.split(",")
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        ap.error(f"--modes: unknown mode(s) {', '.join(unknown)} (valid: {', '.join(MODES)})")
    if CONVERGED not in modes:
        modes.append(CONVERGED)  # the reference of the ratios
    robot = load_robot()
    scen = load_scenario(args.scenario).with_duration(args.duration)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model = controller_robot(scen, robot, out)  # the mismatched model when the scenario has one
    rows = {}
    for mode in modes:
        r = rows[mode] = _measure(mode, scen, robot, model, args.repeats)
        print(
            f"{mode}: median {r['median']:.2f} ms, p95 {r['p95']:.2f} ms over {r['steps']} steps, C_zeta_b {r['czb']:.4g}, "
            f"du {np.round(r['du'], 4).tolist()}, failures {r['fail']}",
            flush=True,
        )
    text = _table(rows, args)
    print(text)
    tmp = out / ".bench_nmpc.md.tmp"
    tmp.write_text(text)
    tmp.replace(out / "bench_nmpc.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
