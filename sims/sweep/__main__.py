"""``python -m sims.sweep``: the sweep's command line (the workers are started this way)."""

import sys

from . import main

sys.exit(main())
