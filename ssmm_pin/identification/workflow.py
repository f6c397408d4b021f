"""``ssmm-pin identify`` end to end: the logs split into fitted and held-out parts, the fit, the
held-out errors before and after, the model file and its figure, and the summary tables."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ssmm_pin.errors import LogTooShortError
from ssmm_pin.files import write_text_atomic
from ssmm_pin.identification.fitting import FitResult, fit
from ssmm_pin.identification.knobs import STEPS, unit
from ssmm_pin.identification.logs import Log, load_log
from ssmm_pin.identification.model_file import model_file_text
from ssmm_pin.identification.validation import prediction_errors, prediction_figure


def split_holdout(logs: list[Log], fraction: float, steps: int) -> tuple[list[Log], list[Log]]:
    """Each log's first part to fit and its last ``fraction`` held out.

    Raises:
        LogTooShortError: a log whose parts would not each hold one rollout.
    """
    fitted, held = [], []
    for lg in logs:
        cut = int(round(lg.x.shape[0] * (1 - fraction)))
        if cut < steps + 1 or lg.x.shape[0] - cut < steps + 1:
            raise LogTooShortError(
                f"{lg.name}: {lg.x.shape[0]} samples cannot be split into a fitted part and a held-out "
                f"{fraction:.0%} of {steps + 1} samples each; give --holdout logs or a longer log"
            )
        fitted.append(lg.part(0, cut, ""))
        held.append(lg.part(cut, None, " (held-out end)"))
    return fitted, held


def identify(
    folders: Sequence[str | Path],
    robot,
    out: str | Path,
    params: list[str] | None = None,
    holdout: Sequence[str | Path] = (),
    holdout_fraction: float = 0.25,
    steps: int = STEPS,
    stride: int = 5,
    progress: bool = True,
    figure: str | Path | bool | None = None,
) -> FitResult:
    """Fit the logs of ``folders`` and write the model file ``out`` (and the figure; ``figure``
    is its path, by default ``out`` with ``.png``, or False for none).

    Held out: the logs of ``holdout`` or, without any, the last ``holdout_fraction`` of each log
    (not fitted). The errors before and after are on those.
    """
    logs = [load_log(f, robot) for f in folders]
    if holdout:
        fitted, held = logs, [load_log(f, robot) for f in holdout]
    else:
        fitted, held = split_holdout(logs, holdout_fraction, steps)
    start = time.perf_counter()
    result, model, par = fit(fitted, robot, params, steps=steps, stride=stride, progress=progress)
    theta_id = np.asarray(par.theta(result.value)).ravel()
    result.holdout = [lg.name for lg in held]
    result.errors = {
        "nominal": prediction_errors(model, model.theta_value, held, stride=stride),
        "identified": prediction_errors(model, theta_id, held, stride=stride),
        "fit_wall_time_s": time.perf_counter() - start,
    }
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, model_file_text(result))
    if figure is not False:
        fig_path = Path(figure) if isinstance(figure, (str, Path)) and figure else out.with_suffix(".png")
        prediction_figure(model, model.theta_value, theta_id, held[0], fig_path, steps)
    return result


def summary_markdown(result: FitResult) -> str:
    """The fit as Markdown tables (values with standard errors; errors before and after)."""
    lines = ["| parameter | nominal | identified | standard error | unit |", "|---|---|---|---|---|"]
    for n, m, v, e in zip(result.names, result.nominal, result.value, result.standard_error):
        lines.append(f"| {n} | {m:.4g} | {v:.4g} | {e:.2g} | {unit(n)} |")
    lines += ["", "| held-out prediction error | nominal | identified | ratio |", "|---|---|---|---|"]
    for h, before in result.errors.get("nominal", {}).items():
        after = result.errors["identified"][h]
        for key, u in (("base_position_m", "m"), ("heading_rad", "rad"), ("arm_rad", "rad"), ("velocity", "SI")):
            ratio = after[key] / before[key] if before[key] else float("nan")
            lines.append(
                f"| {before['horizon_s']:g} s ahead: {key} [{u}] | {before[key]:.4g} | {after[key]:.4g} | {ratio:.2f} |"
            )
    return "\n".join(lines)
