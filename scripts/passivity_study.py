"""What the passivity constraint does: measured (the modes of ``control.passivity``).

    python scripts/passivity_study.py finding --out runs/passivity [--duration S] [--tests a,b]
    python scripts/passivity_study.py sweep --out runs/passivity [--horizons 2,3,5,10,20]
        [--modes false,energy,error] [--conditions 20] [--duration 60] [--seed 31]
    python scripts/passivity_study.py rnmpc --out runs/passivity [--duration S]

``finding``: the five shipped tests with the paper's constraint ("energy") and without it: how
often its rows are active at the plan (per step: rows on their bound; the first interval's), the
second-order corrections, what it changes (C_zeta_b, input variation, step time); and the energy
argument checked on the plans' stages: the prediction model's energy balance
``dV/dt = v^T B u - v^T R(x)`` (``R``: friction and ground resistance; ``v^T R >= 0``) evaluated
symbolically, and per interval the dissipated energy, RK4's energy error (the step's ``V(F) - V(x)``
against a 400-step RK4 of the same interval) and the trapezoidal rule's error on the supplied
energy, next to the row ``V(F) - V(x) - dt/2 (v + v')^T B u`` they add up to.
Writes ``finding.md``, ``finding.json``, ``energy.png``.

``sweep``: held-out conditions (random model mismatch and slip on the circle and lemniscate, seeded;
none of them a shipped test) for each horizon and mode: C_zeta_b, max base error, diverged runs
(base farther than 3 m from the reference, or a non-finite input), failed solves, step time, and
for "error" how often its soft row needed its slack. Resumable (``sweep.csv`` is rewritten after
each run). Writes ``sweep.md``, ``czb_vs_horizon.png``.

``rnmpc``: R-NMPC with each mode on the five tests. Writes ``rnmpc.md``.

Long: run with ``nice -n 10``; one run at a time (the machine's cores are shared).
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import casadi as ca
import numpy as np
from tqdm import tqdm

from ssmm_pin import load_robot
from ssmm_pin.control import make_controller
from ssmm_pin.control.nmpc import PASSIVITY_EPS, NmpcController, NmpcParams, NmpcStats
from ssmm_pin.dynamics.prediction import NominalModel
from ssmm_pin.errors import RunAborted
from ssmm_pin.experiments import available_scenarios, load_scenario, run
from ssmm_pin.experiments.compare import controller_robot
from ssmm_pin.experiments.metrics import input_variation
from ssmm_pin.files import write_text_atomic

MODES = {"false": False, "energy": "energy", "error": "error"}
#: A run has diverged when its base is farther than this from the reference [m].
DIVERGED_M = 3.0
#: Fine RK4 steps per interval of the energy reference.
FINE_STEPS = 400
#: Bases of the held-out conditions (the slip schedule and path of each; mismatch and slip drawn).
SWEEP_BASES = ("circle-disturbance", "lemniscate-disturbance")


class Probe:
    """A controller that records the NMPC's stats per step (``stats``) and every ``every``-th
    plan's stages (``stages``: (x_k, u_k) pairs), and otherwise is ``inner``."""

    def __init__(self, inner, every: int = 0):
        self.inner, self.every = inner, every
        self.name = inner.name
        self.stats: list[NmpcStats] = []
        self.stages: list[tuple[np.ndarray, np.ndarray]] = []

    def reset(self) -> None:
        self.inner.reset()
        self.stats, self.stages = [], []

    def step(self, t, measurement, reference):
        cmd = self.inner.step(t, measurement, reference)
        self.stats.append(cmd.stats)
        nmpc = getattr(self.inner, "nmpc", self.inner)
        if self.every and len(self.stats) % self.every == 0 and nmpc.last_plan is not None:
            o = nmpc.ocp
            for k in range(o.N):
                z = nmpc.last_plan[k * o.nz : (k + 1) * o.nz]
                self.stages.append((z[: o.nx].copy(), z[o.nx :].copy()))
        return cmd


