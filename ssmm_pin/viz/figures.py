"""Paper-style figures: tracking (Figs. 4/7/9/11) and index bars (Figs. 5/8/10/12).

Each figure is a :class:`matplotlib.figure.Figure` drawn by its own Agg canvas
(:func:`subplots`), outside pyplot: writing one leaves the user's backend and pyplot's figures
as they were, and works headless.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ssmm_pin.viz.style import COLORS, LABELS

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping

    from matplotlib.axes import Axes

__all__ = [
    "COLORS",
    "LABELS",
    "metrics_figure",
    "save_figure",
    "subplots",
    "tracking_figure",
    "tuning_figure",
]


class RunLike(Protocol):
    """What the figures and views read of a run: a :class:`~ssmm_pin.closed_loop.result.Result`
    (a higher layer, so named here by its shape)."""

    series: dict[str, np.ndarray]
    metadata: dict

    def __getitem__(self, key: str) -> np.ndarray: ...


def subplots(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float] | None = None, **kwargs: Any):
    """``(figure, axes)`` as :func:`matplotlib.pyplot.subplots` returns them, on a figure of its
    own Agg canvas (not pyplot's: no backend is selected, no window opens); ``kwargs`` go to
    :meth:`~matplotlib.figure.Figure.subplots`. Write it with :func:`save_figure`."""
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **kwargs)


def _mark(ax: Axes, times: Iterable[float]) -> None:
    for t in times:
        ax.axvline(t, color="0.6", lw=0.8, ls=":")


def _arm_positions(res: RunLike) -> np.ndarray:
    """The run's arm positions (``arm``; a run folder written before it existed: the last
    entries of ``q``, its arm joints all revolute then)."""
    if "arm" in res.series:
        return res["arm"]
    return res["q"][:, -res["ref_arm"].shape[1] :]


def tracking_figure(results: Mapping[str, RunLike], path: Path, title: str = "") -> Path:
    """3 x 4 grid: base path, arm EE path, joint errors/efforts, base x/y errors and efforts."""
    fig, axes = subplots(3, 4, figsize=(18, 11))
    any_res = next(iter(results.values()))
    marks = any_res.metadata.get("disturbance_step_times", []) + any_res.metadata.get("arm_switch_times", [])
    ax = axes[0, 0]
    ax.plot(any_res["ref_x"], any_res["ref_y"], "k--", lw=1, label="reference")
    for name, res in results.items():
        ax.plot(res["base_pose"][:, 0], res["base_pose"][:, 1], color=COLORS.get(name), label=LABELS.get(name, name))
    ax.set(xlabel="x [m]", ylabel="y [m]", title="base path")
    ax.axis("equal")
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    for name, res in results.items():
        ee = res["ee"] - np.column_stack([res["base_pose"][:, :2], np.zeros(len(res["t"]))])
        c, s = np.cos(res["base_pose"][:, 2]), np.sin(res["base_pose"][:, 2])
        lateral = -s * ee[:, 0] + c * ee[:, 1]
        ax.plot(lateral, ee[:, 2], color=COLORS.get(name), lw=1, label=LABELS.get(name, name))
    ax.set(xlabel="end effector, lateral in base frame [m]", ylabel="height [m]", title="arm path")
    names = any_res.metadata.get("input_names", [])
    for j in range(min(3, any_res["ref_arm"].shape[1])):
        ea, ua = axes[j, 2], axes[j, 3]
        for name, res in results.items():
            ea.plot(res["t"], res["ref_arm"][:, j] - _arm_positions(res)[:, j], color=COLORS.get(name), lw=1)
            ua.plot(res["t"], res["u"][:, 2 + j], color=COLORS.get(name), lw=1)
        ea.set(xlabel="t [s]", ylabel=f"e theta_{j + 1} [rad]")
        ua.set(xlabel="t [s]", ylabel=f"{names[2 + j] if len(names) > 2 + j else f'tau_{j + 1}'} [N m]")
        _mark(ea, marks)
        _mark(ua, marks)
    for name, res in results.items():
        axes[1, 0].plot(res["t"], res["ref_x"] - res["base_pose"][:, 0], color=COLORS.get(name), lw=1)
        axes[2, 0].plot(res["t"], res["ref_y"] - res["base_pose"][:, 1], color=COLORS.get(name), lw=1)
        axes[1, 1].plot(res["t"], res["u"][:, 1], color=COLORS.get(name), lw=1)
        axes[2, 1].plot(res["t"], res["u"][:, 0], color=COLORS.get(name), lw=1)
    axes[1, 0].set(xlabel="t [s]", ylabel="e x_b [m]")
    axes[2, 0].set(xlabel="t [s]", ylabel="e y_b [m]")
    axes[1, 1].set(xlabel="t [s]", ylabel="F_b [N]")
    axes[2, 1].set(xlabel="t [s]", ylabel="tau_b [N m]")
    _chatter_inset(axes[1, 1], results, 1, "N")
    _chatter_inset(axes[2, 1], results, 0, "N m")
    for a in (axes[1, 0], axes[2, 0], axes[1, 1], axes[2, 1]):
        _mark(a, marks)
    fig.suptitle(title + "   (dotted: disturbance steps and arm target changes)")
    fig.tight_layout()
    return save_figure(fig, path)


#: Length of the zoomed window of the input panels [s].
ZOOM_WINDOW = 3.0


def _chatter_inset(ax: Axes, results: Mapping[str, RunLike], col: int, unit: str) -> None:
    """An inset of input ``col`` over the :data:`ZOOM_WINDOW` where it changes most from step to
    step (any controller), at a scale where a step-to-step chatter is visible, and each
    controller's mean |du| per step in the legend (the input-variation index)."""
    best, where = -1.0, (0.0, 0.0)
    for res in results.values():
        t, du = res["t"], np.abs(np.diff(res["u"][:, col]))
        if len(du) < 2:
            return
        n = max(1, int(round(ZOOM_WINDOW / (t[1] - t[0]))))
        window = np.convolve(du, np.ones(n), "valid")
        k = int(np.argmax(window))
        if window[k] > best:
            best, where = float(window[k]), (t[k], t[min(k + n, len(t) - 1)])
    inset = ax.inset_axes((0.56, 0.56, 0.42, 0.4))
    for name, res in results.items():
        sel = (res["t"] >= where[0]) & (res["t"] <= where[1])
        mean_du = float(np.mean(np.abs(np.diff(res["u"][:, col])))) if len(res["t"]) > 1 else 0.0
        inset.plot(
            res["t"][sel],
            res["u"][sel, col],
            color=COLORS.get(name),
            lw=0.8,
            marker=".",
            ms=2,
            label=f"{LABELS.get(name, name)}: mean |du| {mean_du:.3g} {unit}",
        )
    inset.set_title(f"zoom: {where[0]:.0f}-{where[1]:.0f} s (largest step-to-step change)", fontsize=7)
    inset.tick_params(labelsize=6)
    inset.legend(fontsize=5, loc="lower left")


