"""The files of a run in ``--out``: ``summary.json`` (written atomically), ``tables.md`` and the PNG plots."""
from __future__ import annotations

import json
from pathlib import Path

from .plots import write_plots
from .tables import Summary, markdown_tables

__all__ = ["write_outputs"]


def write_outputs(summary: Summary, out: Path, plots: bool = True) -> list[Path]:
    """Write summary.json, tables.md and the plots into ``out`` (created); return the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "summary.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=1, allow_nan=False) + "\n")
    tmp.replace(path)
    tables = out / "tables.md"
    tables.write_text(markdown_tables(summary))
    written = [path, tables]
    if plots:
        written += write_plots(summary, out)
    return written
