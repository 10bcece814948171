"""Where hillbench reads and writes when not told: the one home of the default paths.

All are relative to the working folder. ``hillbench run --out DIR`` puts the database and
the recordings under ``DIR`` instead (``DIR/results.sqlite``, ``DIR/recordings``); the cost
tables' cache is :func:`harness.engine.tables.cache_root` (``$HILLBENCH_CACHE``).
"""

from __future__ import annotations

from pathlib import Path

#: the results directory: the database and the report
RESULTS_DIR = Path("hillbench-results")
#: the results database, in the results directory
RESULTS_DB = RESULTS_DIR / "results.sqlite"
#: where recordings are written (``hillbench run --record``) and looked for (``view``,
#: ``recordings``, the report's links)
RECORDINGS_DIR = Path("recordings")
