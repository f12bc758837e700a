"""The command line that most bench scripts share: ``--quick`` and the figures printed one a line."""
from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping, Sequence


def quick_main(doc: str | None, run: Callable[[bool], Mapping[str, float]], quick_help: str,
               argv: Sequence[str] | None = None, width: int = 34) -> int:
    """Parse ``[--quick]`` (``quick_help`` says what it runs), call ``run(quick)`` and print its figures."""
    ap = argparse.ArgumentParser(description=(doc or "").splitlines()[0] if doc else None)
    ap.add_argument("--quick", action="store_true", help=quick_help)
    for key, value in run(ap.parse_args(argv).quick).items():
        print(f"{key:{width}s} {value:10.3f}")
    return 0
