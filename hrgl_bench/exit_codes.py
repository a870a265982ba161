"""The exit statuses of every ``hrgl-bench`` command, in one table (the runner, transfer and the CLI return them).

It imports nothing, so the lowest layer may use it and ``--help`` pays nothing for it.
"""

EXIT_OK = 0
EXIT_FAILED = 1
"""A job failed (``run``); a soak found an invariant violated (``bench soak``)."""
EXIT_USAGE = 2
"""Bad user input: an argument, a file named on the command line, a suite, a map, a checkpoint, an incompatible
output directory."""
EXIT_OUTPUT = 3
"""The environment failed us: output that cannot be written (full disk, permissions), a missing library."""
EXIT_INTERRUPTED = 130
"""SIGINT or SIGTERM, as a shell reports it."""
