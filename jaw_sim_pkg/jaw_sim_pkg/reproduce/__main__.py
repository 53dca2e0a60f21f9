"""Run the reproduction: python -m jaw_sim_pkg.reproduce."""

import sys

from .cli import main

sys.exit(main())
