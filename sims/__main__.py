"""``python -m sims``: the ``fpid`` command."""

import sys

from .cli import main

sys.exit(main())
