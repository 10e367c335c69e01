"""``python -m highway_lc.cli``: the ``highway-lc`` command."""

import sys

from highway_lc.cli.main import main

sys.exit(main())
