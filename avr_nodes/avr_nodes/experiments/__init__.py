"""``experiment``: reproduce the paper's tables and figures (Deinzer et al., section 6).

Runs the core episode runner directly (no ROS, no DDS) for every setting of a scenario, with the
random and information-gain baselines beside the planned (``rl``) policy, in parallel (worker processes,
default min(2, cores), or a Ray cluster), and writes into ``--out``:

- ``summary.json``: per policy setting the rate at t (share of episodes whose most probable class
  after t views is the true one; every episode runs T_max views), the mean number of views until the
  class certainty first reaches the threshold with its 95 % confidence interval, the number of
  undecided episodes, the configuration used and the run times (schema in ``docs/results/README.md``);
- ``tables.md``: the paper-style tables (Table 1/2 for cups, Table 3/4 for figures, Fig. 11 numbers for
  clutter);
- PNG plots: rate against t per policy, mean views against N_R (Fig. 5), rate and pose errors per
  step and background (Fig. 11).

Reproducibility: every episode draws its randomness from
``SeedSequence(seed, spawn_key=(class, episode))``, so the result does not depend on the number of
workers or the order in which they finish, and every setting sees the same start poses (common
random numbers: differences between rows are differences of the policies, not of the draws).

The harness (settings, statistics, parallel execution, output) is independent of where episodes come
from: an *episode source* (``EpisodeSource``) turns (setting, class, seed) into an ``EpisodeRecord``.
``CoreEpisodeSource`` is the real one (scenario pipeline + core episode runner).

Modules: ``settings`` (Setting, the paper's grids, the rows per scenario), ``records`` (EpisodeRecord,
EpisodeSource), ``statistics`` (rate at t, views to decision, confidence interval, summary entry),
``parallel`` (seeds, the run of all settings), ``bases`` (several
experience bases per row, ``--train-seeds``), ``backends`` (where episodes run: the ``EpisodeBackend``
Protocol, this process or a worker pool), ``ray_backend`` (a Ray cluster, docs/cluster.md), ``sources`` (the core
and pipeline episode sources), ``tables`` (Markdown), ``plots`` (PNG), ``outputs`` (the files of a run), ``cli``
(the command).
"""
from __future__ import annotations

from .cli import build_parser, main
from .outputs import write_outputs
from .parallel import RunInterrupted, SourceSpec, episode_seed, run_episodes, run_experiment
from .plots import write_plots
from .records import FORMAT_VERSION, EpisodeRecord, EpisodeSource
from .settings import (
    BACKGROUNDS,
    CUPS_THEORETICAL_MIN_VIEWS,
    PAPER_EPISODES_PER_CLASS,
    POLICIES,
    SCENARIOS,
    Setting,
    dedupe_settings,
    default_settings,
)
from .sources import CoreEpisodeSource, EpisodeParts, MemoRender, PipelineEpisodeSource, record_from_result
from .statistics import mean_ci95, quality_summary, rate_at_t, summarize, views_to_decision
from .tables import best_planned, fig5_series, markdown_tables

__all__ = [
    "BACKGROUNDS",
    "CUPS_THEORETICAL_MIN_VIEWS",
    "FORMAT_VERSION",
    "PAPER_EPISODES_PER_CLASS",
    "POLICIES",
    "SCENARIOS",
    "CoreEpisodeSource",
    "EpisodeParts",
    "EpisodeRecord",
    "EpisodeSource",
    "MemoRender",
    "PipelineEpisodeSource",
    "RunInterrupted",
    "Setting",
    "SourceSpec",
    "best_planned",
    "build_parser",
    "dedupe_settings",
    "default_settings",
    "episode_seed",
    "fig5_series",
    "main",
    "markdown_tables",
    "mean_ci95",
    "quality_summary",
    "rate_at_t",
    "record_from_result",
    "run_episodes",
    "run_experiment",
    "summarize",
    "views_to_decision",
    "write_outputs",
    "write_plots",
]