#: Index panels of :func:`metrics_figure`: key -> title (the input-variation indices show chattering).
INDEX_PANELS = {
    "C_zeta_b": "C_zeta_b",
    "C_u_b": "C_u_b",
    "C_tot_b": "C_tot_b",
    "C_zeta_a": "C_zeta_a",
    "C_u_a": "C_u_a",
    "C_tot_a": "C_tot_a",
    "du_tau_b": "mean |d tau_b|\nper step [N m]",
    "du_F_b": "mean |d F_b|\nper step [N]",
    "du_a": "mean |d tau_arm|\nper step [N m]",
}


def bar_value(v: float) -> str:
    """A bar's label, short enough for four bars side by side: three significant digits, and
    thousands as "k" (61.8k), never an exponent."""
    if abs(v) >= 1e3:
        return f"{v / 1e3:.3g}k" if abs(v) < 1e6 else f"{v / 1e6:.3g}M"
    return f"{v:.3g}"


def relative_to_pid(
    metrics: dict[str, dict], key: str, claims: Iterable[tuple[str, str, str, float]] = ()
) -> tuple[dict, dict]:
    """Change of index ``key`` of each controller but PID against PID [%], ours and the
    paper's (NaN where ``claims`` gives none)."""
    base = metrics["pid"][key]
    others = [n for n in metrics if n != "pid"]
    ours = {n: 100.0 * (metrics[n][key] - base) / base if base else float("nan") for n in others}
    paper = {n: float("nan") for n in others}
    for k, ctrl, baseline, pct in claims:
        if k == key and baseline == "pid" and ctrl in paper:
            paper[ctrl] = float(pct)
    return ours, paper


