"""``python -m collocation_planner``: the offline CLI."""

import sys

from .cli import main

sys.exit(main())
