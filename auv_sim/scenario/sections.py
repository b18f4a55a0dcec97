"""The scenario's sections validated one by one, and the complete tree of a scenario.

Every check names file, key and value (:class:`auv_sim.validation.KeyContext`); the sea's
sections (``channel:``, ``current:``, ``sensor_noise:``) are validated by their own models'
configs (``auv_sim.sea.channel``, ``auv_sim.sea.current``, ``auv_sim.sea.sensors``).
"""
from __future__ import annotations

import re
import warnings
from dataclasses import fields, replace

from auv_sim.sea.channel import ChannelConfig
from auv_sim.sea.current import CurrentConfig
from auv_sim.scenario.schema import (COMPENSATED_VEHICLES, COMPENSATION_KINDS, DRIFT_WALK,
                                     ActuatorTriggerConfig, CommunicationTriggerConfig,
                                     BROADCAST_AGES, CurrentCompensationConfig, FILTER_KINDS,
                                     GUIDANCE_KINDS, GainsConfig, IlosConfig,
                                     FreeConfig, LimitsConfig, LosConfig, NavigationFilterConfig,
                                     ModelConfig, ReferenceConfig, SIGNALS, Scenario,
                                     ScenarioWarning, VehicleConfig)
from auv_sim.scenario.shapes import expand_shape
from auv_sim.sea.sensors import ODOMETRY_CHANNELS, SensorNoiseConfig
from auv_sim.validation import (MISSING, KeyContext, ScenarioError, check_mapping,
                                check_number, check_string, check_vector)

_TOP_KEYS = ('scenario', 'description', 'dt', 'duration', 'model', 'limits', 'gains',
             'reference', 'vehicles', 'actuator_trigger', 'communication_trigger', 'formation',
             'record_every', 'channel', 'current', 'plant_model', 'sensor_noise',
             'current_compensation', 'navigation_filter', 'markers_period', 'free')
_NORMALIZED = ('a', 'b', 'c', 'd', 'kappa')
_PHYSICAL = ('m11', 'm22', 'm33', 'd11', 'd22', 'd33')
_ACTUATOR_KINDS = ('continuous', 'relative', 'dynamic', 'periodic')
_COMM_KINDS = ('continuous', 'joint', 'dynamic', 'periodic')
_DYNAMIC_KEYS = ('theta', 'decay', 'eta0')
_REFERENCE_KINDS = ('trajectory', 'goal')
_FOLLOWER_RE = re.compile(r'follower_[1-9][0-9]*$')
#: Relative tolerance when comparing the normalized model with the physical one (the
#: thesis prints 3 significant figures).
MODEL_RTOL = 0.01


def model_from_physical(m11: float, m22: float, m33: float,
                        d11: float, d22: float, d33: float) -> ModelConfig:
    """Normalized coefficients (40) from masses and linear dampings (39).

    ``a = d11/m11, b = d22/m22, c = m11/m22, d = d33/m33, kappa = (m11 - m22)/m33``.
    """
    return ModelConfig(a=d11 / m11, b=d22 / m22, c=m11 / m22, d=d33 / m33,
                       kappa=(m11 - m22) / m33)


