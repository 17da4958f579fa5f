"""A time limit on one call of an in-process tracker (a plug-in's ``init`` or ``track``)."""

import signal
import threading
from contextlib import contextmanager


class TrackerTimeout(BaseException):
    """A tracker's call ran past its time limit. A BaseException, like KeyboardInterrupt,
    so that a plug-in's own ``except Exception`` does not swallow it."""


#: After the first alarm, it repeats this often (s) until the call returns.
_REPEAT_S = 0.5


@contextmanager
def deadline(seconds, what):
    """Raise :class:`TrackerTimeout` in the calling code if the block runs longer than
    ``seconds`` (None: no limit).

    Enforced with ``SIGALRM`` in the main thread only (the command line and the local
    pool's workers); elsewhere (a Dask worker's thread) the block runs unlimited. Python
    code is interrupted between bytecodes; a compiled call that holds the GIL is not: for
    such a tracker, run it as a TraX process, which is killed.
    """
    if (seconds is None or not hasattr(signal, "setitimer")
            or threading.current_thread() is not threading.main_thread()):
        yield
        return

    def alarm(signum, frame):
        raise TrackerTimeout(f"{what} took longer than {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds, _REPEAT_S)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
