"""``python -m rover_opt.cli``: the command line, as the ``rover-opt`` script runs it."""

import sys

from rover_opt.cli import main

sys.exit(main())