# ---------------------------------------------------------------------------------------- energy
class EnergyCheck:
    """The energy balance of a nominal model, symbolic and per interval (see the module docstring)."""

    def __init__(self, model: NominalModel, dt: float, substeps: int):
        r = model.robot
        nq, nv = r.nq, r.nv
        self.model, self.dt = model, dt
        x, u, h, th = ca.SX.sym("x", model.nx), ca.SX.sym("u", r.nu), ca.SX.sym("h"), model.theta
        q, v = x[:nq], x[nq:]
        qdot = ca.substitute(ca.jacobian(model.sym.integrate(q, h * v), h), h, 0)
        a = model.ode(x, u, th)[nv:]
        V = model.storage(x, th)
        vdot = ca.mtimes(ca.jacobian(V, q), qdot) + ca.mtimes(ca.jacobian(V, v), a)
        supply = model.supply(x, u)
        dissipation = ca.dot(v, model.resistance(x, th))
        self.balance = ca.Function("balance", [x, u, th], [vdot, supply, dissipation])
        # Fine RK4 of [x, supplied, dissipated] over one interval.
        X, U, TH = ca.MX.sym("x", model.nx), ca.MX.sym("u", r.nu), ca.MX.sym("theta", th.numel())
        rates = ca.Function("rates", [x, u, th], [ca.vertcat(model.ode(x, u, th), supply, dissipation)])

        def moved(xx, d, s):
            return ca.vertcat(model.sym.integrate(xx[:nq], s * d[:nv]), xx[nq:] + s * d[nv : 2 * nv])

        hf = dt / FINE_STEPS
        xs, es, ed = X, 0, 0
        body_x, body_u, body_th = ca.MX.sym("x", model.nx), ca.MX.sym("u", r.nu), ca.MX.sym("th", th.numel())
        k1 = rates(body_x, body_u, body_th)
        k2 = rates(moved(body_x, k1, hf / 2), body_u, body_th)
        k3 = rates(moved(body_x, k2, hf / 2), body_u, body_th)
        k4 = rates(moved(body_x, k3, hf), body_u, body_th)
        d = (k1 + 2 * k2 + 2 * k3 + k4) / 6
        fine_step = ca.Function(
            "fine_step", [body_x, body_u, body_th], [moved(body_x, d, hf), hf * d[2 * nv], hf * d[2 * nv + 1]]
        )
        acc = X
        for _ in range(FINE_STEPS):
            acc, ds, dd = fine_step(acc, U, TH)
            es, ed = es + ds, ed + dd
            xs = acc
        self.fine = ca.Function("fine", [X, U, TH], [xs, es, ed])

    def sample(self, x: np.ndarray, u: np.ndarray) -> dict:
        """One interval from ``(x, u)``: the balance's residual, dissipation, and the energies [J]."""
        m, th = self.model, self.model.theta_value
        vdot, supply, diss = (float(v) for v in self.balance(x, u, th))
        xn = m.simulate(x, u)
        xf, e_supplied, e_dissipated = self.fine(x, u, th)
        xf = np.asarray(xf).ravel()
        V = lambda z: float(m.storage(z, th))  # noqa: E731
        dV_rk4, dV_fine = V(xn) - V(x), V(xf) - V(x)
        trapz = self.dt / 2 * (float(m.supply(x, u)) + float(m.supply(xn, u)))
        return {
            "balance_residual": vdot - (supply - diss),
            "dissipation_rate": diss,
            "dissipated": float(e_dissipated),
            "fine_balance_residual": dV_fine - (float(e_supplied) - float(e_dissipated)),
            "rk4_energy_error": dV_rk4 - dV_fine,
            "trapezoid_error": trapz - float(e_supplied),
            "row": dV_rk4 - trapz,
        }


def _quantiles(values) -> str:
    a = np.asarray(values, dtype=float)
    return " / ".join(f"{v:.3g}" for v in np.quantile(a, [0.5, 0.95, 1.0]))


