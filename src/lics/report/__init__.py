"""Benchmark report: merges ``lics bench`` result folders into the paper's tables, plots and the model card.

Input: one or more folders written by ``lics bench --out DIR`` (their ``results.json``: every trial plus the
command that ran them). Each trial becomes a :class:`TrialRecord`; records are grouped by **variant** =
(label, planner, max speed, safety) and aggregated with :func:`lics.barn.aggregate` (per-world average first,
then over worlds — the same definition ``lics bench`` uses). The label is the policy name the bench recorded
unless overridden (``DIR=NAME`` or ``DIR:POLICY=NAME``), so the same policy ``lics`` run with different
models can be told apart (``lics_mlp``, ``lics_sigma0``, ...).

Tables (markdown, the paper's layout; cells are ``success % / avg time s / avg score``):

- **Table I** — the world's reference path (``reference``, the paper's "static" plan), rows = policies, columns =
  max speeds;
- **Straight segment** — the same for the straight start-goal plan (``straight``), harder than the paper's setting;
- **Table II** — A* plan at one speed (1.4 m/s), success / collision / timeout / time / score per policy;
- **Table III** — the N (16) hardest worlds by the experts' results: worlds ranked by the experts' mean success
  then mean score over every expert run given (all planners and speeds), each policy's numbers on them in the
  Table II setting (A* at 1.4 m/s; the reference path at that speed when no A* run was given);
- **Ablation** — every non-expert label (architectures, σ = 0, ...) with the reference path, experts as reference;
- **Safety** — each (label, planner) that was run with the safety filter on and off, side by side;
- **DynaBARN** — when the results hold DynaBARN trials (moving obstacles, worlds 300-359): success / collision /
  timeout / mean time / score (the intended one, T* = 10 s, labelled; the harness's 0.125-per-success beside it)
  per policy and speed, the collision kinds (the robot moved into the obstacle, or it was hit while standing or
  backing away), and per speed the (world, trial seed) cases at least one policy survived; plus a picture of one
  trial re-run from its seed (``dynabarn_trial.png``: robot and obstacle paths coloured by time). These trials
  stay out of the BARN tables.

Rows, in order: ``lics`` (the shipped chain), ``lics_paper`` (the network alone, the paper's configuration),
``lics_paper_safety`` (the network + the paper's safety check, no steering), ``lics_release`` (the authors'
released weights), the experts; and an empty ``lics_human`` (LiCS-man) row that says it needs a person's
demonstrations until results under that label are given.

Tables I–III and the ablation use the trials with the safety filter off (``safety_main``), falling back to the
safety-on trials for a label that has only those. Every number shown is also in ``report.json``.

The package splits by what it produces: :mod:`lics.report.records` (reading results), :mod:`lics.report.tables`
(aggregates and tables, JSON and markdown), :mod:`lics.report.plots` (figures) and :mod:`lics.report.card`
(``report.json`` / ``tables.md`` on disk and the model-card and README blocks).
"""

from __future__ import annotations

from lics.report.card import replace_section, write_report
from lics.report.plots import dynabarn_picture, plot_speed_sweep, rerun_trial, trajectory_grid
from lics.report.records import (
    MARKER_BEGIN,
    MARKER_END,
    ReportError,
    TrialRecord,
    Variant,
    load_results,
    parse_labels,
    record_from_dict,
)
from lics.report.tables import (
    DEFAULT_EXPERTS,
    DEFAULT_POLICIES,
    TABLES,
    ReportConfig,
    build_report,
    dynabarn_table,
    hardest_worlds,
    render_markdown,
)

__all__ = [
    "DEFAULT_EXPERTS",
    "DEFAULT_POLICIES",
    "MARKER_BEGIN",
    "MARKER_END",
    "ReportConfig",
    "ReportError",
    "TABLES",
    "TrialRecord",
    "Variant",
    "build_report",
    "dynabarn_picture",
    "dynabarn_table",
    "hardest_worlds",
    "load_results",
    "parse_labels",
    "plot_speed_sweep",
    "record_from_dict",
    "render_markdown",
    "replace_section",
    "rerun_trial",
    "trajectory_grid",
    "write_report",
]
