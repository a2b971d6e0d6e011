"""Entry point for ``python -m footfall_planner``."""

import sys

from footfall_planner.cli import main

sys.exit(main())
