"""``passivity_study.py variants``: single runs of the disturbed circle that show what the
``"error"`` row's settings and the solver change (see ``passivity_study.py``).

Two groups (:data:`VARIANTS`): ``settings``, the short horizon N = 3 over 60 s with the row's gain
``K`` (``error_gain``), ``Lambda`` (``error_lambda``) and lateral share (``error_lateral``) varied;
``solver``, the default horizon over 20 s with the real-time iteration ("rti", the default) and
the SQP iterated to convergence ("sqp"), so that the input variation of the row's converged
optimum stands beside the RTI's.
"""

from __future__ import annotations

from pathlib import Path

from passivity_common import MODES
from tqdm import tqdm

from ssmm_pin import load_robot
from ssmm_pin.closed_loop import run
from ssmm_pin.closed_loop.metrics import input_variation
from ssmm_pin.control import make_controller
from ssmm_pin.files import write_results, write_text_atomic
from ssmm_pin.scenarios import load_scenario
from ssmm_pin.studies.compare import controller_robot

#: The scenario every variant runs.
VARIANTS_SCENARIO = "circle-disturbance"
#: group -> (duration [s], the group's overrides, [(mode, the variant's overrides)]).
VARIANTS: dict[str, tuple[float, list[str], list[tuple[str, list[str]]]]] = {
    "settings": (
        60.0,
        ["control.horizon=3"],
        [
            ("false", []),
            ("error", []),
            ("error", ["control.error_gain=10", "control.error_lambda=2"]),
            ("error", ["control.error_gain=10", "control.error_lambda=1", "control.error_lateral=1"]),
        ],
    ),
    "solver": (
        20.0,
        [],
        [
            ("false", ["control.solver=rti"]),
            ("error", ["control.solver=rti"]),
            ("error", ["control.solver=sqp"]),
        ],
    ),
}


def variants(args, started: dict | None = None) -> int:
    """Every variant of :data:`VARIANTS`; writes ``variants.md`` and, with ``args.results``, the
    results file (``spec``: the scenario and the groups; ``runs``: per variant its settings, as the
    controller ran them, and its metrics)."""
    robot = load_robot()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    todo = [(g, mode, [*sets, *own]) for g, (_, sets, vs) in VARIANTS.items() for mode, own in vs]
    runs, lines = [], ["# Single runs of the disturbed circle", ""]
    lines += ["| group | mode | overrides | C_zeta_b | mean abs input change per step | failed solves |"]
    lines += ["|---|---|---|---|---|---|"]
    for group, mode, sets in tqdm(todo, desc="variants", unit="run"):
        scen = load_scenario(VARIANTS_SCENARIO, sets).with_duration(VARIANTS[group][0])
        opts = {**scen.nmpc_options("nmpc"), "passivity": MODES[mode]}
        ctrl = make_controller(
            "nmpc", controller_robot(scen, robot, out / "models"), scen.timing.control_period, **opts
        )
        res = run(scen, ctrl, robot, progress=False)
        m = res.metrics
        p = ctrl.params
        row = {
            "group": group,
            "mode": mode,
            "sets": sets,
            "duration": scen.duration,
            "horizon": p.horizon,
            "solver": p.solver,
            "error_gain": p.error_gain,
            "error_lambda": p.error_lambda,
            "error_lateral": p.error_lateral,
            "C_zeta_b": m["C_zeta_b"],
            "du": [float(v) for v in input_variation(res["u"])],
            "failures": m["solver_failures"],
            "step_ms": m["solve_time_ms_median"],
        }
        runs.append(row)
        du = ", ".join(f"{v:.3g}" for v in row["du"])
        lines.append(f"| {group} | {mode} | {' '.join(sets)} | {row['C_zeta_b']:.4g} | {du} | {row['failures']:g} |")
        tqdm.write(lines[-1])
    write_text_atomic(out / "variants.md", "\n".join(lines) + "\n")
    if args.results:
        groups = {g: {"duration": d, "sets": s} for g, (d, s, _) in VARIANTS.items()}
        write_results(args.results, {"spec": {"scenario": VARIANTS_SCENARIO, "groups": groups}, "runs": runs}, started)
    print((out / "variants.md").read_text())
    return 0
