"""``python -m avrpid``: the same command line as ``avrpid``."""

import sys

from avrpid.cli import main

sys.exit(main())