def _model(ctx: KeyContext, tree) -> ModelConfig:
    m = check_mapping(ctx, 'model', tree, _NORMALIZED + _PHYSICAL)
    normal = [k for k in _NORMALIZED if k in m]
    phys = [k for k in _PHYSICAL if k in m]
    if normal and len(normal) < len(_NORMALIZED):
        missing = next(k for k in _NORMALIZED if k not in m)
        ctx.fail(f'model.{missing}', MISSING,
                 'the normalized form needs all of a, b, c, d, kappa')
    if phys and len(phys) < len(_PHYSICAL):
        missing = next(k for k in _PHYSICAL if k not in m)
        ctx.fail(f'model.{missing}', MISSING,
                 'the physical form needs all of m11, m22, m33, d11, d22, d33')
    if not normal and not phys:
        ctx.fail('model', m, 'give a, b, c, d, kappa or m11, m22, m33, d11, d22, d33')
    physical = None
    if phys:
        p = {k: check_number(ctx, f'model.{k}', m[k], low=0.0, low_open=True) for k in _PHYSICAL}
        physical = model_from_physical(**p)
    if normal:
        vals = {k: check_number(ctx, f'model.{k}', m[k], low=0.0, low_open=True)
                for k in ('a', 'b', 'c', 'd')}
        vals['kappa'] = check_number(ctx, 'model.kappa', m['kappa'])
        model = ModelConfig(**vals)
        if physical is not None:
            bad = []
            for k in _NORMALIZED:
                mine, theirs = getattr(model, k), getattr(physical, k)
                if abs(mine - theirs) > MODEL_RTOL * max(abs(mine), abs(theirs)):
                    bad.append(f'{k} = {mine:g} but the masses/dampings give {theirs:.4g}')
            if bad:
                warnings.warn(
                    f'{ctx.source}: model gives both normalized coefficients and physical '
                    f'masses/dampings and they disagree ({"; ".join(bad)}); using the '
                    'normalized coefficients', ScenarioWarning, stacklevel=4)
        return model
    return physical


def _reference(ctx: KeyContext, tree) -> ReferenceConfig:
    r = check_mapping(ctx, 'reference', tree, ('kind', 'start', 'segments', 'goal'))
    kind = check_string(ctx, 'reference.kind', r.get('kind', MISSING), _REFERENCE_KINDS)
    start = check_vector(ctx, 'reference.start', r.get('start', [0.0, 0.0, 0.0]), 3)
    raw_segments = r.get('segments', [])
    if raw_segments is None:
        raw_segments = []
    if not isinstance(raw_segments, (list, tuple)):
        ctx.fail('reference.segments', raw_segments, 'must be a list of [t_end, u_d, r_d]')
    segments = []
    previous = 0.0
    for i, seg in enumerate(raw_segments):
        key = f'reference.segments[{i}]'
        t_end, u_d, r_d = check_vector(ctx, key, seg, 3)
        if t_end <= previous:
            ctx.fail(f'{key}[0]', seg[0],
                     f'segment end times must be increasing and > 0 (previous: {previous:g})')
        previous = t_end
        segments.append((t_end, u_d, r_d))
    goal_raw = r.get('goal')
    goal = None if goal_raw is None else check_vector(ctx, 'reference.goal', goal_raw, 3)
    if kind == 'trajectory':
        if not segments:
            ctx.fail('reference.segments', raw_segments,
                     'a trajectory needs at least one [t_end, u_d, r_d] segment')
        if goal is not None:
            ctx.fail('reference.goal', goal_raw, 'only for kind goal')
    else:
        if goal is None:
            ctx.fail('reference.goal', MISSING, 'kind goal needs goal: [x, y, psi]')
        if segments:
            ctx.fail('reference.segments', raw_segments, 'only for kind trajectory')
    return ReferenceConfig(kind=kind, start=start, segments=tuple(segments), goal=goal)


