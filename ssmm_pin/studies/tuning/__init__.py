"""One tuning procedure for every controller's free gains (the PID's, the ADRC compensator's in
the R-NMPC, the offset-free NMPC's observer, and each MPC's NMPC weights, with its observer's
gains), on random disturbed and mismatched training conditions of one world.

**Training set** (:class:`TrainingSet`): ``n`` conditions of the ``training`` split
(:mod:`ssmm_pin.scenarios.conditions`: random slip, friction, patches, model mismatch, path
size and speed, rough ground on MuJoCo), on the path kinds of the given scenarios in turn, each
run for ``duration`` seconds, in the world the scenarios (or ``--set plant.engine=...``) name.
The paper's tests are never tuned on: their values are not drawn, and the held-out split that
judges the result has a disjoint seed range.

**Objective**, per channel group (base gains: base terms; arm gains: arm terms; the loops are
separate), per condition ``J = C_track + w C_var``:

- ``C_track = int e^T Q e dt``, the tracking error with Table 2's weights (base: heading 60,
  along- and cross-track 100; arm: 150, 70, 90);
- ``C_var``, the total variation of the group's inputs, ``sum_k sum_i |u_i,k+1 - u_i,k|`` [N m,
  N], weighted by :data:`VARIATION_WEIGHT` (base 0.01, arm 0.001 per N m or N): a guard against
  chattering, not a price on reacting.

The paper's effort terms are left out: most of ``C_u`` is the effort that only holds the
reference against the ground, which no gain can change, and the effort above it
(:func:`~ssmm_pin.closed_loop.metrics.excess_effort`, kept in ``history.csv`` as ``C_excess``) is
mostly the answer to the slip steps, whose price made the cheapest tune the one that rejects
nothing (the measured shares are in docs/howto/tuning.md). The group's objective is the mean of
``J`` over the training set plus the mean of its worst quarter (:func:`aggregate`), so that one
lucky draw cannot carry a gain.

**Search**: the knobs of :data:`KNOBS` in their stated boxes, in log space; per group (base
first, then the arm with the tuned base gains), the start gains and ``n_init`` scrambled-Sobol
points, then scipy's bounded Nelder-Mead from the best, then the ±20 % one-knob neighbours of the
result (:func:`neighbours`): if one is better, Nelder-Mead restarts from it, while the group's
share of the ``budget`` lasts. The runs are deterministic, and so is the result for a seed.

**Scale**: each evaluation's runs go through an :class:`~ssmm_pin.studies.executor.Executor`
(the local process pool, or Dask); every evaluation is appended to ``history.csv`` as it ends, and
a tune started again into the same folder with the same settings replays it from there instead of
running it again (resume after Ctrl-C).

**Modules**: :mod:`~ssmm_pin.studies.tuning.knobs` (the gains searched),
:mod:`~ssmm_pin.studies.tuning.training` (the conditions),
:mod:`~ssmm_pin.studies.tuning.objective` (one run scored; an evaluation's record),
:mod:`~ssmm_pin.studies.tuning.evaluator` (memo, budget, history and resume),
:mod:`~ssmm_pin.studies.tuning.search` (:func:`tune`), :mod:`~ssmm_pin.studies.tuning.result`
and :mod:`~ssmm_pin.studies.tuning.report` (the tune's folder).

A run that diverges (:class:`~ssmm_pin.errors.RunAborted`) or ends with a failed status (its solver
failed too often, or its world went unstable: :class:`~ssmm_pin.errors.SimulationError`, recorded by
the runner) is a failed evaluation; any other error raises, so that a bug is not optimised around.
"""

from __future__ import annotations

from ssmm_pin.studies.tuning.evaluator import (
    RECORD_COLUMNS,
    REPLAY_KEYS,
    Evaluation,
    Evaluator,
    write_history,
)
from ssmm_pin.studies.tuning.knobs import (
    EVALUATED_BY,
    KNOBS,
    GainSet,
    Knob,
    default_budget,
    params_overrides,
    start_gains,
    tunable,
    tuned_tables,
    values_of,
    weight_knobs,
    with_values,
)
from ssmm_pin.studies.tuning.objective import (
    ABORT_ERROR,
    FAILED_OBJECTIVE,
    GROUP_OBJECTIVE,
    KEPT_METRICS,
    TAIL_SHARE,
    VARIATION_WEIGHT,
    aggregate,
    run_condition,
    summarize,
)
from ssmm_pin.studies.tuning.report import (
    gains_toml,
    neighbours_markdown,
    write_tune_folder,
)
from ssmm_pin.studies.tuning.result import (
    Neighbour,
    TuneResult,
)
from ssmm_pin.studies.tuning.search import (
    NEIGHBOUR_STEP,
    neighbours,
    tune,
)
from ssmm_pin.studies.tuning.training import (
    TrainingSet,
)

__all__ = [
    "ABORT_ERROR",
    "EVALUATED_BY",
    "Evaluation",
    "Evaluator",
    "FAILED_OBJECTIVE",
    "GainSet",
    "GROUP_OBJECTIVE",
    "KEPT_METRICS",
    "KNOBS",
    "Knob",
    "NEIGHBOUR_STEP",
    "Neighbour",
    "RECORD_COLUMNS",
    "REPLAY_KEYS",
    "TAIL_SHARE",
    "TrainingSet",
    "TuneResult",
    "VARIATION_WEIGHT",
    "aggregate",
    "default_budget",
    "gains_toml",
    "neighbours",
    "neighbours_markdown",
    "params_overrides",
    "run_condition",
    "start_gains",
    "summarize",
    "tunable",
    "tune",
    "tuned_tables",
    "values_of",
    "weight_knobs",
    "with_values",
    "write_history",
    "write_tune_folder",
]
