"""The signals that end a run of ``auv-etc run`` (:mod:`auv_sim.graph.launcher`): SIGINT,
SIGTERM and SIGHUP, and where the launcher's output goes once its terminal has hung up."""
from __future__ import annotations

import contextlib
import os
import signal
import sys
from pathlib import Path


class RunSignals:
    """SIGINT, SIGTERM and SIGHUP end the run (the first one received is kept). On SIGHUP
    the terminal is gone, and writing to it would fail (EIO) in the middle of the stop:
    stdout and stderr that were a terminal go to ``hangup_log`` from then on."""

    def __init__(self, hangup_log: Path | None = None, *,
                 exit_codes: tuple[int, int] = (130, 129)) -> None:
        self.received = 0
        self.hangup_log = hangup_log
        self._interrupted, self._hangup = exit_codes

    def __call__(self, signum, _frame) -> None:
        if not self.received:
            self.received = signum
        if signum == signal.SIGHUP and self.hangup_log is not None:
            self._leave_terminal()

    def _leave_terminal(self) -> None:
        fd = None
        for stream in self._terminal:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                if fd is None:
                    fd = os.open(self.hangup_log, os.O_WRONLY | os.O_CREAT | os.O_APPEND,
                                 0o644)
                with contextlib.suppress(OSError, ValueError):
                    stream.flush()
                os.dup2(fd, stream.fileno())
        if fd is not None:
            os.close(fd)
        self.hangup_log = None

    @property
    def exit_code(self) -> int:
        return self._hangup if self.received == signal.SIGHUP else self._interrupted

    def __enter__(self):
        # which streams are a terminal, asked now: once it has hung up, isatty() says no
        self._terminal = []
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError, AttributeError):
                if os.isatty(stream.fileno()):
                    self._terminal.append(stream)
        self._old = {s: signal.signal(s, self)
                     for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
        return self

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