def _vehicles(ctx: KeyContext, tree) -> tuple[VehicleConfig, ...]:
    if not isinstance(tree, dict) or not tree:
        ctx.fail('vehicles', tree, 'must be a non-empty mapping of vehicle name to settings')
    names = list(tree)
    for name in names:
        if not isinstance(name, str) or not (
                name in ('auv', 'leader') or _FOLLOWER_RE.match(name)):
            ctx.fail(f'vehicles.{name}', tree[name],
                     'vehicle names are auv (alone), or leader and follower_1, follower_2, ...')
    # by number, not by key order: a tree through sorted JSON or YAML (the nodes' scenario,
    # auv-etc show) puts follower_10 before follower_2
    followers = sorted((n for n in names if n != 'leader' and n != 'auv'),
                       key=lambda n: int(n.split('_')[1]))
    if 'auv' in names and len(names) > 1:
        ctx.fail('vehicles', names, "'auv' is the single-vehicle name; formations use "
                 'leader, follower_1, ...')
    if 'leader' in names and not followers:
        ctx.fail('vehicles', names, "a 'leader' needs at least one follower_N "
                 "(single-vehicle scenarios name their vehicle 'auv')")
    if followers and 'leader' not in names:
        ctx.fail('vehicles.leader', MISSING, 'followers need a leader')
    ordered = [n for n in names if n in ('auv', 'leader')] + followers
    out = []
    for name in ordered:
        key = f'vehicles.{name}'
        v = check_mapping(ctx, key, tree[name], ('initial_state', 'offset'))
        state = check_vector(ctx, f'{key}.initial_state', v.get('initial_state', MISSING), (3, 6))
        if len(state) == 3:
            state = state + (0.0, 0.0, 0.0)
        offset = None
        if name.startswith('follower_'):
            if v.get('offset') is None and 'offset' not in v:
                ctx.fail(f'{key}.offset', MISSING, 'required: every follower needs its '
                         'offset [L_x, L_y] (m) in the leader frame')
            offset = check_vector(ctx, f'{key}.offset', v['offset'], 2)
        elif v.get('offset') is not None:
            ctx.fail(f'{key}.offset', v['offset'], 'only followers have an offset')
        out.append(VehicleConfig(name=name, initial_state=state, offset=offset))
    return tuple(out)


def _dynamic(ctx: KeyContext, section: str, t, d) -> dict:
    """The keys of ``kind: dynamic`` (Girard's rule): theta > 0 (s), decay >= 0 (1/s),
    eta0 >= 0; defaults ``d``'s, read (and checked) whatever the kind."""
    return {'theta': check_number(ctx, f'{section}.theta', t.get('theta', d.theta),
                                  low=0.0, low_open=True),
            'decay': check_number(ctx, f'{section}.decay', t.get('decay', d.decay), low=0.0),
            'eta0': check_number(ctx, f'{section}.eta0', t.get('eta0', d.eta0), low=0.0)}


def _actuator(ctx: KeyContext, tree) -> ActuatorTriggerConfig:
    if tree is None:
        return ActuatorTriggerConfig()
    d = ActuatorTriggerConfig()
    t = check_mapping(ctx, 'actuator_trigger', tree,
                      ('kind', 'C', 'D', 'period', 'min_interval') + _DYNAMIC_KEYS)
    return ActuatorTriggerConfig(
        **_dynamic(ctx, 'actuator_trigger', t, d),
        kind=check_string(ctx, 'actuator_trigger.kind', t.get('kind', d.kind), _ACTUATOR_KINDS),
        C=check_vector(ctx, 'actuator_trigger.C', t.get('C', list(d.C)), 2, low=0.0),
        D=check_vector(ctx, 'actuator_trigger.D', t.get('D', list(d.D)), 2, low=0.0),
        period=check_number(ctx, 'actuator_trigger.period', t.get('period', d.period),
                       low=0.0, low_open=True),
        min_interval=check_number(ctx, 'actuator_trigger.min_interval',
                             t.get('min_interval', d.min_interval), low=0.0))


def _communication(ctx: KeyContext, tree) -> CommunicationTriggerConfig:
    if tree is None:
        return CommunicationTriggerConfig()
    d = CommunicationTriggerConfig()
    t = check_mapping(ctx, 'communication_trigger', tree,
                 ('kind', 'A', 'B', 'period', 'min_interval', 'signal') + _DYNAMIC_KEYS)
    return CommunicationTriggerConfig(
        **_dynamic(ctx, 'communication_trigger', t, d),
        kind=check_string(ctx, 'communication_trigger.kind', t.get('kind', d.kind), _COMM_KINDS),
        signal=check_string(ctx, 'communication_trigger.signal', t.get('signal', d.signal),
                            SIGNALS),
        A=check_vector(ctx, 'communication_trigger.A', t.get('A', list(d.A)), 3, low=0.0),
        B=check_vector(ctx, 'communication_trigger.B', t.get('B', list(d.B)), 3, low=0.0),
        period=check_number(ctx, 'communication_trigger.period', t.get('period', d.period),
                       low=0.0, low_open=True),
        min_interval=check_number(ctx, 'communication_trigger.min_interval',
                             t.get('min_interval', d.min_interval), low=0.0))


