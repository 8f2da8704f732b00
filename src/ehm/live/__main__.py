"""``python -m ehm.live``: the live view's bridge (see :mod:`ehm.live.cli`)."""

import sys

from ehm.live.cli import main

sys.exit(main())
