"""A run's processes end with their launcher, whatever ends the launcher.

The launcher (``auv-etc run``) stops its nodes itself when it can: at the end of a run, on
a fault, on SIGINT, SIGTERM or SIGHUP. When it cannot (SIGKILL, the OOM killer, a crash),
the nodes must learn it by themselves, or they sleep for ever (each in a session of its
own, waiting for a step that never comes) and the recorder never finalizes its bag. Two
mechanisms, the second covering what the first does not:

1. **Parent-death signal** (Linux ``prctl(PR_SET_PDEATHSIG)``): the kernel sends
   :data:`PARENT_DEATH_SIGNAL` to a process when the thread that forked it exits. The
   launcher sets it in every child between fork and exec (:func:`preexec`; it survives
   the exec), and every node sets it again for itself at start (:func:`install`), so that
   behind ``ros2 run`` the chain holds too: the launcher dies, the ``ros2`` wrapper gets
   SIGHUP and dies of it (ros2cli has no SIGHUP handler: Python's default, terminate),
   then the node gets SIGHUP. SIGHUP ("your controlling process is gone") rather than
   SIGTERM: a node stops on it as on SIGINT, and the recorder never takes it for the
   "second signal" that skips its drain.
2. **Node-side check** (:class:`LauncherWatch`): the launcher puts its pid in
   :data:`LAUNCHER_PID_ENV`; a node opens a pidfd on it at start (after checking that it
   is one of its ancestors, so that a recycled pid is not mistaken for it) and its spin
   loop polls that fd at most every :data:`CHECK_PERIOD` s. This covers a parent-death
   signal set too late (the launcher died while the node was starting), a wrapper that
   survives its parent, and systems without prctl.

A node started otherwise (``ros2 launch``, by hand) has no :data:`LAUNCHER_PID_ENV` and no
watch. No rclpy import.
"""
from __future__ import annotations

import ctypes
import os
import select
import signal
import sys
import time

#: Environment variable with the pid of the ``auv-etc run`` process that started the node.
LAUNCHER_PID_ENV = 'AUV_ETC_LAUNCHER_PID'
#: What a process gets when its parent dies (and the nodes' stop signal for it).
PARENT_DEATH_SIGNAL = signal.SIGHUP
#: How often a node looks whether its launcher is still there, s.
CHECK_PERIOD = 0.25
_PR_SET_PDEATHSIG = 1


def _libc_prctl():
    if not sys.platform.startswith('linux'):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


# looked up once, in the parent: the child between fork and exec only calls it
_PRCTL = _libc_prctl()


def set_parent_death_signal(sig: int = PARENT_DEATH_SIGNAL) -> bool:
    """``prctl(PR_SET_PDEATHSIG, sig)`` for the calling process; False where unavailable
    (not Linux)."""
    if _PRCTL is None:
        return False
    return _PRCTL(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0


def preexec() -> None:
    """``subprocess.Popen(preexec_fn=...)`` of the launcher's children: runs in the child
    between fork and exec. Python's docs warn that such a function may deadlock when the
    parent has other threads (a lock held at the fork); the launcher has none, and this
    one makes one foreign call, resolved before the fork."""
    set_parent_death_signal()


def stat_fields(pid: int | str) -> list[bytes]:
    """The fields of ``/proc/PID/stat`` after the command name (which may hold spaces and
    parentheses): state, ppid, pgrp, ... Raises OSError when the process is gone."""
    with open(f'/proc/{pid}/stat', 'rb') as f:
        stat = f.read()
    return stat[stat.rfind(b')') + 2:].split()


def _parent(pid: int) -> int:
    return int(stat_fields(pid)[1])


def is_ancestor(pid: int, of: int | None = None) -> bool:
    """``pid`` is the parent, grandparent, ... of process ``of`` (default: this one)."""
    p = os.getpid() if of is None else of
    try:
        for _ in range(64):
            p = _parent(p)
            if p == pid:
                return True
            if p <= 1:
                return False
    except (OSError, ValueError, IndexError):
        return False
    return False


class LauncherWatch:
    """Is the launcher that started this process still alive? (:meth:`LauncherWatch.gone`)

    ``pid``: the launcher's (default: :data:`LAUNCHER_PID_ENV`, None: no launcher to
    watch, :meth:`gone` is always False). A launcher that is not an ancestor of this
    process when the watch is made counts as gone already.
    """

    def __init__(self, pid: int | None = None) -> None:
        if pid is None:
            text = os.environ.get(LAUNCHER_PID_ENV, '')
            pid = int(text) if text.isdigit() else None
        self.pid = pid
        self._fd = None
        self._gone = False
        self._next = 0.0
        if pid is None:
            return
        try:
            self._fd = os.pidfd_open(pid)
        except (OSError, AttributeError):     # gone already, or no pidfd (Linux < 5.3)
            self._fd = None
        # opened after a check would race with the pid's reuse; checked after opening, an
        # fd on the launcher is one on the launcher for good
        if not is_ancestor(pid):
            self._gone = True

    def gone(self, *, now: bool = False) -> bool:
        """True once the launcher has exited (looked at most every :data:`CHECK_PERIOD`
        s, between looks the last answer; ``now``: look now)."""
        if self._gone or self.pid is None:
            return self._gone
        t = time.monotonic()
        if t < self._next and not now:
            return False
        self._next = t + CHECK_PERIOD
        if self._fd is not None:
            # a pidfd becomes readable when its process exits
            self._gone = bool(select.select([self._fd], [], [], 0)[0])
        else:
            try:
                os.kill(self.pid, 0)
            except ProcessLookupError:
                self._gone = True
            except PermissionError:
                pass
            if not self._gone:
                self._gone = not is_ancestor(self.pid)
        return self._gone

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def install() -> LauncherWatch:
    """For a node process at start, after its SIGHUP handler is in place: the
    parent-death signal for itself, and the watch on its launcher."""
    watch = LauncherWatch()
    if watch.pid is not None:
        set_parent_death_signal()
    return watch
