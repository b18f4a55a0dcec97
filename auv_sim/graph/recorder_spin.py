"""How the recorder (:mod:`auv_sim.graph.recorder_node`) spins and stops.

- :class:`Stop`: the SIGINT/SIGTERM/SIGHUP flag its loop watches (a second signal skips
  the drain, unless it comes within a second of the first);
- :class:`PollSpinner`: ``executor: poll``, every queued message of every subscription
  taken in one pass, then a sleep (no thread wake-up per message);
- :func:`make_executor`: that, rclpy's EventsExecutor or its SingleThreadedExecutor.
"""
from __future__ import annotations

import signal
import time

from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


class Stop:
    """SIGINT/SIGTERM/SIGHUP flag; a second signal also skips the drain, unless it comes
    within ``REPEAT_WINDOW`` s of the first: Ctrl-C in a terminal reaches the whole process
    group, and ``ros2 launch`` without a tty then signals each node itself, so the recorder
    gets two signals at once for one Ctrl-C (and would have lost what was still in
    flight). SIGHUP, which the recorder gets when its parent dies
    (:mod:`auv_sim.graph.lifeline`), stops it but never skips the drain: the launcher that
    would have waited for it is gone, and what is in flight is all there is left."""

    REPEAT_WINDOW = 1.0

    def __init__(self) -> None:
        self.count = 0
        self._first = None

    def __call__(self, signum, frame) -> None:
        if signum == signal.SIGHUP and self.count:
            return
        now = time.monotonic()
        if self._first is None:
            self._first = now
            self.count = 1
        elif now - self._first >= self.REPEAT_WINDOW:
            self.count += 1

    def __bool__(self) -> bool:
        return self.count > 0


class PollSpinner:
    """``spin_once``: take every queued message of every subscription (callbacks called
    directly), then sleep ``period`` (at most ``timeout_sec``). The node's readiness
    check (its timer) runs every 50 ms. ``node``: the
    :class:`~auv_sim.graph.recorder_node.Recorder`."""

    def __init__(self, node, period: float) -> None:
        self.node = node
        self.period = max(period, 0.0005)
        self._next_tick = 0.0

    def add_node(self, node) -> None:
        self.node = node

    def spin_once(self, timeout_sec: float = 0.1) -> None:
        node = self.node
        now = time.monotonic()
        if now >= self._next_tick:
            self._next_tick = now + 0.05
            node._tick()
        if not node.context.ok():
            raise ExternalShutdownException()
        taken = 0
        for sub in list(node.subscriptions):
            take = sub.handle.take_message
            msg_type, raw, callback = sub.msg_type, sub.raw, sub.callback
            while True:
                got = take(msg_type, raw)
                if got is None:
                    break
                callback(got[0])
                taken += 1
        node.publish_progress()
        if taken < 1000:    # (else: more is queued than usual; take it at once)
            time.sleep(min(self.period, timeout_sec))


def make_executor(kind: str, node=None, context=None):
    """The recorder's executor for parameter ``executor`` (``kind``), and the free nodes'
    (``events``): ``poll`` (a :class:`PollSpinner` of ``node``), ``events`` (rclpy's
    EventsExecutor, when there is one) or else a SingleThreadedExecutor; ``context``:
    the rclpy context to spin in (default: rclpy's)."""
    if kind == 'poll' and node is not None:
        return PollSpinner(node, node.poll_period)
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor(context=context)
        except (ImportError, AttributeError):
            pass
    return SingleThreadedExecutor(context=context)
