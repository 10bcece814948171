"""A time limit on a call in the main thread: the one SIGALRM mechanism the serial executor's
``trial_timeout`` and the contract kit's deadlines share."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator

#: the longest time limit hillbench accepts (``trial_timeout``, ``--trial-timeout``): what
#: every executor's timer holds (``setitimer``, a 32-bit ``time_t``, the pool's waits) with room
MAX_TIMEOUT_S = 1e9


@contextlib.contextmanager
def alarm(seconds: float | None, expired: Callable[[], BaseException]) -> Iterator[None]:
    """Raise ``expired()`` inside the block once ``seconds`` have passed.

    No limit when ``seconds`` is falsy, off the main thread, or where the platform has no
    interval timer (SIGALRM is POSIX and only the main thread receives it); the previous
    handler is restored on the way out.
    """
    usable = hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
    if not seconds or not usable:
        yield
        return

    def ring(signum, frame):
        raise expired()

    previous = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
