"""``python -m collocation_planner``: the offline CLI."""

import sys

from collocation_planner.cli import main

sys.exit(main())
