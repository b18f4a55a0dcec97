"""Time from the header stamps of the messages a free-running node acts on.

A node that acts on each odometry message it receives (sampled-data control) takes its
time from the message's header stamp, not from a step counter: the sample k is at
``t_k`` (s since time zero) and the step to it is ``dt_k = t_k - t_{k-1}``, which may vary
and jitter. :class:`SampleClock` decides for each stamp whether the node acts on it:

- time zero is the first stamp, unless ``time_zero`` is given; then a stamp before it is
  dropped (``dropped_early``) and a stamp at it is the sample t = 0;
- a stamp equal to the last accepted one is dropped (``dropped_repeated``: the same
  odometry delivered twice, or a publisher whose clock did not advance), and one earlier
  than it (``dropped_backwards``: reordered delivery, or a sim clock reset); the next good
  stamp's dt is measured from the last *accepted* stamp, so a dropped message never
  shortens or splits a step;
- otherwise the stamp is the next sample, with its t and dt (for the first sample dt is
  the ``first_dt`` the caller gives, the scenario's dt: there is no earlier stamp).

The clock also keeps what a run's report needs: samples accepted, dropped (by cause),
min / max / mean of the measured dt and the count of late samples (dt above
``late_factor`` times the nominal step).

Stamps are integer nanoseconds, as ``builtin_interfaces/Time`` gives them (``sec``,
``nanosec``: :func:`stamp_ns`); nothing here imports rclpy.
"""
from __future__ import annotations

import math
import operator
from fractions import Fraction
from typing import NamedTuple

from auv_sim.validation import AuvEtcError

#: Nanoseconds per second.
NS_PER_S = 1_000_000_000

#: The largest stamp a ROS 2 time can hold: rcl keeps time as int64 nanoseconds.
MAX_STAMP_NS = 2 ** 63 - 1


class SampleClockError(AuvEtcError):
    """A bad stamp or clock setting; the message names the argument and its value."""


class Sample(NamedTuple):
    """One accepted stamp.

    Attributes
    ----------
    k : int
        Sample index, 0 for the first accepted stamp, then 1, 2, ... (the step counter
        the controller and the triggers are stepped with).
    t : float
        Time of the sample since time zero, s.
    dt : float
        Time since the previous accepted sample, s (``first_dt`` for the first one).
    stamp_ns : int
        The stamp as given, ns.
    t_ns : int
        ``stamp_ns`` less time zero, ns (exact; ``t == t_ns / 1e9`` correctly rounded).
    late : bool
        Whether dt exceeds ``late_factor`` times the nominal step (never the first).
    """

    k: int
    t: float
    dt: float
    stamp_ns: int
    t_ns: int
    late: bool


def _int_ns(value, what: str) -> int:
    """``value`` as a plain int of nanoseconds in [0, MAX_STAMP_NS], else the error."""
    # a float stamp is refused rather than rounded: a wall-clock time in ns as a float has
    # a resolution of 256 ns, so the caller has already lost what this class is for
    if isinstance(value, bool):
        raise SampleClockError(f'{what} must be an int of nanoseconds, got {value!r}')
    try:
        ns = operator.index(value)
    except TypeError:
        raise SampleClockError(f'{what} must be an int of nanoseconds, got {value!r}'
                               ) from None
    if not 0 <= ns <= MAX_STAMP_NS:
        raise SampleClockError(f'{what} must be >= 0 and <= 2**63 - 1 ns (an int64 ROS '
                               f'time), got {value!r}')
    return ns


def stamp_ns(sec, nanosec) -> int:
    """A ``builtin_interfaces/Time`` (sec, nanosec) as one int of nanoseconds.

    Parameters
    ----------
    sec : int
        Whole seconds, >= 0 (the message's int32 ``sec``; ROS 2 has no negative times).
    nanosec : int
        Nanoseconds within the second, 0 <= nanosec < 1e9 (the message's ``nanosec``).

    Returns
    -------
    int
        ``sec * 1e9 + nanosec``, ns, exact.

    Raises
    ------
    SampleClockError
        If either is not an int, ``sec`` < 0 or ``nanosec`` is outside [0, 1e9).
    """
    for name, value in (('sec', sec), ('nanosec', nanosec)):
        if isinstance(value, bool) or not hasattr(value, '__index__'):
            raise SampleClockError(f'stamp {name} must be an int, got {value!r}')
    sec, nanosec = operator.index(sec), operator.index(nanosec)
    if sec < 0:
        raise SampleClockError(f'stamp sec must be >= 0, got {sec!r}')
    if not 0 <= nanosec < NS_PER_S:
        raise SampleClockError(f'stamp nanosec must be in [0, 999999999], got {nanosec!r}')
    return sec * NS_PER_S + nanosec


