"""
The stop flag of the nodes that SIGINT and SIGTERM end (no rclpy here: it goes up first).

rclpy's own handlers shut the context down from inside the signal, while a callback may be
publishing, which is what gave tracebacks and half-written chunks.  This flag is all a
signal does; the spin loops look at it between two callbacks.
"""

from __future__ import annotations

import signal

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopFlag:
    """SIGINT and SIGTERM set this flag, nothing else: the spin loop stops between callbacks."""

    def __init__(self):
        self.signal = None
        for sig in SIGNALS:
            signal.signal(sig, self._set)

    def _set(self, signum, frame) -> None:
        self.signal = signal.Signals(signum).name

    def __bool__(self) -> bool:
        return self.signal is not None

    @staticmethod
    def ignore_from_now() -> None:
        """
        Ignore both signals for the rest of the process: the run is over, its bag closed.

        The interpreter's shutdown puts a Python handler back to the default action (a
        kill), but leaves an ignored signal ignored; so a signal after the end no longer
        turns a finished run's exit 0 into -2 or -15.
        """
        for sig in SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
