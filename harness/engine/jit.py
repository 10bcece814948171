"""numba's one-off costs in a process, kept out of the trials' measured times.

Starting numba, and loading each compiled function from its disk cache, costs 0.2 to 4 s
here, charged to whichever trial a worker runs first: its ``wall_s`` then said nothing of
the trial, and the ETA learning from it saw first results hundreds of times slower than
estimated. :class:`TrialClock` times a trial less this process's time in numba's compiler
lock meanwhile (numba's event API, event ``"numba:compiler_lock"``: compiling, or loading
compiled code). Per process: two trials timed at once in two threads of one process (a Dask
worker with several threads) may each see the other's compiling.
"""

from __future__ import annotations

import time

from numba.core import event

_COMPILING = event.TimingListener()
event.register("numba:compiler_lock", _COMPILING)


def compiling_s() -> float:
    """Seconds this process has spent in numba's compiler lock since this module loaded."""
    return _COMPILING.duration if _COMPILING.done else 0.0


class TrialClock:
    """Wall seconds since it was made, less numba's compiling meanwhile."""

    def __init__(self) -> None:
        self._t0 = time.perf_counter()
        self._c0 = compiling_s()

    def seconds(self) -> float:
        wall = time.perf_counter() - self._t0
        return max(0.0, wall - (compiling_s() - self._c0))
