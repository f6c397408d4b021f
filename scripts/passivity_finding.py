"""``passivity_study.py finding``: the paper's constraint ("energy") and none on the five shipped
tests, and the energy argument checked on the plans' stages (see ``passivity_study.py``)."""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import numpy as np
from passivity_common import MODES, Probe, save_png
from tqdm import tqdm

from ssmm_pin import load_robot
from ssmm_pin.closed_loop import run
from ssmm_pin.closed_loop.metrics import input_variation
from ssmm_pin.control import make_controller
from ssmm_pin.control.nmpc.params import PASSIVITY_EPS
from ssmm_pin.dynamics.prediction import NominalModel
from ssmm_pin.files import write_results, write_text_atomic
from ssmm_pin.scenarios import available_scenarios, load_scenario
from ssmm_pin.studies.compare import controller_robot

#: Fine RK4 steps per interval of the energy reference.
FINE_STEPS = 400
#: Every this many control steps, the plan's stages are kept for the energy check.
PLAN_EVERY = 40
#: About this many of a test's kept stages are checked.
SAMPLES_PER_TEST = 150


class EnergyCheck:
    """The energy balance of a nominal model, symbolic and per interval (see ``passivity_study.py``)."""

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


def finding(args, started: dict | None = None) -> int:
    """The finding of ``args``; with ``args.results``, also the results file (``spec``, ``runs``:
    per test and mode, ``energy_samples``: one interval of a plan each, see :meth:`EnergyCheck.sample`)."""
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
            opts = {**scen.nmpc_options("nmpc"), "passivity": MODES[mode]}
            probe = Probe(make_controller("nmpc", model_robot, scen.timing.control_period, **opts), every=PLAN_EVERY)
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
                for x, u in probe.stages[:: max(1, len(probe.stages) // SAMPLES_PER_TEST)]:
                    samples.append({"test": name, **check.sample(x, u)})
            rows.append(row)
            tqdm.write(f"{name} {mode}: " + ", ".join(f"{k}={v:.4g}" for k, v in row.items() if isinstance(v, float)))
    report["runs"], report["energy_samples"] = rows, samples
    write_text_atomic(out / "finding.json", json.dumps(report, indent=1))
    if args.results:
        spec = {
            "tests": tests,
            "duration": args.duration,
            "plan_every": PLAN_EVERY,
            "samples_per_test": SAMPLES_PER_TEST,
            "fine_steps": FINE_STEPS,
            "eps": PASSIVITY_EPS,
        }
        write_results(args.results, {"spec": spec, **report}, started)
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
    save_png(fig, path)
