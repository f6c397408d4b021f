"""A run's saved result: the run folder.

A run folder holds ``metrics.json``, ``scenario.toml`` (the exact configuration), ``metadata.json``,
the marker :data:`~ssmm_pin.files.MARKER` and ``timeseries.npz`` (NumPy arrays, one row per control instant; names in
:data:`TIMESERIES_DOC`); it is written to a temporary folder and renamed into place.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ssmm_pin.errors import ResultError
from ssmm_pin.files import atomic_folder, mark_output

#: Arrays of ``timeseries.npz``: name -> meaning [unit].
TIMESERIES_DOC = {
    "t": "control instants [s], K rows",
    "q": "configuration at each instant (Pinocchio layout), (K, nq)",
    "v": "measured generalized velocity (relative to ground + slip), (K, nv)",
    "base_pose": "x [m], y [m], yaw [rad, unwrapped] of the base, (K, 3)",
    "ee": "end-effector world position [m], (K, 3)",
    "ref_x, ref_y, ref_yaw, ref_v, ref_w, ref_s": "base reference [m, m, rad, m/s, rad/s, m], (K,)",
    "ref_arm": "arm joint reference [rad], (K, n_arm)",
    "arm": "arm joint positions [rad] (a continuous joint's on the turn nearest its reference), (K, n_arm)",
    "u_n, u_c, u": "nominal, compensation and applied input [N m, N, N m...], (K, nu)",
    "slip": "ground slip: linear [m/s] along the heading, angular [rad/s], (K, 2)",
    "mu": "friction coefficient under wheels fl, fr, rl, rr, (K, 4)",
    "solve_time": "controller wall time per step [s], (K,)",
    "failed": "controller step failed / did not converge (1) or not (0), (K,)",
    "time_limited": "controller step reached its time limit control.time_limit (1) or not (0), (K,)",
    "bound_violation": "inputs the controller returned outside their bounds |u| <= u_max (applied as returned), (K,)",
    "non_finite": "inputs the controller returned as NaN or inf (0 was applied instead), (K,)",
    "world_body": "MuJoCo world only: base position [m] and quaternion (w, x, y, z) at each instant, (K, 7)",
    "world_wheel_angle": "MuJoCo world only: wheel angles fl, fr, rl, rr [rad] at each instant, (K, 4)",
    "world_ground": "MuJoCo world only: x [m], y [m], yaw [rad] the slip has moved the ground by, (K, 3)",
    "world_warnings": "MuJoCo world only: MuJoCo's warnings raised so far (count; by kind in metrics.json), (K, 1)",
}


@dataclass
class Result:
    """A finished run: time series (see :data:`TIMESERIES_DOC`), metrics and metadata."""

    series: dict[str, np.ndarray]
    metrics: dict[str, Any]  # numbers, and the run's status and its reason (str)
    metadata: dict = field(default_factory=dict)
    scenario_toml: str = ""
    extra_files: list[Path] = field(default_factory=list)  # copied into the run folder (e.g. a model URDF)
    extra_texts: dict[str, str] = field(default_factory=dict)  # written into it (e.g. the MuJoCo model)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.series[key]

    def save(self, folder: str | Path, also: Callable[[Path], object] | None = None) -> Path:
        """Write the run folder (atomically: temporary folder, then rename). Returns its path.

        Args:
            also: called with the temporary folder to write more into it (e.g. the figures),
                so that an interrupt while it draws leaves no folder without them either.

        Raises:
            OutputFolderError: ``folder`` is a file, or a folder of files that are not ssmm-pin's
                output (nothing is written; an earlier run folder there is replaced).
        """
        with atomic_folder(folder) as tmp:
            mark_output(tmp, "run")
            np.savez_compressed(tmp / "timeseries.npz", **self.series)  # type: ignore[arg-type]  # numpy's stub
            (tmp / "metrics.json").write_text(json.dumps(self.metrics, indent=2))
            (tmp / "metadata.json").write_text(json.dumps(self.metadata, indent=2, default=str))
            (tmp / "scenario.toml").write_text(self.scenario_toml)
            for extra in self.extra_files:
                shutil.copy(extra, tmp / Path(extra).name)
            for name, text in self.extra_texts.items():
                (tmp / name).write_text(text)
            if also is not None:
                also(tmp)
        return Path(folder)

    @classmethod
    def load(cls, folder: str | Path) -> Result:
        """Read a run folder written by :meth:`save`.

        Raises:
            ResultError: the folder or one of its files is missing or unreadable.
        """
        folder = Path(folder)
        try:
            with np.load(folder / "timeseries.npz") as data:
                series = {k: data[k] for k in data.files}
            metrics = json.loads((folder / "metrics.json").read_text())
            metadata = json.loads((folder / "metadata.json").read_text())
            scenario = (folder / "scenario.toml").read_text()
        except (OSError, ValueError) as exc:
            raise ResultError(f"{folder}: not a readable run folder ({exc})") from exc
        return cls(series=series, metrics=metrics, metadata=metadata, scenario_toml=scenario)
