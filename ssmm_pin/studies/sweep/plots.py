"""A sweep's figures: per varied parameter, C_zeta_b and the success rate of each controller."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Above this many distinct values of a key (random draws), the figures bin them.
FIGURE_BINS = 8


def figure_groups(values: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """The x positions and members (indices into ``values``) of a sweep figure's groups: one per
    distinct value of a grid, or :data:`FIGURE_BINS` equal bins when the values are random draws."""
    distinct = np.unique(values)
    if distinct.size <= FIGURE_BINS + 2:
        return distinct, [np.flatnonzero(values == x) for x in distinct]
    edges = np.linspace(distinct[0], distinct[-1], FIGURE_BINS + 1)
    which = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, FIGURE_BINS - 1)
    members = [np.flatnonzero(which == b) for b in range(FIGURE_BINS)]
    centers = 0.5 * (edges[:-1] + edges[1:])
    keep = [k for k, m in enumerate(members) if m.size]
    return centers[keep], [members[k] for k in keep]


def figures(rows: list[dict], keys: list[str], out: Path) -> None:
    """C_zeta_b of every successful run (dots) with the median per grid value, or per bin of
    random draws (line), and the success rate, against each varied parameter, per controller."""
    from ssmm_pin.viz.figures import COLORS, LABELS, save_figure, subplots

    for key in keys:
        fig, (a, b) = subplots(1, 2, figsize=(11, 4))
        binned = False
        for ctrl in sorted({r["controller"] for r in rows}):
            mine = [r for r in rows if r["controller"] == ctrl]
            x = np.array([float(r[key]) for r in mine])
            ok = np.array([r["status"] == "ok" for r in mine])
            cost = np.array([float(r["C_zeta_b"]) if r["status"] == "ok" else np.nan for r in mine])
            centers, members = figure_groups(x)
            binned |= centers.size < np.unique(x).size
            color, label = COLORS.get(ctrl), LABELS.get(ctrl, ctrl)
            a.scatter(x[ok], cost[ok], s=12, alpha=0.35, color=color, edgecolors="none")
            med = [np.median(cost[m][ok[m]]) if ok[m].any() else np.nan for m in members]
            a.plot(centers, med, "o-", color=color, label=label)
            b.plot(centers, [ok[m].mean() for m in members], "o-", color=color, label=label)
        per = f"bin ({FIGURE_BINS} bins)" if binned else "value"
        a.set(xlabel=key, ylabel=f"C_zeta_b (dots: runs; line: median per {per})", yscale="log")
        b.set(xlabel=key, ylabel=f"success rate (per {per})", ylim=(-0.05, 1.05))
        a.legend(fontsize=8)
        fig.tight_layout()
        save_figure(fig, out / f"sweep_{key.replace('.', '_')}.png")
