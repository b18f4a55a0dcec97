"""The link's configuration: ``channel:`` (ideal or acoustic), the modem presets, the
loss models, validated key by key."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from auv_sim.sea.channel.encoding import EncodingConfig
from auv_sim.sea.channel.keys import _check_keys, _fail, _number, _Where
from auv_sim.validation import MISSING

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
            The scenario's key context (:func:`auv_sim.validation.key_context`), which names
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
