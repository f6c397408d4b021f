"""What ``scripts/passivity_study.py`` shares between its studies: the passivity modes, a probe
that records the NMPC's stats and plans, and the figures' atomic save."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ssmm_pin.control.nmpc import NmpcStats

MODES = {"false": False, "energy": "energy", "error": "error"}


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


def save_png(fig, path: Path) -> None:
    """Write ``fig`` to ``path`` (temporary file, then rename) and close it."""
    import matplotlib.pyplot as plt

    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)
