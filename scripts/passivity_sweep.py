"""``passivity_study.py sweep``: each horizon and passivity mode on held-out conditions (random
model mismatch and slip), resumable (see ``passivity_study.py``)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from passivity_common import MODES, Probe, save_png
from tqdm import tqdm

from ssmm_pin import load_robot
from ssmm_pin.closed_loop import run
from ssmm_pin.control.nmpc import NmpcController, NmpcParams
from ssmm_pin.errors import OutputFolderError, RunAborted
from ssmm_pin.files import read_csv, write_csv, write_results, write_text_atomic
from ssmm_pin.scenarios import load_scenario
from ssmm_pin.studies.compare import controller_robot

#: A run has diverged when its base is farther than this from the reference [m].
DIVERGED_M = 3.0
#: Bases of the held-out conditions (the slip schedule and path of each; mismatch and slip drawn).
SWEEP_BASES = ("circle-disturbance", "lemniscate-disturbance")


#: The boxes the held-out conditions are drawn from (uniformly), in the order of the draws: the
#: slip schedule's scale, each parameter's mismatch [fraction], the angular slip's amplitude
#: [rad/s] and its start [fraction of the run].
SLIP_SCALE = (0.3, 1.3)
MISMATCH = {"base_mass": (-0.3, 0.5), "arm_mass": (-0.2, 0.3), "base_inertia": (-0.3, 0.5), "link1_length": (-0.2, 0.4)}
ANGULAR_AMPLITUDE = (0.0, 0.4)
ANGULAR_START = (0.3, 0.7)
#: The slip schedule's linear levels before scaling [m/s].
SLIP_LEVELS = (0.0, 0.1, 0.25, 0.35, 0.45)


def draws() -> dict:
    """The boxes of :func:`conditions`, as the results file records them."""
    return {
        "slip_scale": SLIP_SCALE,
        "slip_levels": SLIP_LEVELS,
        "mismatch": MISMATCH,
        "angular_amplitude": ANGULAR_AMPLITUDE,
        "angular_start": ANGULAR_START,
    }


def conditions(n: int, seed: int) -> list[dict]:
    """``n`` held-out conditions: a base scenario, mismatch of the four parameters, slip scaled."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        scale = float(rng.uniform(*SLIP_SCALE))
        levels = [round(scale * v, 4) for v in SLIP_LEVELS]
        mismatch = [f"mismatch.{k}={rng.uniform(*box):.4f}" for k, box in MISMATCH.items()]
        out.append(
            {
                "id": i,
                "base": SWEEP_BASES[i % len(SWEEP_BASES)],
                "sets": [
                    "mismatch.enabled=true",
                    *mismatch,
                    "disturbance.enabled=true",
                    f"disturbance.linear_levels=[{', '.join(map(str, levels))}]",
                    f"disturbance.angular_amplitude={rng.uniform(*ANGULAR_AMPLITUDE):.4f}",
                    f"disturbance.angular_start={rng.uniform(*ANGULAR_START):.4f}",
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
    "du_tau_b",
    "du_F_b",
    "slack_steps",
    "active_steps",
    "soc_steps",
    "wall_s",
)


def _read_rows(path: Path) -> list[dict]:
    return list(read_csv(path))


def _write_rows(rows: list[dict], path: Path) -> None:
    write_csv(path, rows, SWEEP_COLUMNS)


def sweep_run(robot, cond: dict, horizon: int, mode: str, duration: float, folder: Path, extra=()) -> dict:
    """One held-out run; a diverged one is recorded as such."""
    scen = load_scenario(cond["base"], [*cond["sets"], f"control.horizon={horizon}", *extra]).with_duration(duration)
    model_robot = controller_robot(scen, robot, folder)
    opts = {**scen.nmpc_options("nmpc"), "passivity": MODES[mode]}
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
            du_tau_b=m["du_tau_b"],
            du_F_b=m["du_F_b"],
        )
    except RunAborted:
        nan = float("nan")
        row.update(C_zeta_b=nan, max_error=nan, diverged=1, failures=nan, du_tau_b=nan, du_F_b=nan)
        times = [s.solve_time for s in probe.stats]
        row["step_ms"] = 1e3 * float(np.median(times)) if times else float("nan")
    slack = [s.error_slack > 1e-9 for s in probe.stats]
    row["slack_steps"] = float(np.mean(slack)) if slack else 0.0
    # The constraint's rows at the returned plan (on their bound), and the corrections run.
    row["active_steps"] = float(np.mean([(s.passivity_active or 0) > 0 for s in probe.stats])) if slack else 0.0
    row["soc_steps"] = float(np.mean([s.socs > 0 for s in probe.stats])) if slack else 0.0
    row["wall_s"] = time.perf_counter() - start
    return row


def _check_resume(out: Path, args) -> None:
    """Record the runs' spec in ``out/sweep-spec.json``, or check that the runs already in ``out``
    share it: a resume with another length, seed or override would mix two sweeps in one table.

    Raises:
        OutputFolderError: ``out`` holds runs of another spec (before any run starts).
    """
    path = out / "sweep-spec.json"
    mine = {"duration": args.duration, "seed": args.seed, "set": list(args.set)}
    if path.is_file():
        theirs = json.loads(path.read_text())
        diff = sorted(k for k in mine if theirs.get(k) != mine[k])
        if diff:
            raise OutputFolderError(
                f"sweep --out {out}: its runs were made with "
                + ", ".join(f"--{k} {theirs.get(k)!r}" for k in diff)
                + ", not "
                + ", ".join(f"--{k} {mine[k]!r}" for k in diff)
                + "; resume with the same, or give another --out"
            )
    write_text_atomic(path, json.dumps(mine) + "\n")


def sweep(args, started: dict | None = None) -> int:
    """The sweep of ``args``; with ``args.results``, also the results file (:func:`sweep_results`)."""
    robot = load_robot()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table = out / "sweep.csv"
    _check_resume(out, args)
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
    if args.results:
        write_results(args.results, sweep_results(rows, conds, args), started)
    print((out / "sweep.md").read_text())
    return 0


def sweep_results(rows: list[dict], conds: list[dict], args) -> dict:
    """What ``docs/passivity.md`` is written from: the sweep's spec, its conditions and every run
    of the spec's horizons, modes and conditions (raw values; NaN, a diverged run's, as null)."""
    horizons = [int(v) for v in args.horizons.split(",")]
    modes, ids = args.modes.split(","), {c["id"] for c in conds}
    runs = []
    for r in rows:
        if int(r["horizon"]) in horizons and r["mode"] in modes and int(r["condition"]) in ids:
            run_ = {k: _f(r.get(k)) for k in SWEEP_COLUMNS if k not in ("mode", "base")}
            run_ = {k: (v if np.isfinite(v) else None) for k, v in run_.items()}
            runs.append(
                {
                    **run_,
                    "horizon": int(r["horizon"]),
                    "condition": int(r["condition"]),
                    "mode": r["mode"],
                    "base": r["base"],
                }
            )
    spec = {
        "horizons": horizons,
        "modes": modes,
        "conditions": args.conditions,
        "duration": args.duration,
        "seed": args.seed,
        "sets": list(args.set),
        "diverged_m": DIVERGED_M,
        "bases": list(SWEEP_BASES),
        "draws": draws(),
    }
    return {"spec": spec, "conditions": conds, "runs": runs}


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
            f'Criteria (N = 3 "error" against the N = 20 default): C_zeta_b ratio {e3["czb"] / ref["czb"]:.2f} '
            f"(criterion <= 2), step-time ratio {e3['step'] / ref['step']:.2f} (criterion <= 0.5).",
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
    save_png(fig, path)
