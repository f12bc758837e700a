"""``python -m avr_nodes.experiments``: the ``experiment`` command (``cli.main``)."""
from .cli import main

if __name__ == "__main__":
    raise SystemExit(main())
