"""The leader -> followers link as an object: :class:`.AcousticLink` (the engine's and the
``acoustic_channel`` node's), on the functions of :mod:`auv_sim.sea.channel.kernels`; what it
reports (deliveries, losses, frames, counters)."""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from auv_sim.sea.channel.config import ChannelConfig, LossConfig
from auv_sim.sea.channel.encoding import _velocity
from auv_sim.sea.channel.kernels import (C_DELIVERED, C_LOST, C_LOST_RANGE, E_LOST,
                                         E_LOST_RANGE, FR_END, FR_R, FR_SIZE, FR_START, FR_T,
                                         FR_U, FR_X, LF_BUSY, LF_SIZE, LI_NF, LI_OFFERED,
                                         LI_OPEN, LI_QSTEP, LI_SENT, LI_SIZE, LI_SUPERSEDED,
                                         LOSS_CODES, P_DONE, draws_per_frame, link_advance,
                                         link_busy_time, link_constants, link_in_flight,
                                         link_offer, link_resolve)


@dataclass(frozen=True)
class Delivery:
    """One broadcast received by one follower.

    Attributes
    ----------
    follower : str
    step : int
        Step at which it is delivered (the follower uses it from this step on).
    sample_step : int
        Step at which the trigger offered it.
    velocity : ndarray
        [u, v, r] as received (quantised for ``acoustic``, as offered for ``ideal``).
        Shape (3,).
    sample_time : float
        Time of the sample (s).
    sent_time : float
        Start of its transmission (s); the sample time for ``ideal``.
    arrival_time : float
        ``t_end + range / c + processing_delay`` with the range at the delivery step (s);
        the delivery step's time for ``ideal``.
    range : float
        ``|p_l(send) - p_f(delivery step)|`` (m); nan for ``ideal``.
    """

    follower: str
    step: int
    sample_step: int
    velocity: np.ndarray
    sample_time: float
    sent_time: float
    arrival_time: float
    range: float


@dataclass(frozen=True)
class Loss:
    """A broadcast one follower did not get: ``reason`` is ``random`` or ``range``."""

    follower: str
    step: int
    sample_step: int
    reason: str


@dataclass(frozen=True)
class Transmission:
    """One frame on air (times in s)."""

    sample_step: int
    sample_time: float
    start: float
    end: float


@dataclass(frozen=True)
class ChannelCounters:
    """Counts of a link; ``offered == sent + superseded + queued``.

    ``payload_bytes`` is sent x encoded size, ``air_time_bytes`` sent x frame size (both 0 for
    ``ideal``, which has no modem); ``busy_time`` the time on air up to the time asked (s).
    Per-follower counts are dicts keyed by follower name.
    """

    offered: int
    sent: int
    superseded: int
    queued: int
    delivered: dict
    lost: dict
    lost_range: dict
    in_flight: dict
    payload_bytes: int
    air_time_bytes: int
    busy_time: float

    @classmethod
    def of(cls, config: 'ChannelConfig', *, offered: int, sent: int, superseded: int,
           queued: int, delivered: dict, lost: dict, lost_range: dict, in_flight: dict,
           busy_time: float) -> 'ChannelCounters':
        """The counters of a link of ``config`` from its counts; the byte figures (and, for
        ``ideal``, the busy time) follow from the configuration."""
        wire = config.kind != 'ideal'
        return cls(offered=int(offered), sent=int(sent), superseded=int(superseded),
                   queued=int(queued), delivered=delivered, lost=lost, lost_range=lost_range,
                   in_flight=in_flight,
                   payload_bytes=int(sent) * config.payload_bytes if wire else 0,
                   air_time_bytes=int(sent) * config.frame_bytes if wire else 0,
                   busy_time=float(busy_time) if wire else 0.0)


def link_counters(config: 'ChannelConfig', followers: Sequence[str], si, cnt, in_flight,
                  busy: float) -> 'ChannelCounters':
    """:class:`ChannelCounters` of a link's state (``followers`` in sorted order,
    ``in_flight`` a count per follower, ``busy`` from :func:`.link_busy_time`)."""
    return ChannelCounters.of(
        config, offered=si[LI_OFFERED], sent=si[LI_SENT], superseded=si[LI_SUPERSEDED],
        queued=si[LI_QSTEP] >= 0,
        delivered={n: int(cnt[3 * i + C_DELIVERED]) for i, n in enumerate(followers)},
        lost={n: int(cnt[3 * i + C_LOST]) for i, n in enumerate(followers)},
        lost_range={n: int(cnt[3 * i + C_LOST_RANGE]) for i, n in enumerate(followers)},
        in_flight={n: int(x) for n, x in zip(followers, in_flight)}, busy_time=busy)


