"""The files of a run in ``--out``: ``summary.json`` (written atomically), ``episodes.jsonl`` (the per-episode
records, when given), ``tables.md`` and the PNG plots."""
from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

from .plots import write_plots
from .provenance import EPISODES_FILE, write_episodes
from .records import EpisodeRecord
from .tables import Summary, markdown_tables

__all__ = ["write_outputs"]


def write_outputs(summary: Summary, out: Path, plots: bool = True,
                  records: Mapping[str, Sequence[EpisodeRecord]] | None = None,
                  header: Mapping[str, object] | None = None) -> list[Path]:
    """Write summary.json, the episode records (``records``: setting name -> records; ``header``: more entries of
    their header line, e.g. what ``--resume`` checks), tables.md and the plots into ``out`` (created); return the
    paths. An interrupted run's summary without a finished episode gets no plots."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if records is not None:
        head: dict[str, object] = {k: summary[k] for k in ("scenario", "seed", "episodes_per_class", "class_names",
                                                           "t_max", "interrupted") if k in summary}
        head.update(header or {})
        written.append(write_episodes(out / EPISODES_FILE, records, float(summary["certainty_threshold"]), head))
    path = out / "summary.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=1, allow_nan=False) + "\n")
    tmp.replace(path)
    tables = out / "tables.md"
    tables.write_text(markdown_tables(summary))
    written += [path, tables]
    if plots and summary["policies"]:
        written += write_plots(summary, out)
    return written