def _guidance(ctx: KeyContext, tree) -> str:
    """``formation.guidance``: 'los' (the thesis's, default), 'slot' or 'ilos'."""
    if tree is None or tree.get('guidance') is None:
        return 'los'
    return check_string(ctx, 'formation.guidance', tree['guidance'], GUIDANCE_KINDS)


def _los(ctx: KeyContext, tree) -> LosConfig:
    if tree is None:
        return LosConfig()
    f = check_mapping(ctx, 'formation', tree, ('los', 'guidance', 'shape', 'ilos'))
    if f.get('los') is None:
        return LosConfig()
    los = check_mapping(ctx, 'formation.los', f['los'], ('k_D1', 'k_D2'))
    d = LosConfig()
    k_d1 = check_number(ctx, 'formation.los.k_D1', los.get('k_D1', d.k_D1), low=0.0, low_open=True)
    k_d2 = check_number(ctx, 'formation.los.k_D2', los.get('k_D2', d.k_D2), low=0.0)
    if k_d2 >= k_d1:
        ctx.fail('formation.los.k_D2', los.get('k_D2', d.k_D2),
                 f'must be < k_D1 = {k_d1:g} so that Delta = k_D1 + k_D2*sgn(.) stays > 0')
    return LosConfig(k_D1=k_d1, k_D2=k_d2)


def _ilos(ctx: KeyContext, tree) -> IlosConfig:
    """``formation.ilos``: {sigma: integral gain, m/s, >= 0}; read (and checked) whatever
    the guidance."""
    if tree is None or tree.get('ilos') is None:
        return IlosConfig()
    i = check_mapping(ctx, 'formation.ilos', tree['ilos'], ('sigma',))
    return IlosConfig(sigma=check_number(ctx, 'formation.ilos.sigma',
                                         i.get('sigma', IlosConfig().sigma), low=0.0))


def _current_compensation(ctx: KeyContext, tree) -> CurrentCompensationConfig:
    """``current_compensation:`` (:class:`CurrentCompensationConfig`)."""
    d = CurrentCompensationConfig()
    if tree is None:
        return d
    keys = tuple(f.name for f in fields(CurrentCompensationConfig))
    t = check_mapping(ctx, 'current_compensation', tree, keys)

    def number(k, low_open=True):
        return check_number(ctx, f'current_compensation.{k}', t.get(k, getattr(d, k)),
                            low=0.0, low_open=low_open)

    return CurrentCompensationConfig(
        kind=check_string(ctx, 'current_compensation.kind', t.get('kind', d.kind),
                          COMPENSATION_KINDS),
        vehicles=check_string(ctx, 'current_compensation.vehicles',
                              t.get('vehicles', d.vehicles), COMPENSATED_VEHICLES),
        velocity_noise=number('velocity_noise'),
        acceleration_noise=number('acceleration_noise', low_open=False),
        current_walk=number('current_walk'), initial_std=number('initial_std'),
        min_speed=number('min_speed'))


def _free(ctx: KeyContext, tree, dt: float) -> FreeConfig:
    """``free:`` (:class:`FreeConfig`): each rate None or 1/(n dt), n a whole number >= 1."""
    t = check_mapping(ctx, 'free', tree or {}, ('odometry_rate', 'sonar_rate'))
    rates = {}
    for key in ('odometry_rate', 'sonar_rate'):
        value = t.get(key)
        if value is None:
            rates[key] = None
            continue
        rate = check_number(ctx, f'free.{key}', value, low=0.0, low_open=True)
        n = 1.0 / (rate * dt)
        if round(n) < 1 or abs(n - round(n)) > 1e-6 * n:
            ctx.fail(f'free.{key}', value, f'must be 1/(n dt) for a whole n >= 1: '
                     f'{1 / dt:g} Hz, {1 / (2 * dt):g} Hz, {1 / (3 * dt):.6g} Hz, ... '
                     f'(a sample on every n-th step of dt = {dt:g} s)')
        rates[key] = rate
    return FreeConfig(**rates)


