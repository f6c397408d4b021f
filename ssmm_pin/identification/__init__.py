"""Identify the prediction model's parameters from logged runs (``ssmm-pin identify``).

The logs are run folders (:class:`~ssmm_pin.closed_loop.result.Result`; the format is in
``docs/identification.md``): what is read of one is ``timeseries.npz``'s ``t`` [s], ``q``
(Pinocchio layout), ``v`` [m/s, rad/s] and ``u`` (the applied input) at each control instant, the
input held over the period to the next instant.

**The fit.** The parameters (:data:`KNOBS`; ``--params`` picks a subset) map to the prediction
model's ``theta`` (:class:`~ssmm_pin.dynamics.prediction.NominalModel`) by CasADi expressions.
From every ``stride``-th logged state the model is rolled out ``steps`` periods under the logged
inputs, and the residuals are the rolled-out configuration's difference from the logged one
(Pinocchio's ``difference``) over ``sigma_q`` and the velocity's over ``sigma_v``, at every step
of the rollout. The default ``steps`` = 20 periods (1 s at 50 ms) is the NMPC's horizon: the fit
minimizes the error of the predictions the controller plans with. One-step errors alone
(``steps`` = 1) weigh a parameter by its effect on one step's acceleration, so a turning
resistance wrong by a factor of two but masked by the velocity's one-step persistence fits
poorly, while over a second its effect on the heading and the path accumulates.

The objective adds a Gaussian prior toward the nominal values (``prior`` per parameter, in its
units): ``1/2 |r|^2 / s2 + 1/2 sum ((s - s_nominal) / prior)^2``, with ``s2`` the residuals' mean
square at the current estimate (the data counts for as much as it fits: a noise-free log is
fitted exactly, a world the model cannot reproduce leans on the prior). It is minimized by a
Levenberg-Marquardt Gauss-Newton on CasADi's Jacobians of the rollouts (compiled once per
parameter set), each step clipped to the parameters' physical bounds, until the fit's RMS or the
parameters settle (relative change below ``tol``). The standard errors are the square roots of
the diagonal of ``(J^T J / s2 + P)^-1`` at the optimum (``P`` the prior's precision); a
rollout's residuals are correlated, so they are a lower bound of the true uncertainty.

The modules: :mod:`.knobs` (what can be fitted), :mod:`.parametrization` (the parameters as
``theta``), :mod:`.logs`, :mod:`.rollouts` (the residuals), :mod:`.fitting`, :mod:`.validation`
(held-out errors, the figure), :mod:`.model_file` and :mod:`.workflow` (``identify`` itself).

**Bad logs** raise named errors: :class:`~ssmm_pin.errors.LogTooShortError` (fewer samples than
one rollout needs), :class:`~ssmm_pin.errors.LogNotFiniteError` (a NaN or inf: which array, which
row), :class:`~ssmm_pin.errors.NotExcitedError` (a parameter about which the logs say less than
its prior: which, and what input excites it).
"""

from __future__ import annotations

from ssmm_pin.identification.fitting import FitResult, fit
from ssmm_pin.identification.knobs import (
    DEFAULT_PARAMS,
    GROUPS,
    KNOBS,
    STEPS,
    Knob,
    available_parameters,
    expand_params,
)
from ssmm_pin.identification.logs import Log, load_log
from ssmm_pin.identification.model_file import model_file_text, read_model_file
from ssmm_pin.identification.parametrization import ModelParametrization
from ssmm_pin.identification.rollouts import SIGMA_Q, SIGMA_V, Rollouts
from ssmm_pin.identification.validation import prediction_errors, prediction_figure, predictions
from ssmm_pin.identification.workflow import identify, split_holdout, summary_markdown

__all__ = [
    "DEFAULT_PARAMS",
    "GROUPS",
    "KNOBS",
    "SIGMA_Q",
    "SIGMA_V",
    "STEPS",
    "FitResult",
    "Knob",
    "Log",
    "ModelParametrization",
    "Rollouts",
    "available_parameters",
    "expand_params",
    "fit",
    "identify",
    "load_log",
    "model_file_text",
    "prediction_errors",
    "prediction_figure",
    "predictions",
    "read_model_file",
    "split_holdout",
    "summary_markdown",
]
