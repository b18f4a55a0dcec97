"""Acoustic channel model of the leader-velocity link (pure, no ROS).

The leader broadcasts its body velocity nu = [u, v, r] (Fossen's symbols: surge m/s, sway m/s,
yaw rate rad/s) whenever its trigger fires. With ``kind: ideal`` every broadcast reaches every
follower one step later, unquantised and never lost (the thesis's link). With
``kind: acoustic`` it goes through a half-duplex acoustic modem:

Encoding (DCCL-like)
    Each of u, v, r is a DCCL bounded numeric field of ``ceil(log2((max - min) / res + 1))``
    bits, preceded by DCCL's one-byte identifier (``id << 1``, ids < 128) and followed by a
    sample-time tag of ``time_tag_bits`` bits; the message is padded with zero bits to whole
    bytes. Bits are packed least significant first and bytes written little end first, as
    DCCL's Bitset does (GobySoft/dccl ``src/doc/markdown/page04_codecs.md``). The defaults give
    10 + 8 + 11 = 29 bits of velocity, 8 + 29 + 8 = 45 bits -> 6 bytes (5 without the tag).

    Rounding follows DCCL 4 (``src/common.h``: ``round(d) = floor(d + 0.5)``,
    ``quantize(x, res) = round(x / res) * res``): round half *up* (toward +inf), so at 0.01
    ``0.125 -> 0.13`` and ``-0.125 -> -0.12``; not half away from zero, not half to even (the
    half-to-even ``unbiased_round`` was DCCL 2's). One deliberate difference: DCCL's
    non-strict encoder sends an out-of-range value as all-zero bits, which a required field
    decodes as ``min`` (3.1 m/s would arrive as -3 m/s); here the value is clamped to
    ``[min, max]`` first, as a sender using DCCL would do before encoding.

    The time tag holds ``round(t / time_tag_resolution) mod 2**time_tag_bits`` of the sample
    time t (defaults 0.1 s, 8 bits: wraps every 25.6 s, longer than any latency the link can
    produce within 2000 m even at 80 bps: two air times + range / c + processing ~ 8 s);
    :meth:`EncodingConfig.tag_time` unwraps it against the reception time.

Timing (the definition used)
    A broadcast offered at step k (time t, leader position p_l given with the offer and frozen
    from then on) starts transmitting at ``t_tx = t`` if the modem is free, else when the
    current transmission ends (queue of one, below). A whole frame is on air whatever the
    payload: ``air = frame_bytes * 8 / bit_rate + preamble``. The signal leaves the leader
    from ``t_tx`` (first bit) to ``t_end = t_tx + air`` (last bit); a receiver can decode only
    once the last bit has arrived, then needs ``processing_delay``. This is how the Micro-Modem
    reports a packet: ``$CATXP`` at start and ``$CATXF`` at end of transmission, the received
    ``$CARXD`` after the whole packet (GobySoft/goby3 ``mm_driver.cpp``), and WHOI quote a
    packet duration (rate 6: packet 2.95 s, whole signal 3.25 s). So, for follower f::

        t_arr = t_end + |p_l - p_f(t_arr)| / sound_speed + processing_delay

    In discrete time (steps k' with times t_k') the packet is resolved at the first step
    k' whose time satisfies ``t_k' >= t_end + |p_l - p_f(t_k')| / c + processing_delay``
    (with the follower position *at that step*, given to :meth:`AcousticLink.step`; a 1e-9 s
    tolerance absorbs float rounding of ``k * dt``). At that step it is delivered, or lost:
    beyond ``max_range`` (range at that step) or by the loss draw. Ranges are Euclidean in
    the plane (or in 3-D if positions have three components).

    The leader position is the one given with the offer: a queued broadcast keeps its offer
    position (the leader moves at most ~2 m/s x one air time, a few ms of delay).

Half-duplex
    One transmission at a time. A broadcast offered while the modem is busy waits in a queue
    of one and starts exactly when the modem frees (continuous time, not the next step); a
    newer offer replaces a queued one (newest velocity wins; the old one counts as
    superseded).

Loss and the draw order
    ``none``: no draws. ``bernoulli``: each follower loses each packet independently with
    probability p. ``gilbert_elliott``: a two-state (good/bad) Markov chain per follower, all
    starting good; before each packet the state moves (good -> bad with p_good_to_bad, bad ->
    good with p_bad_to_good), then the packet is lost with loss_good or loss_bad. Every draw is
    a ``Generator.random()`` double from the one generator of the run, taken when a packet
    *starts transmitting* (so in the order packets are sent), followers in name order:
    bernoulli draws ``rng.random(n_followers)`` (lost where ``< p``); Gilbert-Elliott draws
    ``rng.random((n_followers, 2))``, column 0 the transition (moves where ``< p`` of the
    current state), column 1 the loss (where ``< loss`` of the new state). Draws are made for
    every follower, in range or not, so the stream depends only on the number of packets sent.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from auv_sim.scenario import (MISSING, ScenarioError, check_integer, check_mapping,
                              check_number, key_context)

#: Tolerance of time comparisons (s): ``k * dt`` and sums of air times are not exact floats.
TIME_EPS = 1e-9


class ChannelError(ScenarioError):
    """A ``channel:`` section is invalid; the message names the key path and value."""


@dataclass(frozen=True)
class _Where:
    """The scenario's key context (file, base or ``--set`` of each key) and the section's
    key path: the checks of :func:`auv_sim.scenario.key_context`, one way of failing."""

    ctx: object
    section: str

    @classmethod
    def of(cls, where: str, source: str | None, ctx) -> '_Where':
        return cls((ctx or key_context(source)).raising(ChannelError), where)

    def key(self, key: str) -> str:
        key = key.rstrip('.')
        return f'{self.section}.{key}' if key and self.section else key or self.section


def _fail(where: _Where, key: str, value, why: str):
    where.ctx.fail(where.key(key), value, why)


#: Modem presets: bit rate (bps), frame (bytes), preamble (s) and where the figures come from.
MODEM_PRESETS: dict[str, dict] = {
    'micromodem_rate0': {
        'bit_rate': 80.0, 'frame_bytes': 32, 'preamble': 0.0,
        'source': 'WHOI Micro-Modem FSK rate 0: 1 frame x 32 bytes (GobySoft/goby3 '
                  'mm_driver.cpp PACKET_SIZE[0]), about 80 bps: 3.2 s on air',
    },
    'modem_500': {
        'bit_rate': 500.0, 'frame_bytes': 32, 'preamble': 0.0,
        'source': 'Micro-Modem PSK rate 6 class: 490 bps with 32-byte frames '
                  '(acomms.whoi.edu/micro-modem); one frame per broadcast: 0.512 s on air',
    },
    'modem_5000': {
        'bit_rate': 5000.0, 'frame_bytes': 256, 'preamble': 0.0,
        'source': 'Micro-Modem PSK rate 5: 256-byte frames (goby3 mm_driver.cpp '
                  'PACKET_SIZE[5]), about 5000 bps; one frame per broadcast: 0.4096 s on air',
    },
}


def _number(where: _Where, key, value, *, low=None, high=None, low_open=False,
            integer=False):
    if integer:
        check_integer(where.ctx, where.key(key), value, low=low or 0)
        if high is not None and value > high:
            _fail(where, key, value, f'must be <= {high}')
        return int(value)
    return check_number(where.ctx, where.key(key), value, low=low, high=high,
                        low_open=low_open)


def _check_keys(where: _Where, prefix, mapping, allowed):
    check_mapping(where.ctx, where.key(prefix), mapping, tuple(allowed))


@dataclass(frozen=True)
class FieldBounds:
    """A DCCL bounded numeric field: ``min <= x <= max`` at ``resolution`` (same unit as x)."""

    min: float
    max: float
    resolution: float

    @cached_property
    def bits(self) -> int:
        """``ceil(log2((max - min) / resolution + 1))`` (DCCL's size of a required field)."""
        return math.ceil(math.log2(self.n_values))

    @cached_property
    def n_values(self) -> int:
        return round((self.max - self.min) / self.resolution) + 1

    def _index(self, value: float) -> int:
        inv = 1.0 / self.resolution
        clamped = min(max(float(value), self.min), self.max)
        return math.floor(clamped * inv + 0.5) - math.floor(self.min * inv + 0.5)

    def _value(self, index: int) -> float:
        inv = 1.0 / self.resolution
        return (index + math.floor(self.min * inv + 0.5)) / inv


@dataclass(frozen=True)
class DecodedBroadcast:
    """What a follower reads from a frame.

    Attributes
    ----------
    velocity : ndarray, shape (3,)
        Quantised [u (m/s), v (m/s), r (rad/s)].
    id : int
        DCCL message id.
    tag : int
        Sample-time tag, ``round(t / time_tag_resolution) mod 2**time_tag_bits``.
    """

    velocity: np.ndarray
    id: int
    tag: int


_FIELD_DEFAULTS = {'u': (-3.0, 3.0, 0.01), 'v': (-1.0, 1.0, 0.01), 'r': (-1.0, 1.0, 0.001)}


@dataclass(frozen=True)
class EncodingConfig:
    """How a broadcast is packed (see the module docstring for the bit layout)."""

    u: FieldBounds = FieldBounds(*_FIELD_DEFAULTS['u'])
    v: FieldBounds = FieldBounds(*_FIELD_DEFAULTS['v'])
    r: FieldBounds = FieldBounds(*_FIELD_DEFAULTS['r'])
    id: int = 124
    time_tag_bits: int = 8
    time_tag_resolution: float = 0.1

    @classmethod
    def from_mapping(cls, mapping: Mapping, *, where: str = 'channel',
                     prefix: str = 'encoding.', source: str | None = None,
                     ctx=None) -> EncodingConfig:
        """Validate an ``encoding:`` mapping (keys of :meth:`ChannelConfig.from_mapping`)."""
        where = where if isinstance(where, _Where) else _Where.of(where, source, ctx)
        _check_keys(where, prefix, mapping,
                    ('u', 'v', 'r', 'id', 'time_tag_bits', 'time_tag_resolution'))
        kw = {}
        for name, (lo, hi, res) in _FIELD_DEFAULTS.items():
            sub = mapping.get(name, {})
            p = f'{prefix}{name}.'
            _check_keys(where, p, sub, ('min', 'max', 'resolution'))
            fmin = _number(where, p + 'min', sub.get('min', lo))
            fmax = _number(where, p + 'max', sub.get('max', hi))
            fres = _number(where, p + 'resolution', sub.get('resolution', res), low=0,
                           low_open=True)
            if fmax <= fmin:
                _fail(where, p + 'max', fmax, f'must be > {p}min = {fmin}')
            # DCCL requires min and max to be exact multiples of the resolution
            for key, val in (('min', fmin), ('max', fmax)):
                if abs(round(val / fres) * fres - val) > 1e-10:
                    _fail(where, p + key, val, f'must be a multiple of {p}resolution = {fres}')
            if (fmax - fmin) / fres > 2.0 ** 52:
                _fail(where, p + 'resolution', fres, 'too fine for the range (over 2**52 values)')
            kw[name] = FieldBounds(fmin, fmax, fres)
        kw['id'] = _number(where, prefix + 'id', mapping.get('id', 124), low=0, high=127,
                           integer=True)
        kw['time_tag_bits'] = _number(where, prefix + 'time_tag_bits',
                                      mapping.get('time_tag_bits', 8), low=0, high=32,
                                      integer=True)
        kw['time_tag_resolution'] = _number(where, prefix + 'time_tag_resolution',
                                            mapping.get('time_tag_resolution', 0.1), low=0,
                                            low_open=True)
        return cls(**kw)

    @property
    def fields(self) -> tuple[FieldBounds, FieldBounds, FieldBounds]:
        return (self.u, self.v, self.r)

    @cached_property
    def velocity_bits(self) -> int:
        """Bits of u, v and r together (29 with the defaults)."""
        return sum(f.bits for f in self.fields)

    @cached_property
    def payload_bits(self) -> int:
        """Id byte + velocity + time tag, before padding (bits)."""
        return 8 + self.velocity_bits + self.time_tag_bits

    @cached_property
    def payload_bytes(self) -> int:
        """The encoded message, padded to whole bytes (6 with the defaults)."""
        return -(-self.payload_bits // 8)

    def quantise(self, velocity) -> np.ndarray:
        """Clamp and round [u, v, r] as the encoder does; shape (3,), units of the input."""
        nu = _velocity(velocity)
        return np.array([f._value(f._index(x)) for f, x in zip(self.fields, nu)])

    def tag(self, sample_time: float) -> int:
        """Time tag of a sample time t (s)."""
        ticks = math.floor(sample_time / self.time_tag_resolution + 0.5)
        return ticks % (1 << self.time_tag_bits) if self.time_tag_bits else 0

    def tag_time(self, tag: int, receive_time: float) -> float:
        """The latest tagged time <= ``receive_time`` (s) whose tag is ``tag``."""
        if not self.time_tag_bits:
            raise ValueError('time_tag_bits is 0: the frame carries no time tag')
        period = 1 << self.time_tag_bits
        now = math.floor(receive_time / self.time_tag_resolution + 0.5)
        return (now - ((now - tag) % period)) * self.time_tag_resolution

    def encode(self, velocity, sample_time: float) -> bytes:
        """Pack ``velocity`` [u, v, r] sampled at ``sample_time`` (s) into
        :attr:`payload_bytes` bytes."""
        nu = _velocity(velocity)
        word = self.id << 1   # DCCL one-byte id: low bit 0 marks the one-byte form
        shift = 8
        for f, x in zip(self.fields, nu):
            word |= f._index(x) << shift
            shift += f.bits
        word |= self.tag(sample_time) << shift
        return word.to_bytes(self.payload_bytes, 'little')

    def decode(self, frame: bytes) -> DecodedBroadcast:
        """Unpack what :meth:`encode` made (the quantised values)."""
        if len(frame) != self.payload_bytes:
            raise ValueError(f'frame of {len(frame)} bytes, expected {self.payload_bytes}')
        word = int.from_bytes(frame, 'little')
        if word & 1:
            raise ValueError('two-byte DCCL id (low bit set): not this message')
        msg_id = (word >> 1) & 0x7F
        shift = 8
        values = []
        for f in self.fields:
            index = (word >> shift) & ((1 << f.bits) - 1)
            if index >= f.n_values:
                raise ValueError(f'field index {index} beyond {f.n_values - 1}')
            values.append(f._value(index))
            shift += f.bits
        tag = (word >> shift) & ((1 << self.time_tag_bits) - 1)
        return DecodedBroadcast(np.array(values), msg_id, tag)


def _velocity(velocity) -> np.ndarray:
    nu = np.array(velocity, dtype=float)
    if nu.shape != (3,):
        raise ValueError(f'velocity must be [u, v, r] of shape (3,), got shape {nu.shape}')
    if not all(map(math.isfinite, nu.tolist())):
        raise ValueError(f'velocity must be finite, got {nu.tolist()}')
    return nu


_LOSS_KEYS = {
    'none': (),
    'bernoulli': ('p',),
    'gilbert_elliott': ('p_good_to_bad', 'p_bad_to_good', 'loss_good', 'loss_bad'),
}


@dataclass(frozen=True)
class LossConfig:
    """Packet loss per follower (probabilities per packet, in [0, 1])."""

    model: str = 'none'
    p: float = 0.0
    p_good_to_bad: float = 0.0
    p_bad_to_good: float = 1.0
    loss_good: float = 0.0
    loss_bad: float = 1.0

    @classmethod
    def from_mapping(cls, mapping: Mapping, *, where: str = 'channel',
                     prefix: str = 'loss.', source: str | None = None,
                     ctx=None) -> LossConfig:
        """Validate a ``loss:`` mapping (keys of :meth:`ChannelConfig.from_mapping`)."""
        where = where if isinstance(where, _Where) else _Where.of(where, source, ctx)
        _check_keys(where, prefix, mapping, ('model', *dict.fromkeys(
            k for keys in _LOSS_KEYS.values() for k in keys)))
        model = mapping.get('model', 'none')
        if model not in _LOSS_KEYS:
            _fail(where, prefix + 'model', model, f'must be one of {", ".join(_LOSS_KEYS)}')
        kw = {'model': model}
        for key in mapping:
            if key != 'model' and key not in _LOSS_KEYS[model]:
                _fail(where, prefix + key, mapping[key], f'not a parameter of model {model!r}')
        if model == 'bernoulli' and 'p' not in mapping:
            _fail(where, prefix + 'p', MISSING, 'required by model bernoulli')
        if model == 'gilbert_elliott':
            for key in ('p_good_to_bad', 'p_bad_to_good'):
                if key not in mapping:
                    _fail(where, prefix + key, MISSING, 'required by model gilbert_elliott')
        for key in _LOSS_KEYS[model]:
            if key in mapping:
                kw[key] = _number(where, prefix + key, mapping[key], low=0, high=1)
        cfg = cls(**kw)
        if model == 'gilbert_elliott' and cfg.p_good_to_bad + cfg.p_bad_to_good == 0:
            _fail(where, prefix + 'p_bad_to_good', cfg.p_bad_to_good,
                  'p_good_to_bad and p_bad_to_good both 0: the chain never moves')
        return cfg

    @property
    def stationary_loss(self) -> float:
        """Long-run loss rate: p, or pi_g loss_good + pi_b loss_bad with
        pi_b = p_gb / (p_gb + p_bg)."""
        if self.model == 'none':
            return 0.0
        if self.model == 'bernoulli':
            return self.p
        pi_bad = self.p_good_to_bad / (self.p_good_to_bad + self.p_bad_to_good)
        return (1 - pi_bad) * self.loss_good + pi_bad * self.loss_bad


_TOP_KEYS = ('kind', 'modem', 'bit_rate', 'frame_bytes', 'preamble', 'processing_delay',
             'sound_speed', 'max_range', 'encoding', 'loss', 'seed')


@dataclass(frozen=True)
class ChannelConfig:
    """The ``channel:`` section.

    Attributes
    ----------
    kind : str
        ``ideal`` (next step, unquantised, lossless, no draws: every other key is then
        ignored) or ``acoustic``.
    modem : str or None
        Preset name (:data:`MODEM_PRESETS`) giving bit_rate, frame_bytes and preamble; keys
        given explicitly override the preset.
    bit_rate : float
        Modem bit rate (bit/s).
    frame_bytes : int
        Bytes of the frame on air (a whole frame is sent whatever the payload).
    preamble : float
        Extra time on air per frame (s).
    processing_delay, sound_speed, max_range : float
        s, m/s, m.
    encoding : EncodingConfig
    loss : LossConfig
    seed : int
        Seed of the run's generator (``np.random.default_rng(seed)``).
    """

    kind: str = 'ideal'
    modem: str | None = None
    bit_rate: float = 80.0
    frame_bytes: int = 32
    preamble: float = 0.0
    processing_delay: float = 0.3
    sound_speed: float = 1500.0
    max_range: float = 2000.0
    encoding: EncodingConfig = field(default_factory=EncodingConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    seed: int = 0

    @classmethod
    def from_mapping(cls, mapping: Mapping | None, *, where: str = 'channel',
                     source: str | None = None, ctx=None) -> ChannelConfig:
        """Validate every key of a ``channel:`` mapping.

        Parameters
        ----------
        mapping : mapping or None
            None: the ideal link.
        where : str
            Key path of the section in messages (``channel`` -> ``channel.loss.p``).
        source : str, optional
            File (or ``--set``) the section came from, to start each message with.
        ctx : optional
            The scenario's key context (:func:`auv_sim.scenario.key_context`), which names
            the file, base or ``--set`` of each key; replaces ``source``.

        Raises
        ------
        ChannelError
            Naming the origin, the key path and the value.
        """
        where = _Where.of(where, source, ctx)
        if mapping is None:
            mapping = {}
        _check_keys(where, '', mapping, _TOP_KEYS)
        kind = mapping.get('kind', 'ideal')
        if kind not in ('ideal', 'acoustic'):
            _fail(where, 'kind', kind, 'must be ideal or acoustic')
        kw: dict = {'kind': kind}
        modem = mapping.get('modem')
        base = dict(MODEM_PRESETS['micromodem_rate0'])
        if modem is not None:
            if modem not in MODEM_PRESETS:
                _fail(where, 'modem', modem, f'no such preset (presets: '
                      f'{", ".join(MODEM_PRESETS)})')
            base = dict(MODEM_PRESETS[modem])
            kw['modem'] = modem
        kw['bit_rate'] = _number(where, 'bit_rate', mapping.get('bit_rate', base['bit_rate']),
                                 low=0, low_open=True)
        kw['frame_bytes'] = _number(where, 'frame_bytes',
                                    mapping.get('frame_bytes', base['frame_bytes']), low=1,
                                    integer=True)
        kw['preamble'] = _number(where, 'preamble', mapping.get('preamble', base['preamble']),
                                 low=0)
        kw['processing_delay'] = _number(where, 'processing_delay',
                                         mapping.get('processing_delay', 0.3), low=0)
        kw['sound_speed'] = _number(where, 'sound_speed', mapping.get('sound_speed', 1500.0),
                                    low=0, low_open=True)
        kw['max_range'] = _number(where, 'max_range', mapping.get('max_range', 2000.0), low=0,
                                  low_open=True)
        kw['encoding'] = EncodingConfig.from_mapping(mapping.get('encoding', {}), where=where)
        kw['loss'] = LossConfig.from_mapping(mapping.get('loss', {}), where=where)
        kw['seed'] = _number(where, 'seed', mapping.get('seed', 0), low=0, integer=True)
        cfg = cls(**kw)
        if cfg.encoding.payload_bytes > cfg.frame_bytes:
            _fail(where, 'frame_bytes', cfg.frame_bytes,
                  f'smaller than the encoded broadcast ({cfg.encoding.payload_bytes} bytes)')
        return cfg

    @property
    def air_time(self) -> float:
        """Time one frame is on air: ``frame_bytes * 8 / bit_rate + preamble`` (s)."""
        return self.frame_bytes * 8 / self.bit_rate + self.preamble

    @property
    def payload_bytes(self) -> int:
        return self.encoding.payload_bytes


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
    velocity : ndarray, shape (3,)
        [u, v, r] as received (quantised for ``acoustic``, as offered for ``ideal``).
    sample_time : float
        Time of the sample (s).
    sent_time : float
        Start of its transmission (s); the sample time for ``ideal``.
    arrival_time : float
        ``t_end + range / c + processing_delay`` with the range at the delivery step (s);
        the delivery step's time for ``ideal``.
    range : float
        |p_l(send) - p_f(delivery step)| (m); nan for ``ideal``.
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


@dataclass
class _Broadcast:
    sample_step: int
    sample_time: float
    velocity: np.ndarray
    leader_position: np.ndarray


@dataclass
class _InFlight:
    broadcast: _Broadcast
    start: float
    end: float
    frame: bytes
    received: np.ndarray
    pending: dict   # follower -> lost by draw (bool), removed when resolved


class AcousticLink:
    """The leader -> followers link, driven step by step.

    Parameters
    ----------
    config : ChannelConfig
    followers : sequence of str
        Follower names; draws go in sorted name order.
    rng : numpy.random.Generator, optional
        The run's generator; ``np.random.default_rng(config.seed)`` when omitted.

    Per step k (time t) the caller calls :meth:`offer` if the trigger fired and :meth:`step`
    with the followers' positions, in either order: nothing offered at step k is delivered
    before step k + 1.
    """

    def __init__(self, config: ChannelConfig, followers: Sequence[str], *,
                 rng: np.random.Generator | None = None):
        if isinstance(followers, str) or len(set(followers)) != len(followers):
            raise ValueError(f'followers must be distinct names, got {followers!r}')
        self.config = config
        self.followers = tuple(sorted(followers))
        self.rng = np.random.default_rng(config.seed) if rng is None else rng
        self._ideal = config.kind == 'ideal'
        self._busy_until = -math.inf
        self._queued: _Broadcast | None = None
        self._in_flight: list[_InFlight] = []
        self._ideal_pending: list[_Broadcast] = []
        self._bad = dict.fromkeys(self.followers, False)   # Gilbert-Elliott state per link
        self._held_sample_time = dict.fromkeys(self.followers, math.nan)
        self.offered = 0
        self.superseded = 0
        self.transmissions: list[Transmission] = []
        self.losses: list[Loss] = []
        self.delivered = dict.fromkeys(self.followers, 0)
        self.lost = dict.fromkeys(self.followers, 0)
        self.lost_range = dict.fromkeys(self.followers, 0)

    # -- sending ---------------------------------------------------------------------------
    def offer(self, k: int, t: float, velocity, leader_position) -> str:
        """The trigger fired at step ``k`` (time ``t``, s) with ``velocity`` [u, v, r] and
        the leader's position (x, y) or (x, y, z) in m (a position, not the pose eta).

        Returns ``'sent'`` (transmission starts at t), ``'queued'`` or ``'replaced'`` (it
        took the queue's place; the old one is superseded).
        """
        b = _Broadcast(int(k), float(t), _velocity(velocity), _position(leader_position))
        self.offered += 1
        if self._ideal:
            self._ideal_pending.append(b)
            self.transmissions.append(Transmission(b.sample_step, b.sample_time, b.sample_time,
                                                   b.sample_time))
            return 'sent'
        self._advance(b.sample_time)
        if self._busy_until <= b.sample_time + TIME_EPS:
            self._start(b, b.sample_time)
            return 'sent'
        if self._queued is not None:
            self.superseded += 1
            self._queued = b
            return 'replaced'
        self._queued = b
        return 'queued'

    def _advance(self, t: float) -> None:
        if self._queued is not None and self._busy_until <= t + TIME_EPS:
            b, self._queued = self._queued, None
            self._start(b, self._busy_until)

    def _start(self, b: _Broadcast, start: float) -> None:
        cfg = self.config
        end = start + cfg.air_time
        self._busy_until = end
        n = len(self.followers)
        model = cfg.loss.model
        if model == 'bernoulli':
            lost = self.rng.random(n) < cfg.loss.p
        elif model == 'gilbert_elliott':
            u = self.rng.random((n, 2))
            lost = np.zeros(n, dtype=bool)
            for i, name in enumerate(self.followers):
                bad = self._bad[name]
                if u[i, 0] < (cfg.loss.p_bad_to_good if bad else cfg.loss.p_good_to_bad):
                    bad = not bad
                self._bad[name] = bad
                lost[i] = u[i, 1] < (cfg.loss.loss_bad if bad else cfg.loss.loss_good)
        else:
            lost = np.zeros(n, dtype=bool)
        frame = cfg.encoding.encode(b.velocity, b.sample_time)
        # every follower decodes the same frame: decode once
        received = cfg.encoding.decode(frame).velocity
        self._in_flight.append(_InFlight(b, start, end, frame, received,
                                         dict(zip(self.followers, lost.tolist()))))
        self.transmissions.append(Transmission(b.sample_step, b.sample_time, start, end))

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
                for name in self.followers:
                    out.append(Delivery(name, k, b.sample_step, b.velocity.copy(),
                                        b.sample_time, b.sample_time, float(t), math.nan))
                    self._receive(name, b)
            self._ideal_pending = keep
            return out
        self._advance(t)
        if not self._in_flight:
            return out
        if follower_positions is None or any(n not in follower_positions
                                             for n in self.followers):
            raise ValueError(f'step {k}: positions needed for every follower '
                             f'{self.followers}, got {follower_positions!r}')
        pos = {n: tuple(_position(follower_positions[n]).tolist()) for n in self.followers}
        cfg = self.config
        for flight in self._in_flight:
            b = flight.broadcast
            p_l = tuple(b.leader_position.tolist())
            for name in list(flight.pending):
                if len(pos[name]) != len(p_l):
                    raise ValueError(f'step {k}: follower {name!r} position {pos[name]} and '
                                     f'leader position {p_l} differ in dimension')
                rng_m = math.dist(p_l, pos[name])
                arrival = flight.end + rng_m / cfg.sound_speed + cfg.processing_delay
                if t + TIME_EPS < arrival:
                    continue
                lost_by_draw = flight.pending.pop(name)
                if rng_m > cfg.max_range:
                    self.lost[name] += 1
                    self.lost_range[name] += 1
                    self.losses.append(Loss(name, k, b.sample_step, 'range'))
                elif lost_by_draw:
                    self.lost[name] += 1
                    self.losses.append(Loss(name, k, b.sample_step, 'random'))
                else:
                    out.append(Delivery(name, k, b.sample_step, flight.received.copy(),
                                        b.sample_time, flight.start, arrival, rng_m))
                    self._receive(name, b)
        self._in_flight = [f for f in self._in_flight if f.pending]
        return out

    def _receive(self, name: str, b: _Broadcast) -> None:
        self.delivered[name] += 1
        held = self._held_sample_time[name]
        if math.isnan(held) or b.sample_time > held:
            self._held_sample_time[name] = b.sample_time

    # -- reporting -------------------------------------------------------------------------
    def held_age(self, t: float) -> dict[str, float]:
        """Age (s) at time t of the newest velocity each follower holds; nan before its
        first delivery."""
        return {n: t - s for n, s in self._held_sample_time.items()}

    def counters(self, t: float) -> ChannelCounters:
        """Counts as of the last :meth:`offer` / :meth:`step`; busy time up to ``t`` (s)."""
        sent = len(self.transmissions)
        busy = sum(max(0.0, min(x.end, t) - x.start) for x in self.transmissions)
        in_flight = dict.fromkeys(self.followers, 0)
        for f in self._in_flight:
            for name in f.pending:
                in_flight[name] += 1
        for b in self._ideal_pending:
            for name in self.followers:
                in_flight[name] += 1
        wire = not self._ideal
        return ChannelCounters(
            offered=self.offered, sent=sent, superseded=self.superseded,
            queued=int(self._queued is not None), delivered=dict(self.delivered),
            lost=dict(self.lost), lost_range=dict(self.lost_range), in_flight=in_flight,
            payload_bytes=sent * self.config.payload_bytes if wire else 0,
            air_time_bytes=sent * self.config.frame_bytes if wire else 0,
            busy_time=busy if wire else 0.0)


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
