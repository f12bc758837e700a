"""How a run's summaries name what it ran: the scenario and the object set (the planner's summary line, the
experiment's summary and tables), one helper for both."""
from __future__ import annotations

from pathlib import Path


def run_label(scenario: str, object_set: str, quote: str = "") -> str:
    """``scenario cups, object set blocks``: a built-in object set by its name, a file by its stem; either part left
    out when empty; ``quote`` around each name (e.g. a backtick)."""
    name = Path(object_set).stem if object_set.endswith((".yaml", ".yml")) else object_set
    parts = [f"scenario {quote}{scenario}{quote}" if scenario else "",
             f"object set {quote}{name}{quote}" if name else ""]
    return ", ".join(p for p in parts if p)