def metrics_figure(
    metrics: dict[str, dict], path: Path, title: str = "", claims: Iterable[tuple[str, str, str, float]] = ()
) -> Path:
    """Top row: bars of C_zeta, C_u, C_tot (base, arm) and of the input-variation indices per
    controller, on linear axes from zero, each bar labelled with its value. Bottom row: the
    change of each index against PID in % (the paper's way), with the paper's own figures
    (``claims``: (metric, controller, baseline, percent), e.g.
    :data:`~ssmm_pin.paper.PAPER_CLAIMS`) as black outlines beside ours."""
    keys = [k for k in INDEX_PANELS if all(k in m for m in metrics.values())]
    names = list(metrics)
    others = [n for n in names if n != "pid"]
    relative = "pid" in metrics and bool(others)
    fig, axes = subplots(
        2 if relative else 1, len(keys), figsize=(2.3 * len(keys), 7.2 if relative else 3.8), squeeze=False
    )
    for j, key in enumerate(keys):
        ax = axes[0, j]
        vals = [metrics[n][key] for n in names]
        bars = ax.bar([LABELS.get(n, n) for n in names], vals, color=[COLORS.get(n, "0.5") for n in names])
        ax.bar_label(bars, labels=[bar_value(v) for v in vals], fontsize=7)
        ax.set_ylim(0, 1.15 * max(max(vals), 1e-12))
        ax.set_title(INDEX_PANELS[key], fontsize=9)
        ax.tick_params(axis="x", labelsize=7, labelrotation=35)  # four names fit side by side only slanted
        for label in ax.get_xticklabels():
            label.set_horizontalalignment("right")
        if not relative:
            continue
        ax = axes[1, j]
        x = np.arange(len(others))
        ours_by, theirs_by = relative_to_pid(metrics, key, claims)
        ours, theirs = [ours_by[n] for n in others], [theirs_by[n] for n in others]
        bars = ax.bar(x - 0.2, ours, 0.4, color=[COLORS.get(n, "0.5") for n in others], label="ours")
        ax.bar_label(bars, labels=[f"{v:+.0f}%" for v in ours], fontsize=7)
        if np.any(np.isfinite(theirs)):
            pb = ax.bar(x + 0.2, theirs, 0.4, fill=False, edgecolor="k", hatch="//", label="paper")
            ax.bar_label(pb, labels=[f"{v:+.0f}%" if np.isfinite(v) else "" for v in theirs], fontsize=7)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xticks(x, [LABELS.get(n, n) for n in others], rotation=35, ha="right", fontsize=7)
        lo = min([0.0, *[v for v in ours + theirs if np.isfinite(v)]])
        hi = max([0.0, *[v for v in ours + theirs if np.isfinite(v)]])
        pad = 0.15 * max(hi - lo, 1.0)
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_title(f"{key} vs PID [%]", fontsize=9)
        if j == 0:
            ax.legend(fontsize=7, loc="best")
    fig.suptitle(title + ("   (bottom: change against PID; hatched: the paper's figure)" if relative else ""))
    fig.tight_layout()
    return save_figure(fig, path)


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as PNG to ``path`` (temporary file, then rename); a pyplot figure is closed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=90)
    if getattr(fig.canvas, "manager", None) is not None:  # made by pyplot: it keeps it until closed
        import matplotlib.pyplot as plt

        plt.close(fig)
    tmp.replace(path)
    return path


def tuning_figure(result: Any, path: Path) -> Path:  # a studies.tuning.TuneResult (a higher layer)
    """A tune (:class:`~ssmm_pin.studies.tuning.TuneResult`): per channel group, the objective
    of every evaluation (by phase) and the best so far; and the ±20 % neighbours' changes."""
    groups = list(result.objective)
    fig, axes = subplots(1, len(groups) + 1, figsize=(5.0 * (len(groups) + 1), 3.8))
    markers = {"start": "*", "sobol": "s", "nelder-mead": ".", "neighbours": "x"}
    for ax, group in zip(axes, groups):
        evs = [e for e in result.history if e.group == group]
        f = np.array([e.objective() for e in evs])
        idx = np.array([e.index for e in evs])
        for phase, m in markers.items():
            sel = np.array([e.phase == phase for e in evs])
            if sel.any():
                ax.plot(idx[sel], f[sel], m, label=phase, ms=6 if m != "." else 4)
        ax.plot(idx, np.minimum.accumulate(f), "k-", lw=1, label="best so far")
        finite = f[np.isfinite(f)]
        if finite.size:
            ax.set_ylim(0.98 * finite.min(), min(finite.max(), 3 * finite.min()))
        ax.set_xlabel("evaluation")
        ax.set_ylabel(f"{group} objective (mean + worst quarter of J)")
        ax.set_title(f"{result.controller}: {group} gains")
        ax.legend(fontsize=7)
    ax = axes[-1]
    names = sorted({n.knob for n in result.neighbours}, key=[n.knob for n in result.neighbours].index)
    for j, (factor, color) in enumerate(((0.8, "tab:blue"), (1.2, "tab:orange"))):
        ch = [
            100 * next((n.change for n in result.neighbours if n.knob == k and abs(n.factor - factor) < 1e-9), np.nan)
            for k in names
        ]
        ax.barh(np.arange(len(names)) + (j - 0.5) * 0.4, ch, 0.4, color=color, label=f"x{factor}")
    ax.axvline(-2.0, color="r", ls="--", lw=1, label="-2 % (acceptance)")
    ax.set_yticks(np.arange(len(names)), names, fontsize=7)
    ax.set_xlabel("objective change against the tuned gains [%]")
    ax.set_title("±20 % neighbours")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)
