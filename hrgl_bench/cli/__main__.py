"""``python -m hrgl_bench.cli``: the ``hrgl-bench`` command."""

import sys

from hrgl_bench.cli import main

sys.exit(main())