def _navigation_filter(ctx: KeyContext, tree, sensor_noise,
                       signal: str = 'measured') -> NavigationFilterConfig:
    """``navigation_filter:`` (:class:`NavigationFilterConfig`); the odometry sigmas it
    does not give are the sensor noise's (1e-3 where that is 0), the drift's walk
    :data:`DRIFT_WALK` of the link's signal."""
    d = NavigationFilterConfig()
    walk = DRIFT_WALK[signal]
    if tree is None:
        return replace(d, leader_process=d.leader_process[:2] + (walk,))
    # the sensor noise's sigmas where the filter runs (off, the defaults: a scenario's
    # tree then says nothing it did not say)
    kind = tree.get('kind', d.kind) if isinstance(tree, dict) else d.kind
    noise, sonar = d.odometry, d.sonar
    if kind != 'none':
        noise = tuple(s if s > 0.0 else 1e-3 for s in sensor_noise.odometry_std)
        sonar = tuple(s if s > 0.0 else 1e-3 for s in sensor_noise.sonar_std)
    t = check_mapping(ctx, 'navigation_filter', tree,
                      ('kind', 'odometry', 'acceleration_noise', 'current_walk',
                       'initial_std', 'sonar', 'leader_process', 'broadcast_age'))
    son = check_mapping(ctx, 'navigation_filter.sonar', t.get('sonar') or {},
                        ('x', 'y', 'psi'))
    lp = check_mapping(ctx, 'navigation_filter.leader_process', t.get('leader_process') or {},
                       ('position', 'heading', 'drift'))
    odo = check_mapping(ctx, 'navigation_filter.odometry', t.get('odometry') or {},
                        ODOMETRY_CHANNELS)
    acc = check_mapping(ctx, 'navigation_filter.acceleration_noise',
                        t.get('acceleration_noise') or {}, ('u', 'v', 'r'))
    return NavigationFilterConfig(
        kind=check_string(ctx, 'navigation_filter.kind', t.get('kind', d.kind),
                          FILTER_KINDS),
        odometry=tuple(check_number(ctx, f'navigation_filter.odometry.{k}',
                                    odo.get(k, noise[i]), low=0.0, low_open=True)
                       for i, k in enumerate(ODOMETRY_CHANNELS)),
        acceleration_noise=tuple(
            check_number(ctx, f'navigation_filter.acceleration_noise.{k}',
                         acc.get(k, d.acceleration_noise[i]), low=0.0)
            for i, k in enumerate(('u', 'v', 'r'))),
        current_walk=check_number(ctx, 'navigation_filter.current_walk',
                                  t.get('current_walk', d.current_walk), low=0.0),
        initial_std=check_number(ctx, 'navigation_filter.initial_std',
                                 t.get('initial_std', d.initial_std), low=0.0,
                                 low_open=True),
        sonar=tuple(check_number(ctx, f'navigation_filter.sonar.{k}', son.get(k, sonar[i]),
                                 low=0.0, low_open=True)
                    for i, k in enumerate(('x', 'y', 'psi'))),
        leader_process=tuple(check_number(ctx, f'navigation_filter.leader_process.{k}',
                                          lp.get(k, (d.leader_process[:2] + (walk,))[i]),
                                          low=0.0, low_open=True)
                             for i, k in enumerate(('position', 'heading', 'drift'))),
        broadcast_age=check_string(ctx, 'navigation_filter.broadcast_age',
                                   t.get('broadcast_age', d.broadcast_age), BROADCAST_AGES))


def _channel(ctx: KeyContext, tree):
    return ChannelConfig.from_mapping(tree, ctx=ctx)


def _current(ctx: KeyContext, tree):
    return CurrentConfig.from_mapping(tree, ctx=ctx)


def _sensor_noise(ctx: KeyContext, tree):
    return SensorNoiseConfig.from_mapping(tree, ctx=ctx)


_PLANT_KEYS = _NORMALIZED + _PHYSICAL + ('scale',)


