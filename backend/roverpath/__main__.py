"""``python -m roverpath``: the same as the ``roverpath`` console script."""

import sys

from roverpath.cli import main

sys.exit(main())