class _Draws:
    """The loss uniforms as :func:`link_start` indexes them, drawn from the generator when
    a frame first asks for one: ``rng.random(w)`` at the frame's start, as documented."""

    def __init__(self, rng: np.random.Generator, w: int):
        self.rng, self.w, self.buf = rng, w, []

    def __getitem__(self, index: int) -> float:
        while index >= len(self.buf):
            self.buf.extend(self.rng.random(self.w).tolist())
        return self.buf[index]


@dataclass
class _Broadcast:
    sample_step: int
    sample_time: float
    velocity: np.ndarray
    leader_position: np.ndarray


class AcousticLink:
    """The leader -> followers link, driven step by step.

    Per step k (time t) the caller calls :meth:`offer` if the trigger fired and :meth:`step`
    with the followers' positions, in either order: nothing offered at step k is delivered
    before step k + 1.

    The acoustic link's timing, queue and losses are the plain functions of
    :mod:`auv_sim.sea.channel.kernels` (:func:`.link_offer`, :func:`.link_advance`,
    :func:`.link_resolve`) on flat state; this class feeds them, encodes the frames and
    reports.

    Parameters
    ----------
    config : ChannelConfig
    followers : sequence of str
        Follower names; draws go in sorted name order.
    rng : numpy.random.Generator, optional
        The run's generator; ``np.random.default_rng(config.seed)`` when omitted.
    """

    def __init__(self, config: ChannelConfig, followers: Sequence[str], *,
                 rng: np.random.Generator | None = None):
        if isinstance(followers, str) or len(set(followers)) != len(followers):
            raise ValueError(f'followers must be distinct names, got {followers!r}')
        self.config = config
        self.followers = tuple(sorted(followers))
        self.rng = np.random.default_rng(config.seed) if rng is None else rng
        self._ideal = config.kind == 'ideal'
        nf = len(self.followers)
        self._si = [0] * LI_SIZE
        self._si[LI_QSTEP] = -1
        self._si[LI_NF] = nf
        self._sf = [0.0] * LF_SIZE
        self._sf[LF_BUSY] = -math.inf
        self._c = link_constants(config)
        self._fs, self._fr, self._pend = [], [], []
        self._ge = [0] * nf                    # Gilbert-Elliott state per link (1: bad)
        self._cnt = [0] * (3 * nf)
        self._u = _Draws(self.rng, draws_per_frame(LOSS_CODES[config.loss.model], nf))
        self._dims: list[int] = []             # leader position's dimension per frame
        self._queued_dim = 0
        self._received: list[np.ndarray] = []  # each frame's decoded velocity
        self._dim_all = 0          # every frame's leader dimension (0: no frame, None: mixed)
        self._zeros = [0.0] * nf
        self._ev: list[int] = []               # link_resolve's event buffers
        self._evf: list[float] = []
        self._ideal_pending: list[_Broadcast] = []
        self._held_sample_time = dict.fromkeys(self.followers, math.nan)
        self.transmissions: list[Transmission] = []
        self.losses: list[Loss] = []

    @property
    def offered(self) -> int:
        return self._si[LI_OFFERED]

    @property
    def superseded(self) -> int:
        return self._si[LI_SUPERSEDED]

    @property
    def delivered(self) -> dict:
        return {n: self._cnt[3 * i + C_DELIVERED] for i, n in enumerate(self.followers)}

    @property
    def lost(self) -> dict:
        return {n: self._cnt[3 * i + C_LOST] for i, n in enumerate(self.followers)}

    @property
    def lost_range(self) -> dict:
        return {n: self._cnt[3 * i + C_LOST_RANGE] for i, n in enumerate(self.followers)}

    def _room(self, frames: int) -> None:
        """Room in the frame lists for ``frames`` more frames."""
        need = self._si[LI_SENT] + frames - len(self._fs)
        if need > 0:
            self._fs.extend([0] * need)
            self._fr.extend([0.0] * (need * FR_SIZE))
            self._pend.extend([P_DONE] * (need * self._si[LI_NF]))

    def _started(self, before: int) -> None:
        """Frames ``before`` .. sent - 1 have started: encode them, record them."""
        for d in self._dims[before:]:
            self._dim_all = d if self._dim_all in (0, d) else None
        enc = self.config.encoding
        for j in range(before, self._si[LI_SENT]):
            b = j * FR_SIZE
            sample_time = self._fr[b + FR_T]
            frame = enc.encode(self._fr[b + FR_U:b + FR_R + 1], sample_time)
            # every follower decodes the same frame: decode once
            self._received.append(enc.decode(frame).velocity)
            self.transmissions.append(Transmission(self._fs[j], sample_time,
                                                   self._fr[b + FR_START],
                                                   self._fr[b + FR_END]))

    # -- sending ---------------------------------------------------------------------------
    def offer(self, k: int, t: float, velocity, leader_position) -> str:
        """The trigger fired at step ``k`` (time ``t``, s) with ``velocity`` [u, v, r] and
        the leader's position (x, y) or (x, y, z) in m (a position, not the pose eta).

        Returns ``'sent'`` (transmission starts at t), ``'queued'`` or ``'replaced'`` (it
        took the queue's place; the old one is superseded).
        """
        b = _Broadcast(int(k), float(t), _velocity(velocity), _position(leader_position))
        if self._ideal:
            self._si[LI_OFFERED] += 1
            self._si[LI_SENT] += 1
            self._ideal_pending.append(b)
            self.transmissions.append(Transmission(b.sample_step, b.sample_time, b.sample_time,
                                                   b.sample_time))
            return 'sent'
        p = b.leader_position.tolist() + [0.0]
        vu, vv, vr = b.velocity.tolist()
        self._room(2)                # the queued one and this one may both start
        before = self._si[LI_SENT]
        queued_dim = self._queued_dim if self._si[LI_QSTEP] >= 0 else 0
        code = link_offer(self._si, self._sf, self._fs, self._fr, self._pend, self._ge,
                          self._u, self._c, b.sample_step, b.sample_time, vu, vv, vr, p[0],
                          p[1], p[2])
        started = self._si[LI_SENT] - before
        if code == 0:
            self._dims += [queued_dim] * (started - 1) + [len(b.leader_position)]
        else:
            self._dims += [queued_dim] * started
            self._queued_dim = len(b.leader_position)
        self._started(before)
        return ('sent', 'queued', 'replaced')[code]

    # -- receiving -------------------------------------------------------------------------
    def step(self, k: int, t: float, follower_positions: Mapping | None = None
             ) -> list[Delivery]:
        """Deliveries at step ``k`` (time ``t``, s), sorted by sample step then follower.

        ``follower_positions`` maps every follower to its position at this step, (x, y) or
        (x, y, z) in m (not needed for ``ideal``).
        """
        out: list[Delivery] = []
        if self._ideal:
            keep = []
            for b in self._ideal_pending:
                if b.sample_step >= k:
                    keep.append(b)
                    continue
                for i, name in enumerate(self.followers):
                    out.append(Delivery(name, k, b.sample_step, b.velocity.copy(),
                                        b.sample_time, b.sample_time, float(t), math.nan))
                    self._cnt[3 * i + C_DELIVERED] += 1
                    self._receive(name, b.sample_time)
            self._ideal_pending = keep
            return out
        si = self._si
        if si[LI_QSTEP] >= 0:
            self._room(1)            # the queued one may start
        before = si[LI_SENT]
        link_advance(si, self._sf, self._fs, self._fr, self._pend, self._ge, self._u, self._c,
                     float(t))
        if si[LI_SENT] > before:
            self._dims.append(self._queued_dim)
            self._started(before)
        if si[LI_OPEN] == si[LI_SENT]:
            return out
        if follower_positions is None or any(n not in follower_positions
                                             for n in self.followers):
            raise ValueError(f'step {k}: positions needed for every follower '
                             f'{self.followers}, got {follower_positions!r}')
        pos = [_position(follower_positions[n]).tolist() for n in self.followers]
        d0 = self._dim_all
        if d0 == 2 and all(len(p) == 2 for p in pos):
            fx = [p[0] for p in pos]
            fy = [p[1] for p in pos]
            fz = self._zeros
        else:
            if d0 is None or any(len(p) != d0 for p in pos):
                self._check_dims(k, pos)
            fx = [p[0] for p in pos]
            fy = [p[1] for p in pos]
            fz = [p[2] if len(p) > 2 else 0.0 for p in pos]
        nf = si[LI_NF]
        room = nf * (si[LI_SENT] - si[LI_OPEN])
        if len(self._evf) < 2 * room:
            self._ev.extend([0] * (3 * room - len(self._ev)))
            self._evf.extend([0.0] * (2 * room - len(self._evf)))
        ev, evf = self._ev, self._evf
        n = link_resolve(si, self._fr, self._pend, self._cnt, self._c, float(t), fx, fy, fz,
                         ev, evf)
        for e in range(n):
            j, i, what = ev[3 * e:3 * e + 3]
            name, sample_step = self.followers[i], self._fs[j]
            sample_time = self._fr[j * FR_SIZE + FR_T]
            if what == E_LOST_RANGE:
                self.losses.append(Loss(name, k, sample_step, 'range'))
            elif what == E_LOST:
                self.losses.append(Loss(name, k, sample_step, 'random'))
            else:
                out.append(Delivery(name, k, sample_step, self._received[j].copy(),
                                    sample_time, self._fr[j * FR_SIZE + FR_START],
                                    evf[2 * e], evf[2 * e + 1]))
                self._receive(name, sample_time)
        return out

    def _check_dims(self, k: int, pos: list) -> None:
        """A follower waiting for a frame must be in the leader position's dimension."""
        si = self._si
        for j in range(si[LI_OPEN], si[LI_SENT]):
            b = j * FR_SIZE
            for i, name in enumerate(self.followers):
                if self._pend[j * si[LI_NF] + i] != P_DONE and len(pos[i]) != self._dims[j]:
                    p_l = tuple(self._fr[b + FR_X:b + FR_X + self._dims[j]])
                    raise ValueError(f'step {k}: follower {name!r} position {tuple(pos[i])} '
                                     f'and leader position {p_l} differ in dimension')

    def _receive(self, name: str, sample_time: float) -> None:
        held = self._held_sample_time[name]
        if math.isnan(held) or sample_time > held:
            self._held_sample_time[name] = sample_time

    # -- reporting -------------------------------------------------------------------------
    def held_age(self, t: float) -> dict[str, float]:
        """Age (s) at time t of the newest velocity each follower holds; nan before its
        first delivery."""
        return {n: t - s for n, s in self._held_sample_time.items()}

    def counters(self, t: float) -> ChannelCounters:
        """Counts as of the last :meth:`offer` / :meth:`step`; busy time up to ``t`` (s)."""
        if self._ideal:
            in_flight = [len(self._ideal_pending)] * len(self.followers)
            busy = 0.0
        else:
            in_flight = [link_in_flight(self._si, self._pend, i)
                         for i in range(len(self.followers))]
            busy = link_busy_time(self._fr, self._si[LI_SENT], t)
        return link_counters(self.config, self.followers, self._si, self._cnt, in_flight,
                             busy)