def _plant_model(ctx: KeyContext, tree, model: ModelConfig) -> ModelConfig | None:
    """``plant_model:`` resolved to the plant's absolute coefficients (None: absent or
    empty, the plant is ``model``).

    Normalized keys replace the model's one by one (the others stay ``model``'s); the
    physical form needs all six (each mass enters several coefficients) and excludes the
    normalized keys; ``scale`` (a number: every coefficient, or a mapping of a, b, c, d,
    kappa to factors > 0) multiplies the result last. Bounds as in ``model:``.
    """
    if tree is None:
        return None
    m = check_mapping(ctx, 'plant_model', tree, _PLANT_KEYS)
    if not m:
        return None
    normal = [k for k in _NORMALIZED if k in m]
    phys = [k for k in _PHYSICAL if k in m]
    if phys and normal:
        ctx.fail(f'plant_model.{normal[0]}', m[normal[0]],
                 'give normalized coefficients (a, b, c, d, kappa) or the physical form '
                 '(m11, m22, m33, d11, d22, d33), not both')
    if phys:
        missing = [k for k in _PHYSICAL if k not in m]
        if missing:
            ctx.fail(f'plant_model.{missing[0]}', MISSING,
                     'the physical form needs all of m11, m22, m33, d11, d22, d33')
        plant = model_from_physical(**{k: check_number(ctx, f'plant_model.{k}', m[k], low=0.0,
                                                  low_open=True) for k in _PHYSICAL})
    else:
        plant = replace(model, **{
            k: check_number(ctx, f'plant_model.{k}', m[k]) if k == 'kappa' else
            check_number(ctx, f'plant_model.{k}', m[k], low=0.0, low_open=True) for k in normal})
    scale = m.get('scale')
    if scale is not None:
        if isinstance(scale, dict):
            check_mapping(ctx, 'plant_model.scale', scale, _NORMALIZED)
            factors = {k: check_number(ctx, f'plant_model.scale.{k}', scale[k], low=0.0,
                                  low_open=True) for k in scale}
        else:
            f = check_number(ctx, 'plant_model.scale', scale, low=0.0, low_open=True)
            factors = dict.fromkeys(_NORMALIZED, f)
        plant = replace(plant, **{k: getattr(plant, k) * f for k, f in factors.items()})
    return plant


def _channel_to_dict(ch) -> dict:
    """The complete ``channel:`` tree of a ChannelConfig (round trip exact)."""
    enc = ch.encoding
    loss = {'model': ch.loss.model}
    loss.update({k: float(getattr(ch.loss, k)) for k in
                 {'none': (), 'bernoulli': ('p',),
                  'gilbert_elliott': ('p_good_to_bad', 'p_bad_to_good', 'loss_good',
                                      'loss_bad')}[ch.loss.model]})
    return {
        'kind': ch.kind, 'modem': ch.modem, 'bit_rate': float(ch.bit_rate),
        'frame_bytes': int(ch.frame_bytes), 'preamble': float(ch.preamble),
        'processing_delay': float(ch.processing_delay),
        'sound_speed': float(ch.sound_speed), 'max_range': float(ch.max_range),
        'encoding': {**{n: {'min': float(f.min), 'max': float(f.max),
                            'resolution': float(f.resolution)}
                        for n, f in zip(('u', 'v', 'r'), enc.fields)},
                     'id': int(enc.id), 'time_tag_bits': int(enc.time_tag_bits),
                     'time_tag_resolution': float(enc.time_tag_resolution)},
        'loss': loss, 'seed': int(ch.seed)}


