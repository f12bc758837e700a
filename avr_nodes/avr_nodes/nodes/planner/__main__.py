"""``python -m avr_nodes.nodes.planner``: the ``planner`` command."""
import sys

from .cli import main

sys.exit(main())