def finding(args) -> int:
    robot = load_robot()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tests = args.tests.split(",") if args.tests else list(available_scenarios())
    rows, samples, report = [], [], {}
    for name in tqdm(tests, desc="tests", unit="test"):
        scen = load_scenario(name)
        if args.duration:
            scen = scen.with_duration(args.duration)
        model_robot = controller_robot(scen, robot, out / "models")
        for mode in ("energy", "false"):
            opts = {**scen.control.nmpc_options(), "passivity": MODES[mode]}
            probe = Probe(make_controller("nmpc", model_robot, scen.timing.control_period, **opts), every=40)
            res = run(scen, probe, robot, progress=False)
            st = probe.stats
            du = input_variation(res["u"])
            row = {
                "test": name,
                "mode": mode,
                "C_zeta_b": res.metrics["C_zeta_b"],
                "max_error": res.metrics["max_position_error_b"],
                "du_tau_b": float(du[0]),
                "du_F_b": float(du[1]),
                "step_ms": res.metrics["solve_time_ms_median"],
                "failures": res.metrics["solver_failures"],
                "steps": len(st),
            }
            if mode == "energy":
                active = np.array([s.passivity_active for s in st])
                row.update(
                    active_steps=float(np.mean(active > 0)),
                    active_rows_mean=float(np.mean(active)),
                    socs_steps=float(np.mean([s.socs > 0 for s in st])),
                    horizon=probe.inner.ocp.N,
                )
                check = EnergyCheck(probe.inner.model, probe.inner.params.dt, probe.inner.params.substeps)
                for x, u in probe.stages[:: max(1, len(probe.stages) // 150)]:
                    samples.append({"test": name, **check.sample(x, u)})
            rows.append(row)
            tqdm.write(f"{name} {mode}: " + ", ".join(f"{k}={v:.4g}" for k, v in row.items() if isinstance(v, float)))
    report["runs"], report["energy_samples"] = rows, samples
    write_text_atomic(out / "finding.json", json.dumps(report, indent=1))
    _finding_markdown(rows, samples, out)
    _energy_figure(samples, out / "energy.png")
    print((out / "finding.md").read_text())
    return 0


def _finding_markdown(rows: list[dict], samples: list[dict], out: Path) -> None:
    by = {(r["test"], r["mode"]): r for r in rows}
    lines = [
        "# The paper's passivity constraint, measured",
        "",
        "| test | steps with a row active at the plan | active rows per step (of N) | steps with corrections | "
        "C_zeta_b energy / false | max error [m] energy / false | mean abs d tau_b energy / false | "
        "step median [ms] energy / false |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for test in dict.fromkeys(r["test"] for r in rows):
        e, f = by[test, "energy"], by[test, "false"]
        lines.append(
            f"| {test} | {100 * e['active_steps']:.1f} % | {e['active_rows_mean']:.2f} of {e['horizon']} | "
            f"{100 * e['socs_steps']:.1f} % | {e['C_zeta_b']:.4g} / {f['C_zeta_b']:.4g} | "
            f"{e['max_error']:.3f} / {f['max_error']:.3f} | {e['du_tau_b']:.4f} / {f['du_tau_b']:.4f} | "
            f"{e['step_ms']:.2f} / {f['step_ms']:.2f} |"
        )
    s = {k: [d[k] for d in samples] for k in samples[0]} if samples else {}
    if s:
        n_active = int(np.sum(np.asarray(s["row"]) >= PASSIVITY_EPS - 1e-6))
        lines += [
            "",
            f"Energy balance on {len(samples)} stages of the plans (median / 95 % / max of the absolute value):",
            "",
            "| quantity | value |",
            "|---|---|",
            f"| symbolic dV/dt - (v^T B u - v^T R) [W] | {_quantiles(np.abs(s['balance_residual']))} |",
            f"| dissipation v^T R [W] (min: {min(s['dissipation_rate']):.3g}) | "
            f"{_quantiles(np.abs(s['dissipation_rate']))} |",
            f"| fine RK4: dV - (supplied - dissipated) [J] | {_quantiles(np.abs(s['fine_balance_residual']))} |",
            f"| energy dissipated per interval [J] | {_quantiles(np.abs(s['dissipated']))} |",
            f"| RK4's energy error per interval [J] | {_quantiles(np.abs(s['rk4_energy_error']))} |",
            f"| trapezoidal supply's error per interval [J] | {_quantiles(np.abs(s['trapezoid_error']))} |",
            f"| the row V(F) - V(x) - trapezoid [J] (max signed: {max(s['row']):.3g}) | {_quantiles(np.abs(s['row']))} |",
            "",
            f"Stages whose row is within 1e-6 J of eps = {PASSIVITY_EPS} J: {n_active} of {len(samples)}.",
        ]
    write_text_atomic(out / "finding.md", "\n".join(lines) + "\n")


def _energy_figure(samples: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not samples:
        return
    fig, ax = plt.subplots(figsize=(6, 3.4), dpi=100)
    bins = np.logspace(-12, 2, 57)
    for key, label in (
        ("dissipated", "dissipated per interval"),
        ("rk4_energy_error", "RK4's energy error"),
        ("trapezoid_error", "trapezoidal supply's error"),
    ):
        ax.hist(np.abs([d[key] for d in samples]) + 1e-13, bins=bins, histtype="step", label=label)
    ax.axvline(PASSIVITY_EPS, color="k", ls="--", lw=0.8, label="eps of the row")
    ax.set_xscale("log")
    ax.set_xlabel("energy per interval [J]")
    ax.set_ylabel("stages")
    ax.legend(fontsize=8)
    fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)


# ----------------------------------------------------------------------------------------- sweep
def conditions(n: int, seed: int) -> list[dict]:
    """``n`` held-out conditions: a base scenario, mismatch of the four parameters, slip scaled."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        scale = float(rng.uniform(0.3, 1.3))
        levels = [round(scale * v, 4) for v in (0.0, 0.1, 0.25, 0.35, 0.45)]
        out.append(
            {
                "id": i,
                "base": SWEEP_BASES[i % len(SWEEP_BASES)],
                "sets": [
                    "mismatch.enabled=true",
                    f"mismatch.base_mass={rng.uniform(-0.3, 0.5):.4f}",
                    f"mismatch.arm_mass={rng.uniform(-0.2, 0.3):.4f}",
                    f"mismatch.base_inertia={rng.uniform(-0.3, 0.5):.4f}",
                    f"mismatch.link1_length={rng.uniform(-0.2, 0.4):.4f}",
                    "disturbance.enabled=true",
                    f"disturbance.linear_levels=[{', '.join(map(str, levels))}]",
                    f"disturbance.angular_amplitude={rng.uniform(0.0, 0.4):.4f}",
                    f"disturbance.angular_start={rng.uniform(0.3, 0.7):.4f}",
                ],
            }
        )
    return out


SWEEP_COLUMNS = (
    "horizon",
    "mode",
    "condition",
    "base",
    "C_zeta_b",
    "max_error",
    "diverged",
    "failures",
    "step_ms",
    "slack_steps",
    "active_steps",
    "soc_steps",
    "wall_s",
)


def _read_rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open() as f:
        return list(csv.DictReader(f))


def _write_rows(rows: list[dict], path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=SWEEP_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


def sweep_run(robot, cond: dict, horizon: int, mode: str, duration: float, folder: Path, extra=()) -> dict:
    """One held-out run; a diverged one is recorded as such."""
    scen = load_scenario(cond["base"], [*cond["sets"], f"control.horizon={horizon}", *extra]).with_duration(duration)
    model_robot = controller_robot(scen, robot, folder)
    opts = {**scen.control.nmpc_options(), "passivity": MODES[mode]}
    probe = Probe(NmpcController(model_robot, NmpcParams(**opts)))
    start = time.perf_counter()
    row = {"horizon": horizon, "mode": mode, "condition": cond["id"], "base": cond["base"]}
    try:
        res = run(scen, probe, robot, progress=False, abort_error=DIVERGED_M)
        m = res.metrics
        diverged = m["non_finite_inputs"] > 0 or not np.isfinite(m["C_zeta_b"])
        row.update(
            C_zeta_b=m["C_zeta_b"],
            max_error=m["max_position_error_b"],
            diverged=int(diverged),
            failures=m["solver_failures"],
            step_ms=m["solve_time_ms_median"],
        )
    except RunAborted:
        row.update(C_zeta_b=float("nan"), max_error=float("nan"), diverged=1, failures=float("nan"))
        times = [s.solve_time for s in probe.stats]
        row["step_ms"] = 1e3 * float(np.median(times)) if times else float("nan")
    slack = [s.error_slack > 1e-9 for s in probe.stats]
    row["slack_steps"] = float(np.mean(slack)) if slack else 0.0
    # The constraint's rows at the returned plan (on their bound), and the corrections run.
    row["active_steps"] = float(np.mean([(s.passivity_active or 0) > 0 for s in probe.stats])) if slack else 0.0
    row["soc_steps"] = float(np.mean([s.socs > 0 for s in probe.stats])) if slack else 0.0
    row["wall_s"] = time.perf_counter() - start
    return row


def sweep(args) -> int:
    robot = load_robot()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table = out / "sweep.csv"
    rows = _read_rows(table)
    done = {(int(r["horizon"]), r["mode"], int(r["condition"])) for r in rows}
    horizons = [int(v) for v in args.horizons.split(",")]
    modes = args.modes.split(",")
    for m in modes:
        if m not in MODES:
            raise SystemExit(f"--modes: unknown mode '{m}' (valid: {', '.join(MODES)})")
    conds = conditions(args.conditions, args.seed)
    todo = [(n, m, c) for n in horizons for c in conds for m in modes if (n, m, c["id"]) not in done]
    for n, m, c in tqdm(todo, desc="sweep", unit="run"):
        row = sweep_run(robot, c, n, m, args.duration, out / "models", args.set)
        rows.append({k: row.get(k, "") for k in SWEEP_COLUMNS})
        _write_rows(rows, table)
    _sweep_outputs(rows, out, args)
    print((out / "sweep.md").read_text())
    return 0


def _f(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _sweep_outputs(rows: list[dict], out: Path, args) -> None:
    horizons = sorted({int(r["horizon"]) for r in rows})
    modes = [m for m in MODES if any(r["mode"] == m for r in rows)]
    cell = {}
    for r in rows:
        cell.setdefault((int(r["horizon"]), r["mode"]), []).append(r)
    lines = [
        "# Passivity modes over the horizon: held-out mismatch and slip",
        "",
        f"{args.conditions} conditions (seed {args.seed}), {args.duration:g} s each; C_zeta_b and max error: median "
        "over the runs that did not diverge (base > 3 m from the reference) [interquartile range].",
        "",
        "| N | mode | runs | C_zeta_b median [IQR] | max error median [m] | diverged | failed solves | "
        "step median [ms] | steps on the slack | steps with a row active | steps with corrections |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    summary = {}
    for n in horizons:
        for m in modes:
            rs = cell.get((n, m), [])
            if not rs:
                continue
            czb = np.array([_f(r["C_zeta_b"]) for r in rs])
            ok = np.isfinite(czb)
            med = float(np.median(czb[ok])) if ok.any() else float("nan")
            q1, q3 = np.quantile(czb[ok], [0.25, 0.75]) if ok.any() else (np.nan, np.nan)
            me = np.array([_f(r["max_error"]) for r in rs])
            step = float(np.median([_f(r["step_ms"]) for r in rs]))
            summary[n, m] = {"czb": med, "q1": q1, "q3": q3, "step": step}
            lines.append(
                f"| {n} | {m} | {len(rs)} | {med:.4g} [{q1:.3g}, {q3:.3g}] | "
                f"{np.median(me[np.isfinite(me)]) if np.isfinite(me).any() else float('nan'):.3f} | "
                f"{sum(int(_f(r['diverged'])) for r in rs)} | {np.nansum([_f(r['failures']) for r in rs]):.0f} | "
                f"{step:.2f} | {100 * np.mean([_f(r['slack_steps']) for r in rs]):.1f} % | "
                f"{100 * np.nanmean([_f(r.get('active_steps')) for r in rs]):.1f} % | "
                f"{100 * np.nanmean([_f(r.get('soc_steps')) for r in rs]):.1f} % |"
            )
    ref = summary.get((20, "energy")) or summary.get((20, "false"))
    if ref and (3, "error") in summary:
        e3 = summary[3, "error"]
        lines += [
            "",
            f'Goal (N = 3 "error" against the N = 20 default): C_zeta_b ratio {e3["czb"] / ref["czb"]:.2f} '
            f"(goal <= 2), step-time ratio {e3['step'] / ref['step']:.2f} (goal <= 0.5).",
        ]
    write_text_atomic(out / "sweep.md", "\n".join(lines) + "\n")
    _horizon_figure(summary, horizons, modes, out / "czb_vs_horizon.png")


def _horizon_figure(summary: dict, horizons, modes, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(5.5, 3.4), dpi=100)
    for i, m in enumerate(modes):
        ns = [n for n in horizons if (n, m) in summary]
        med = np.array([summary[n, m]["czb"] for n in ns])
        lo = med - np.array([summary[n, m]["q1"] for n in ns])
        hi = np.array([summary[n, m]["q3"] for n in ns]) - med
        x = np.array(ns) * (1 + 0.04 * (i - 1))
        ax.errorbar(x, med, yerr=[lo, hi], marker="o", capsize=3, label={"false": "no constraint"}.get(m, f'"{m}"'))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xticks(horizons, [str(n) for n in horizons])
    ax.set_xlabel("horizon N")
    ax.set_ylabel("C_zeta_b (median, IQR)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)


# ----------------------------------------------------------------------------------------- rnmpc
def rnmpc(args) -> int:
    robot = load_robot()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tests = args.tests.split(",") if args.tests else list(available_scenarios())
    lines = [
        "# R-NMPC with each passivity mode",
        "",
        "| test | "
        + " | ".join(f"C_zeta_b {m}" for m in MODES)
        + " | "
        + " | ".join(f"step [ms] {m}" for m in MODES)
        + " |",
        "|---" * (1 + 2 * len(MODES)) + "|",
    ]
    for name in tqdm(tests, desc="tests", unit="test"):
        scen = load_scenario(name)
        if args.duration:
            scen = scen.with_duration(args.duration)
        model_robot = controller_robot(scen, robot, out / "models")
        czb, step = [], []
        for mode in MODES.values():
            opts = {**scen.control.nmpc_options(), "passivity": mode}
            ctrl = make_controller("rnmpc", model_robot, scen.timing.control_period, adrc=scen.adrc, **opts)
            m = run(scen, ctrl, robot, progress=False).metrics
            czb.append(f"{m['C_zeta_b']:.4g}")
            step.append(f"{m['solve_time_ms_median']:.2f}")
        lines.append(f"| {name} | " + " | ".join(czb) + " | " + " | ".join(step) + " |")
        tqdm.write(lines[-1])
    write_text_atomic(out / "rnmpc.md", "\n".join(lines) + "\n")
    print((out / "rnmpc.md").read_text())
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    f = sub.add_parser("finding", help="the paper's constraint on the five tests; the energy balance")
    f.add_argument("--out", default="runs/passivity")
    f.add_argument("--duration", type=float, default=None, help="shorten every test (default: full length)")
    f.add_argument("--tests", default="")
    s = sub.add_parser("sweep", help="horizon x mode on held-out mismatch and slip")
    s.add_argument("--out", default="runs/passivity")
    s.add_argument("--horizons", default="2,3,5,10,20")
    s.add_argument("--modes", default="false,energy,error")
    s.add_argument("--conditions", type=int, default=20)
    s.add_argument("--duration", type=float, default=60.0)
    s.add_argument("--seed", type=int, default=31)
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override of every run")
    r = sub.add_parser("rnmpc", help="R-NMPC with each mode on the five tests")
    r.add_argument("--out", default="runs/passivity")
    r.add_argument("--duration", type=float, default=None)
    r.add_argument("--tests", default="")
    args = ap.parse_args(argv)
    return {"finding": finding, "sweep": sweep, "rnmpc": rnmpc}[args.what](args)


if __name__ == "__main__":
    raise SystemExit(main())
