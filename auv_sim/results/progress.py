"""Progress of long work on stderr (a run, a film), shown only once it takes a while.

:class:`Progress` is what ``auv-etc sim`` shows while the engine runs and what the
animation (:mod:`auv_sim.results.animate`) shows while it draws; :mod:`auv_sim.cli` and the
bag report use it alike.
"""
from __future__ import annotations

import sys
import time


class Progress:
    """Progress on stderr, shown only once a run has taken longer than ``delay`` seconds.

    Callable as ``progress(done, total)`` (steps) or ``progress(fraction)``.
    """

    def __init__(self, label: str, stream=None, delay: float = 1.0, every: float = 0.5):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.delay = delay
        self.every = every
        self.start = time.monotonic()
        self.last = None
        self.shown = False
        self.tty = bool(getattr(self.stream, 'isatty', lambda: False)())

    def __call__(self, done, total=None) -> None:
        now = time.monotonic()
        elapsed = now - self.start
        if elapsed < self.delay:
            return
        interval = self.every if self.tty else max(self.every, 5.0)
        if self.last is not None and now - self.last < interval:
            return
        self.last = now
        fraction = float(done) / float(total) if total else float(done)
        fraction = min(max(fraction, 0.0), 1.0)
        eta = elapsed * (1.0 - fraction) / fraction if fraction > 0 else float('nan')
        text = f'{self.label}: {100 * fraction:5.1f} %  {elapsed:6.1f} s elapsed'
        if eta == eta:  # not NaN
            text += f', ~{eta:.0f} s left'
        if self.tty:
            self.stream.write('\r' + text)
        else:
            self.stream.write(text + '\n')
        self.stream.flush()
        self.shown = True

    def finish(self) -> None:
        if self.shown:
            elapsed = time.monotonic() - self.start
            end = '\r' if self.tty else ''
            self.stream.write(f'{end}{self.label}: done in {elapsed:.1f} s' + ' ' * 20 + '\n')
            self.stream.flush()
