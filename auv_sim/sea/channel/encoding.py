"""The broadcast as the modem carries it: DCCL-like encoding of the leader's velocity.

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
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from collections.abc import Mapping

import numpy as np

from auv_sim.sea.channel.keys import _check_keys, _fail, _number, _Where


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
        return dccl_index(float(value), self.min, self.max, self.resolution)

    def _value(self, index: int) -> float:
        return dccl_value(index, self.min, self.resolution)


def dccl_index(value: float, fmin: float, fmax: float, resolution: float) -> int:
    """The encoded index of a bounded field: clamped to [fmin, fmax], rounded half up
    (DCCL 4) at ``resolution``. A plain scalar function (``auv_sim.batch`` compiles it)."""
    inv = 1.0 / resolution
    clamped = min(max(value, fmin), fmax)
    return math.floor(clamped * inv + 0.5) - math.floor(fmin * inv + 0.5)


def dccl_value(index: int, fmin: float, resolution: float) -> float:
    """The value an index decodes to (inverse of :func:`dccl_index` on the grid)."""
    inv = 1.0 / resolution
    return (index + math.floor(fmin * inv + 0.5)) / inv


@dataclass(frozen=True)
class DecodedBroadcast:
    """What a follower reads from a frame.

    Attributes
    ----------
    velocity : ndarray
        Quantised [u (m/s), v (m/s), r (rad/s)]. Shape (3,).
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
        """Validate an ``encoding:`` mapping (keys of :meth:`.ChannelConfig.from_mapping`)."""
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
