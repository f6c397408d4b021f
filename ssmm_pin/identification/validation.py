"""How well a model at some ``theta`` predicts held-out logs: the prediction errors per horizon,
the predicted states along a log, and the figure of the nominal and the identified model's
predictions against the logged states."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from ssmm_pin.dynamics.prediction import NominalModel
from ssmm_pin.errors import LogTooShortError
from ssmm_pin.identification.knobs import STEPS
from ssmm_pin.identification.logs import Log


def _predicted_and_logged(model: NominalModel, theta: np.ndarray, logs: list[Log], horizons, stride: int):
    """Per horizon: the states predicted that many periods ahead from every ``stride``-th start
    under the logged inputs, and the logged states they predict."""
    H = max(horizons)
    step = model.step.map(1)
    preds: dict[int, list] = {h: [] for h in horizons}
    truth: dict[int, list] = {h: [] for h in horizons}
    for log in logs:
        for k in range(0, log.x.shape[0] - H, stride):
            x = log.x[k]
            for h in range(1, H + 1):
                x = np.asarray(step(x, log.u[k + h - 1], theta)).ravel()
                if h in preds:
                    preds[h].append(x)
                    truth[h].append(log.x[k + h])
    return preds, truth


def _errors(robot, P: np.ndarray, T: np.ndarray) -> dict[str, float]:
    """RMS errors of predicted states ``P`` against logged ``T``: base position [m], heading
    [rad], arm joints [rad], velocity (all DoF) [m/s, rad/s]."""
    nq = robot.nq
    pos = np.array([np.hypot(*(robot.base_pose(p)[:2] - robot.base_pose(t)[:2])) for p, t in zip(P[:, :nq], T[:, :nq])])
    dq = np.array([robot.difference(t, p) for p, t in zip(P[:, :nq], T[:, :nq])])
    iw = robot.joint("base_yaw").idx_v
    return {
        "base_position_m": float(np.sqrt(np.mean(pos**2))),
        "heading_rad": float(np.sqrt(np.mean(dq[:, iw] ** 2))),
        "arm_rad": float(np.sqrt(np.mean(dq[:, list(robot.arm_idx_v)] ** 2))) if robot.n_arm else 0.0,
        "velocity": float(np.sqrt(np.mean((P[:, nq:] - T[:, nq:]) ** 2))),
    }


def prediction_errors(model: NominalModel, theta: np.ndarray, logs: list[Log], horizons=(1, STEPS), stride: int = 5):
    """Prediction errors of the model at ``theta`` on ``logs``, per horizon [periods]: RMS over
    the starts of the base position error [m], the heading error [rad], the arm joints' error
    [rad] and the velocity error (all DoF, RMS) [m/s, rad/s] after that many periods under the
    logged inputs.

    Raises:
        LogTooShortError: no log has the samples of the longest horizon's prediction.
    """
    H = max(horizons)
    preds, truth = _predicted_and_logged(model, theta, logs, horizons, stride)
    out = {}
    for h in horizons:
        P, T = np.array(preds[h]), np.array(truth[h])
        if P.size == 0:
            raise LogTooShortError(f"held-out logs: none has the {H + 1} samples of a {H}-period prediction")
        out[f"{h}"] = {"horizon_s": h * logs[0].period, **_errors(model.robot, P, T)}
    return out


def predictions(model: NominalModel, theta: np.ndarray, log: Log, horizon: int) -> np.ndarray:
    """The state predicted ``horizon`` periods earlier for each instant of ``log`` (NaN where
    there is none): (K, nx)."""
    out = np.full_like(log.x, np.nan)
    for k in range(log.x.shape[0] - horizon):
        x = log.x[k]
        for h in range(horizon):
            x = np.asarray(model.step(x, log.u[k + h], theta)).ravel()
        out[k + horizon] = x
    return out


def _panels(robot) -> list[tuple[str, Callable[..., np.ndarray]]]:
    """The figure's panels: (label, (states, base poses) -> the plotted series)."""
    nq = robot.nq
    ix, iy, iw = robot.base_idx_v
    panels: list[tuple[str, Callable[..., np.ndarray]]] = [
        ("x [m]", lambda X, p: p[:, 0]),
        ("y [m]", lambda X, p: p[:, 1]),
    ]
    panels.append(("yaw rate [rad/s]", lambda X, p: X[:, nq + iw]))
    panels.append(
        ("forward speed [m/s]", lambda X, p: np.cos(p[:, 2]) * X[:, nq + ix] + np.sin(p[:, 2]) * X[:, nq + iy])
    )
    for k, iv in enumerate(robot.arm_idx_v[:3]):
        panels.append((f"arm joint {k + 1} speed [rad/s]", lambda X, p, iv=iv: X[:, nq + iv]))
    return panels


def prediction_figure(model: NominalModel, nominal: np.ndarray, identified: np.ndarray, log: Log, path: Path, horizon):
    """Logged states against the ``horizon``-period predictions of the nominal and the identified
    model on ``log``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ssmm_pin.viz.figures import save_figure

    r = model.robot
    t = np.arange(log.x.shape[0]) * log.period
    P = {
        "nominal": predictions(model, nominal, log, horizon),
        "identified": predictions(model, identified, log, horizon),
    }

    def pose(X):
        return np.array([r.base_pose(q) if np.all(np.isfinite(q)) else np.full(3, np.nan) for q in X[:, : r.nq]])

    logged = pose(log.x)
    panels = _panels(r)
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 1.9 * len(panels)), sharex=True)
    for ax, (label, fn) in zip(axes, panels):
        ax.plot(t, fn(log.x, logged), "k", lw=1.2, label="logged")
        for name, color in (("nominal", "tab:red"), ("identified", "tab:blue")):
            ax.plot(
                t, fn(P[name], pose(P[name])), color=color, lw=0.9, label=f"{name}, {horizon * log.period:g} s ahead"
            )
        ax.set_ylabel(label, fontsize=8)
    axes[0].legend(fontsize=7, ncol=3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"{log.name}: logged states and the models' predictions")
    save_figure(fig, path)
