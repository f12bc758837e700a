def main() -> None:
    raise SystemExit("simulator: not built yet")
