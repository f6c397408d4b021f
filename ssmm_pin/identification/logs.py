"""The logs ``identify`` fits: run folders read as states and inputs at the control instants,
checked (shape, finite, long enough, evenly spaced) with named errors."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ssmm_pin.errors import LogNotFiniteError, LogTooShortError, ResultError
from ssmm_pin.identification.knobs import STEPS


@dataclass
class Log:
    """One logged run: ``x`` (K, nx) states ``[q, v]``, ``u`` (K, nu) inputs, ``period`` [s]."""

    name: str
    x: np.ndarray
    u: np.ndarray
    period: float

    def part(self, start: int, stop: int | None, suffix: str) -> Log:
        return Log(f"{self.name}{suffix}", self.x[start:stop], self.u[start:stop], self.period)


def _check_shapes(folder, robot, t: np.ndarray, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> None:
    shapes = {"q": (robot.nq,), "v": (robot.nv,), "u": (robot.nu,)}
    for k, arr in (("q", q), ("v", v), ("u", u)):
        if arr.ndim != 2 or arr.shape[1:] != shapes[k] or arr.shape[0] != t.shape[0]:
            raise ResultError(
                f"{folder}: timeseries.npz's {k} has shape {arr.shape}; this robot needs ({t.shape[0]}, "
                f"{shapes[k][0]}) (is the log of another robot? --arm)"
            )


def _check_finite(folder, t: np.ndarray, arrays: dict[str, np.ndarray]) -> None:
    for k, arr in arrays.items():
        bad = ~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1)
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise LogNotFiniteError(
                f"{folder}: timeseries.npz's {k} is not finite at row {row} (t = {t[row] if np.isfinite(t[row]) else '?'} "
                f"s) and {int(bad.sum()) - 1} more; cut the log before it or rerun"
            )


def _control_period(folder, t: np.ndarray) -> float:
    dt = np.diff(t)
    period = float(np.median(dt))
    if not np.allclose(dt, period, rtol=1e-6, atol=1e-9):
        raise ResultError(
            f"{folder}: the control instants are not evenly spaced (steps {dt.min():.4g}..{dt.max():.4g} s)"
        )
    return period


def load_log(folder: str | Path, robot, min_samples: int = STEPS + 1) -> Log:
    """A run folder as a :class:`Log`.

    Raises:
        ResultError: not a readable run folder, or arrays missing or of the wrong shape.
        LogNotFiniteError: a NaN or inf in ``t``, ``q``, ``v`` or ``u`` (which, at which row).
        LogTooShortError: fewer than ``min_samples`` control instants.
    """
    from ssmm_pin.closed_loop.runner import Result

    res = Result.load(folder)
    series = res.series
    missing = [k for k in ("t", "q", "v", "u") if k not in series]
    if missing:
        raise ResultError(f"{folder}: timeseries.npz has no {missing} (a run folder needs t, q, v, u)")
    t, q, v, u = (np.asarray(series[k], dtype=float) for k in ("t", "q", "v", "u"))
    _check_shapes(folder, robot, t, q, v, u)
    _check_finite(folder, t, {"t": t, "q": q, "v": v, "u": u})
    if t.size < min_samples:
        raise LogTooShortError(
            f"{folder}: {t.size} control instants; a fit needs at least {min_samples} (one rollout of "
            f"{min_samples - 1} periods and its start): log a longer run"
        )
    return Log(Path(folder).name, np.hstack([q, v]), u, _control_period(folder, t))
