"""Wall time per control step of each NMPC solver mode, and of a plain CasADi Opti + IPOPT
formulation of the same OCP written as a typical user would, in one closed-loop run each on the
circle (no disturbances), with the tracking error each achieves.

    python scripts/bench_nmpc.py [--duration 5] [--repeats 3] [--modes rti,rti-nopass,...,opti]

Times are wall time of the whole control step (parameters, warm start, solve), as the runner
records them; "speed-up" is against the plain Opti + IPOPT baseline of the same run. The modes
on the RTI's QP ("rti*", "sqp*": milliseconds per step, where this shared machine's noise
matters) pool their steps over ``--repeats`` identical closed-loop runs; the NLP solvers run once.
"""

from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np

from ssmm_pin import load_robot
from ssmm_pin.control import Command, Controller, NmpcController, NmpcParams
from ssmm_pin.control.nmpc import QP_SOLVERS
from ssmm_pin.experiments import load_scenario, run


#: Benchmark modes: NmpcParams overrides (and "opti", the plain baseline).
MODES = {
    "rti": {},
    "rti-nopass": {"passivity": False},
    "rti-exact": {"sensitivities": "exact"},
    "rti-hpipm": {"qp_solver": "hpipm"},
    "rti-sparse": {"qp_solver": "proxqp"},
    "sqp": {"solver": "sqp"},
    "sqp-exact": {"solver": "sqp", "sensitivities": "exact"},
    "ipopt": {"solver": "ipopt"},
    "fatrop": {"solver": "fatrop"},
    "sqpmethod": {"solver": "sqpmethod"},  # CasADi's SQP: ~10 s per step here, not in the default set
    "opti": None,
}
DEFAULT_MODES = [m for m in MODES if m != "sqpmethod"]


class OptiBaseline(Controller):
    """The same OCP in casadi.Opti with IPOPT, rebuilt-free but without warm start tricks."""

    name = "opti-ipopt"

    def __init__(self, robot, ref_ctrl: NmpcController):
        super().__init__(robot)
        self.ref_ctrl = ref_ctrl
        p = ref_ctrl.params
        self.opti = ca.Opti()
        self.w = self.opti.variable(ref_ctrl.nw)
        self.p = self.opti.parameter(ref_ctrl.np_)
        f = ref_ctrl.objective(self.w, self.p)
        g = ca.Function("g", [ref_ctrl._W, ref_ctrl._P], [ref_ctrl._G])(self.w, self.p)
        self.opti.minimize(f)
        self.opti.subject_to(self.opti.bounded(ref_ctrl._lbg, g, ref_ctrl._ubg))
        lbx, ubx = ref_ctrl._lbx, ref_ctrl._ubx
        finite = np.isfinite(lbx) | np.isfinite(ubx)
        idx = np.flatnonzero(finite)
        self.opti.subject_to(self.opti.bounded(lbx[idx], self.w[idx.tolist()], ubx[idx]))
        self.opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "max_iter": p.max_iter, "sb": "yes"})

    def reset(self):
        self.ref_ctrl.reset()

    def step(self, t, measurement, reference):
        start = time.perf_counter()
        x0 = self.ref_ctrl.model.state(measurement.q, measurement.v)
        pvec = self.ref_ctrl.parameters(t, x0, reference)
        self.opti.set_value(self.p, pvec)
        self.opti.set_initial(self.w, self.ref_ctrl._initial_guess(x0))
        try:
            sol = self.opti.solve()
            w, failed = sol.value(self.w), False
        except RuntimeError:
            w, failed = self.opti.debug.value(self.w), True
        elapsed = time.perf_counter() - start
        self.ref_ctrl._w = np.asarray(w).ravel()
        u = self.saturate(self.ref_ctrl._u0(self.ref_ctrl._w))
        return Command(u_n=u, u_c=np.zeros_like(u), u=u, stats={"solve_time": elapsed, "failed": failed})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--modes", default=",".join(DEFAULT_MODES), help=f"comma-separated, of: {', '.join(MODES)}")
    ap.add_argument("--repeats", type=int, default=3, help="closed-loop runs pooled per mode on the RTI's QP (default 3)")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        raise SystemExit(f"--repeats: need at least 1 run, got {args.repeats}")
    modes = args.modes.split(",")
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        raise SystemExit(f"--modes: unknown mode(s) {', '.join(unknown)} (valid: {', '.join(MODES)})")
    robot = load_robot()
    scen = load_scenario("circle-disturbance", ["disturbance.enabled=false"]).with_duration(args.duration)
    rows = []
    for mode in modes:
        try:
            if mode == "opti":
                ctrl = OptiBaseline(robot, NmpcController(robot, NmpcParams(solver="ipopt")))
            else:
                ctrl = NmpcController(robot, NmpcParams(**MODES[mode]))
            fast = mode != "opti" and ctrl.params.solver in QP_SOLVERS
            # the NLP solvers take minutes: show their progress
            results = [run(scen, ctrl, robot, progress=not fast, label=mode) for _ in range(args.repeats if fast else 1)]
            times = 1e3 * np.concatenate([r["solve_time"] for r in results])
            med, p95 = float(np.median(times)), float(np.percentile(times, 95))
            fail, rms = results[0].metrics["solver_failures"], results[0].metrics["rms_position_error_b"]
            rows.append((mode, med, p95, fail, rms))
            print(f"{mode}: median {med:.2f} ms, p95 {p95:.2f} ms over {len(times)} steps ({len(results)} runs), "
                  f"failures {fail}, RMS base error {rms:.3f} m", flush=True)
        except RuntimeError as exc:  # e.g. a solver plugin that refuses the problem
            rows.append((mode, float("nan"), float("nan"), -1, float("nan")))
            print(f"{mode}: {str(exc).splitlines()[-1][:200]}")
    base = next((r[1] for r in rows if r[0] == "opti"), float("nan"))
    print(f"N = 20, dt = 0.05 s, {args.duration:.0f} s closed loop on the circle ({int(args.duration / 0.05)} steps per run; "
          f"RTI modes pooled over {args.repeats} runs)")
    print(f"{'mode':12s} {'median [ms]':>12s} {'p95 [ms]':>9s} {'failures':>9s} {'RMS base err [m]':>17s} {'speed-up vs opti':>17s}")
    for mode, med, p95, fail, rms in rows:
        print(f"{mode:12s} {med:12.2f} {p95:9.2f} {fail:9d} {rms:17.3f} {base / med:17.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