def _validate(tree, ctx: KeyContext, default_name: str) -> Scenario:
    if not isinstance(tree, dict):
        raise ScenarioError(f'{ctx.source}: a scenario must be a YAML mapping, '
                            f'got {type(tree).__name__}')
    check_mapping(ctx, '', tree, _TOP_KEYS)
    name = check_string(ctx, 'scenario', tree.get('scenario', default_name or 'scenario'))
    if not name:
        ctx.fail('scenario', name, 'must not be empty')
    description = tree.get('description', '')
    description = '' if description is None else check_string(ctx, 'description', description)
    dt = check_number(ctx, 'dt', tree.get('dt', MISSING), low=0.0, low_open=True)
    duration = check_number(ctx, 'duration', tree.get('duration', MISSING), low=0.0)
    if duration < dt:
        ctx.fail('duration', tree['duration'], f'must be >= dt = {dt:g}')
    steps = duration / dt
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        warnings.warn(f'{ctx.source}: duration {duration:g} s is not a whole number of steps '
                      f'dt = {dt:g} s; the run has N = {round(steps)} steps',
                      ScenarioWarning, stacklevel=3)
    model = _model(ctx, tree.get('model', MISSING))
    lim = check_mapping(ctx, 'limits', tree.get('limits', MISSING),
                   ('surge_force_limit', 'yaw_moment_limit'))
    limits = LimitsConfig(**{k: check_number(ctx, f'limits.{k}', lim.get(k, MISSING),
                                        low=0.0, low_open=True)
                             for k in ('surge_force_limit', 'yaw_moment_limit')})
    gain_names = ('k_r', 'k_u', 'k_delta', 'C_delta', 'k_h', 'k_g')
    g = check_mapping(ctx, 'gains', tree.get('gains', MISSING), gain_names + ('omega_g',))
    gains = GainsConfig(**{
        k: check_number(ctx, f'gains.{k}', g.get(k, MISSING), low=0.0,
                        low_open=k in ('k_r', 'k_u'))
        for k in gain_names},
        # optional (1 rad/s, the thesis's (59)); > 0: at 0, g would stop oscillating
        omega_g=check_number(ctx, 'gains.omega_g', g.get('omega_g', 1.0), low=0.0,
                             low_open=True))
    reference = _reference(ctx, tree.get('reference', MISSING))
    vehicles = _vehicles(ctx, expand_shape(ctx, tree.get('formation'),
                                           tree.get('vehicles', MISSING)))
    actuator = _actuator(ctx, tree.get('actuator_trigger'))
    communication = _communication(ctx, tree.get('communication_trigger'))
    is_formation = any(v.is_follower for v in vehicles)
    if not is_formation and communication.kind != 'continuous':
        ctx.fail('communication_trigger.kind', communication.kind,
                 'a communication trigger needs a formation (leader and followers)')
    los = _los(ctx, tree.get('formation'))
    guidance = _guidance(ctx, tree.get('formation'))
    ilos = _ilos(ctx, tree.get('formation'))
    record_every = tree.get('record_every', 1)
    if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
        ctx.fail('record_every', record_every, 'must be an integer >= 1 (keep every n-th step)')
    channel = _channel(ctx, tree.get('channel'))
    if channel.kind != 'ideal' and not is_formation:
        ctx.fail('channel.kind', channel.kind,
                 'the channel carries the leader velocity: it needs a formation')
    current = _current(ctx, tree.get('current'))
    plant_model = _plant_model(ctx, tree.get('plant_model'), model)
    sensor_noise = _sensor_noise(ctx, tree.get('sensor_noise'))
    compensation = _current_compensation(ctx, tree.get('current_compensation'))
    if compensation.kind != 'none' and compensation.vehicles != 'leader' and not is_formation:
        ctx.fail('current_compensation.vehicles', compensation.vehicles,
                 'a single AUV is the leader: use vehicles: leader')
    navigation = _navigation_filter(ctx, tree.get('navigation_filter'), sensor_noise,
                                    communication.signal)
    markers = check_number(ctx, 'markers_period', tree.get('markers_period', 0.5), low=0.0)
    free = _free(ctx, tree.get('free'), dt)
    return Scenario(free=free, current_compensation=compensation, navigation_filter=navigation,
                    markers_period=markers, record_every=record_every, channel=channel, current=current,
                    plant_model=plant_model, sensor_noise=sensor_noise,
                    name=name, dt=dt, duration=duration, model=model, limits=limits,
                    gains=gains, reference=reference, vehicles=vehicles,
                    actuator_trigger=actuator, communication_trigger=communication, los=los,
                    guidance=guidance, ilos=ilos,
                    description=description, source=ctx.source if ctx.source != '<scenario>'
                    else '')