def _finite(value, what: str, kind: str, bound: str, ok) -> float:
    """``value`` as a finite float for which ``ok`` holds, else SampleClockError naming
    ``what``, the ``kind`` of number it must be and its ``bound``."""
    if isinstance(value, bool):
        raise SampleClockError(f'{what} must be {kind} {bound}, got {value!r}')
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SampleClockError(f'{what} must be {kind} {bound}, got {value!r}') from None
    if not (math.isfinite(v) and ok(v)):
        raise SampleClockError(f'{what} must be finite and {bound}, got {value!r}')
    return v


def _positive_seconds(value, what: str) -> float:
    return _finite(value, what, 'a number of seconds', '> 0 s', lambda v: v > 0.0)


class SampleClock:
    """Decides, stamp by stamp, which messages a free-running node acts on, and when.

    Parameters
    ----------
    first_dt : float
        dt of the first sample, s (> 0): the scenario's dt, the step the first sample
        stands for.
    time_zero : int, optional
        Time zero, ns (>= 0). Default: the first stamp accepted.
    nominal_dt : float, optional
        The nominal step, s (> 0), for the late count. Default: ``first_dt``.
    late_factor : float
        A sample is late when its dt exceeds ``late_factor * nominal_dt`` (>= 1).
        The default 1.5 lies halfway between a sample on time (dt = nominal) and one
        after a lost message (dt = 2 nominal).

    Attributes
    ----------
    accepted : int
        Samples taken so far.
    dropped_repeated, dropped_backwards, dropped_early : int
        Stamps dropped: equal to the last accepted one, earlier than it, before the given
        time zero (only until the first sample; after it such a stamp is backwards).
    late : int
        Samples whose dt exceeds ``late_threshold_ns``.
    late_threshold_ns : int
        ``floor(late_factor * nominal_ns)``, ns.
    time_zero_ns : int or None
        Time zero, ns (None until the first stamp when not given).
    last_stamp_ns : int or None
        The last accepted stamp, ns.
    dt_min_ns, dt_max_ns : int or None
        Extremes of the measured dt, ns (None before the second sample).

    Raises
    ------
    SampleClockError
        On a bad argument, naming it and its value.

    Notes
    -----
    Every comparison (repeat, backwards, before time zero, late) and every statistic is
    kept in integer nanoseconds; only the returned t and dt are floats. A float cannot
    carry a stamp: wall-clock time in 2026 is about 1.8e18 ns, where a double's spacing is
    256 ns (as seconds, 1.8e9 s, 238 ns), so two stamps 1 ns apart would compare equal and
    a dt of 10 ms would carry an error of a few hundred ns. From the exact integers t and
    dt are one correctly rounded division each, so stamps on a grid of the scenario's dt
    (``round(dt * 1e9)`` ns apart) give back that dt to the last bit.
    """

    def __init__(self, first_dt: float, *, time_zero: int | None = None,
                 nominal_dt: float | None = None, late_factor: float = 1.5) -> None:
        self.first_dt = _positive_seconds(first_dt, 'first_dt')
        self.nominal_dt = (self.first_dt if nominal_dt is None
                           else _positive_seconds(nominal_dt, 'nominal_dt'))
        self.nominal_ns = round(self.nominal_dt * NS_PER_S)
        if self.nominal_ns < 1:
            raise SampleClockError(f'nominal_dt must be at least 1 ns, got {nominal_dt!r}')
        factor = _finite(late_factor, 'late_factor', 'a number', '>= 1', lambda v: v >= 1.0)
        self.late_factor = factor
        # dt_ns > factor * nominal_ns  <=>  dt_ns > floor(factor * nominal_ns) for an
        # integer dt_ns; Fraction keeps the product exact (the float factor is exact)
        self.late_threshold_ns = math.floor(Fraction(factor) * self.nominal_ns)
        self.time_zero_ns = None if time_zero is None else _int_ns(time_zero, 'time_zero')
        self.accepted = 0
        self.dropped_repeated = 0
        self.dropped_backwards = 0
        self.dropped_early = 0
        self.late = 0
        self.last_stamp_ns: int | None = None
        self._first_stamp_ns: int | None = None
        self.dt_min_ns: int | None = None
        self.dt_max_ns: int | None = None

    @property
    def dropped(self) -> int:
        """Stamps dropped, all causes."""
        return self.dropped_repeated + self.dropped_backwards + self.dropped_early

    def accept(self, stamp: int) -> Sample | None:
        """Decide on one stamp: the sample to act on, or None when it is dropped.

        Parameters
        ----------
        stamp : int
            Header stamp, ns (>= 0; :func:`stamp_ns` of ``sec``, ``nanosec``).

        Returns
        -------
        Sample or None
            None for a stamp before time zero, equal to the last accepted one or earlier
            than it (each counted); else the sample, with t (s since time zero) and dt
            (s since the last accepted sample; ``first_dt`` for the first).

        Raises
        ------
        SampleClockError
            If ``stamp`` is not an int in [0, 2**63 - 1].
        """
        ns = _int_ns(stamp, 'stamp')
        last = self.last_stamp_ns
        if last is None:
            if self.time_zero_ns is None:
                self.time_zero_ns = ns
            elif ns < self.time_zero_ns:
                self.dropped_early += 1
                return None
            self._first_stamp_ns = ns
            dt, late = self.first_dt, False
        else:
            if ns == last:
                self.dropped_repeated += 1
                return None
            if ns < last:
                self.dropped_backwards += 1
                return None
            dt_ns = ns - last
            dt = dt_ns / NS_PER_S
            late = dt_ns > self.late_threshold_ns
            self.late += late
            if self.dt_min_ns is None or dt_ns < self.dt_min_ns:
                self.dt_min_ns = dt_ns
            if self.dt_max_ns is None or dt_ns > self.dt_max_ns:
                self.dt_max_ns = dt_ns
        k = self.accepted
        self.accepted = k + 1
        self.last_stamp_ns = ns
        t_ns = ns - self.time_zero_ns
        return Sample(k, t_ns / NS_PER_S, dt, ns, t_ns, late)

    def accept_stamp(self, sec, nanosec) -> Sample | None:
        """:meth:`accept` of a ``builtin_interfaces/Time`` given as (sec, nanosec)."""
        return self.accept(stamp_ns(sec, nanosec))

    @property
    def intervals(self) -> int:
        """Measured steps: accepted samples less the first."""
        return max(self.accepted - 1, 0)

    @property
    def dt_mean(self) -> float | None:
        """Mean measured dt, s (None before the second sample): the span from the first
        to the last accepted stamp over the steps between them, exact until the one
        rounding."""
        n = self.intervals
        if n == 0:
            return None
        return (self.last_stamp_ns - self._first_stamp_ns) / (n * NS_PER_S)

    @property
    def dt_min(self) -> float | None:
        """Smallest measured dt, s (None before the second sample)."""
        return None if self.dt_min_ns is None else self.dt_min_ns / NS_PER_S

    @property
    def dt_max(self) -> float | None:
        """Largest measured dt, s (None before the second sample)."""
        return None if self.dt_max_ns is None else self.dt_max_ns / NS_PER_S

    def stats(self) -> dict:
        """What a run's report gives of the clock (counts, and dt in s; None where no dt
        was measured yet)."""
        return {'accepted': self.accepted,
                'dropped_repeated': self.dropped_repeated,
                'dropped_backwards': self.dropped_backwards,
                'dropped_early': self.dropped_early,
                'late': self.late,
                'late_factor': self.late_factor,
                'nominal_dt': self.nominal_dt,
                'dt_min': self.dt_min,
                'dt_max': self.dt_max,
                'dt_mean': self.dt_mean}