def transmissions(config: ChannelConfig, offers, followers: Sequence[str], *, k_end: int,
                  dt: float) -> list[Transmission]:
    """The frames a modem sends for the broadcasts ``offers`` (sample steps, in order) of
    a run that ended at step ``k_end`` (step ``dt`` s).

    A record does not keep them: they are recomputed, since the schedule (half duplex, a
    queue of one, ``air_time`` per frame) depends on the offer times only, never on the loss
    draws, the velocities or the positions.
    """
    link = AcousticLink(replace(config, loss=LossConfig()), followers)
    for k in offers:
        link.offer(int(k), int(k) * dt, (0.0, 0.0, 0.0), (0.0, 0.0))
    # the queue advances by time: to the end, as the run did
    link.step(k_end, k_end * dt, {f: (0.0, 0.0) for f in followers})
    return list(link.transmissions)


def channel_record(config: ChannelConfig, c: ChannelCounters) -> dict:
    """``FormationRecord.channel``: the counters ``c`` of a link (as of the run's end) and
    the figures of its ``config``, as plain types. The engine builds it from its
    :class:`AcousticLink`, the bag reader from the channel node's last status."""
    return {'kind': config.kind, 'modem': config.modem, 'bit_rate': float(config.bit_rate),
            'frame_bytes': int(config.frame_bytes), 'air_time': float(config.air_time),
            'message_bytes': int(config.payload_bytes), 'loss_model': config.loss.model,
            'seed': int(config.seed), 'offered': c.offered, 'sent': c.sent,
            'superseded': c.superseded, 'queued': c.queued,
            'delivered': dict(c.delivered), 'lost': dict(c.lost),
            'lost_range': dict(c.lost_range), 'in_flight': dict(c.in_flight),
            'payload_bytes': int(c.payload_bytes), 'air_time_bytes': int(c.air_time_bytes),
            'busy_time': float(c.busy_time)}


def _position(p) -> np.ndarray:
    a = np.array(p, dtype=float)
    if a.shape not in ((2,), (3,)) or not all(map(math.isfinite, a.tolist())):
        raise ValueError(f'a position is (x, y) or (x, y, z) in m, got {p!r}')
    return a
