"""Placeholder until the planner lands (issue 6)."""
def main() -> None:
    raise SystemExit("planner: not built yet")
