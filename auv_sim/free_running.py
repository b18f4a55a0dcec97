"""The free-running plant's pure parts: commands held from their arrival, and latency.

In free mode (``auv-etc run --free``) the plant integrates on its own clock and takes each
thruster command as it arrives, not at a step of the lockstep. Two things follow, kept here
without ROS so that they can be checked by hand:

- :class:`ZohSchedule`: a command that arrives inside the step ``[t_k, t_k+1)`` is held
  from its arrival on (zero-order hold). The step is integrated in pieces, one RK4 step of
  :meth:`auv_sim.model.Plant.advance` from one arrival to the next, so that a command that
  arrives 2 ms after ``t_k`` acts for the step's last 8 ms, as a real thruster would take
  it. A command that arrives at ``t_k`` exactly (or was due before) makes the step
  :meth:`auv_sim.model.Plant.step`'s, bit for bit.
- :class:`LatencyStats`: each command's latency, its arrival on the plant's clock less the
  stamp it carries (the odometry it answers), in bins of fixed width: memory bounded
  whatever the run's length, quantiles to the bin's width, the maximum exact.
"""
from __future__ import annotations

import math

from auv_sim.validation import AuvEtcError

__all__ = ['FreeRunningError', 'LatencyStats', 'ZohSchedule']


class FreeRunningError(AuvEtcError):
    """A bad argument to the free-running plant's parts."""


class ZohSchedule:
    """The held commands of every vehicle of a plant, switched at their arrival times.

    Parameters
    ----------
    plant : auv_sim.model.Plant
        Stepped by :meth:`step`; its states are at ``t_ns``.
    dt_ns : int
        The plant's step, ns (``round(plant.dt * 1e9)``).

    Attributes
    ----------
    t_ns : int
        Time of the plant's states, ns (``k * dt_ns``).
    held : dict
        Vehicle name -> [tau1, tau2], the command held now, unsaturated.
    """

    def __init__(self, plant, dt_ns: int) -> None:
        if isinstance(dt_ns, bool) or not isinstance(dt_ns, int) or dt_ns <= 0:
            raise FreeRunningError(f'dt_ns must be a whole number of ns > 0, got {dt_ns!r}')
        self.plant = plant
        self.dt_ns = dt_ns
        self.t_ns = 0
        self.held = {name: [0.0, 0.0] for name in plant.states}
        self._pending: dict[str, list] = {name: [] for name in plant.states}

    def command(self, name: str, channel: int, value: float, arrival_ns: int) -> None:
        """Command ``value`` of ``channel`` (0: surge tau1, 1: yaw tau2) of vehicle ``name``
        arrived at ``arrival_ns`` (plant clock). One that arrived before the states' time
        (it could not have: the plant integrates only up to its clock) is held from
        ``t_ns``. Commands of one vehicle that arrive at the same time apply in the order
        given."""
        if channel not in (0, 1):
            raise FreeRunningError(f'channel must be 0 (surge) or 1 (yaw), got {channel!r}')
        self._pending[name].append((max(int(arrival_ns), self.t_ns), channel, float(value)))

    def step(self, *, current: tuple[float, float] | None = None) -> None:
        """Integrate every vehicle over ``[t_ns, t_ns + dt_ns)``, each command held from its
        arrival; commands that arrive later stay pending. ``current``: as
        :meth:`auv_sim.model.Plant.step`."""
        plant = self.plant
        t0 = self.t_ns
        t1 = t0 + self.dt_ns
        for name, pending in self._pending.items():
            held = self.held[name]
            if not pending:
                plant.advance(name, held, plant.dt, current=current)
                continue
            pending.sort(key=lambda c: c[0])        # stable: equal arrivals keep order
            t = t0
            later = []
            for arrival, channel, value in pending:
                if arrival >= t1:
                    later.append((arrival, channel, value))
                    continue
                if arrival > t:
                    plant.advance(name, held, (arrival - t) / 1e9, current=current)
                    t = arrival
                held[channel] = value
            if t == t0:
                plant.advance(name, held, plant.dt, current=current)
            elif t < t1:
                plant.advance(name, held, (t1 - t) / 1e9, current=current)
            self._pending[name] = later
        plant.k += 1
        self.t_ns = t1


class LatencyStats:
    """Latencies in bins of ``resolution`` s from 0 to ``limit`` s (one more bin above).

    Parameters
    ----------
    late_after : float
        A latency above it counts as late (s; the free run's bound is one step, dt).
    resolution : float, optional
        Bin width, s (default 0.1 ms): quantiles are the upper edge of their bin.
    limit : float, optional
        s; latencies above it share the last bin (the maximum stays exact).
    """

    def __init__(self, late_after: float, *, resolution: float = 1e-4,
                 limit: float = 2.0) -> None:
        for what, value in (('late_after', late_after), ('resolution', resolution),
                            ('limit', limit)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0:
                raise FreeRunningError(f'{what} must be a finite number > 0 s, got {value!r}')
        self.late_after = float(late_after)
        self.resolution = float(resolution)
        self.bins = [0] * (int(math.ceil(limit / resolution)) + 1)
        self.count = 0
        self.late = 0
        self.late_samples = 0
        self._late_stamps: dict[int, None] = {}
        self.max = -math.inf
        self.min = math.inf

    #: Late stamps remembered to count each sample once (its commands come together).
    RECENT = 64

    def add(self, latency: float, stamp: int | None = None) -> None:
        """One latency, s, of a command stamped ``stamp`` (ns; the sample it answers). A
        negative one (the stamp's clock ahead of the plant's, across hosts) is binned as
        0; ``min`` keeps it. A late one also counts its sample in ``late_samples``, once
        however many of its commands are late."""
        self.count += 1
        self.max = max(self.max, latency)
        self.min = min(self.min, latency)
        if latency > self.late_after:
            self.late += 1
            if stamp is not None and stamp not in self._late_stamps:
                self.late_samples += 1
                self._late_stamps[stamp] = None
                if len(self._late_stamps) > self.RECENT:
                    del self._late_stamps[next(iter(self._late_stamps))]
        i = int(latency / self.resolution) if latency > 0 else 0
        self.bins[min(i, len(self.bins) - 1)] += 1

    def quantile(self, q: float) -> float | None:
        """The smallest bin edge below which at least ``q`` of the latencies lie (the
        maximum when that is smaller); None with none."""
        if not 0.0 <= q <= 1.0:
            raise FreeRunningError(f'quantile must be in [0, 1], got {q!r}')
        if not self.count:
            return None
        need = q * self.count
        seen = 0
        for i, n in enumerate(self.bins):
            seen += n
            if n and seen >= need:
                if i == len(self.bins) - 1:     # above the limit: the maximum bounds it
                    return self.max
                return min((i + 1) * self.resolution, self.max)
        return self.max

    def summary(self) -> dict:
        """``count``, ``late`` (above ``late_after``), ``late_samples`` (the samples with a
        late command), ``p50``, ``p99``, ``max``, ``min`` (s; None with no latency)."""
        empty = not self.count
        return {'count': self.count, 'late': self.late, 'late_samples': self.late_samples,
                'late_after': self.late_after,
                'p50': self.quantile(0.5), 'p99': self.quantile(0.99),
                'max': None if empty else self.max, 'min': None if empty else self.min}
