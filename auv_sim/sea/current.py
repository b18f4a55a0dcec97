"""Ocean current in the plant: configuration, a seeded generator and the model with current.

Scenario section ``current:``; the engine and the plant node step the
plant with :func:`auv_sim.model.rk4_plant_step_with_current` and one
:meth:`OceanCurrent.step` per step
(``auv_sim.engine``'s docstring gives the order). The controller never sees the current;
only the plant integrates it.

Conventions
-----------
World frame: the plant's own (``auv_sim.model``: ``xdot = u cos psi - v sin psi``), so
angles are measured from the world x axis towards the world y axis, like psi.
The current is given by its speed ``V_c >= 0`` (m/s) and its direction ``beta_c`` (rad): the
direction the water flows **to** (the oceanographic convention; not "from", as for wind),
in the world frame. Its world velocity is ``v_c^n = V_c (cos beta_c, sin beta_c)`` and, for
a vehicle of heading psi, its body-frame velocity (Fossen 2011, sec. 8.3, irrotational
current, no vertical component)::

    nu_c = (u_c, v_c, 0),   u_c = V_c cos(beta_c - psi),   v_c = V_c sin(beta_c - psi).

How the current enters the plant: :mod:`auv_sim.model` ("The plant in a current"), which
integrates it with :func:`auv_sim.model.rk4_plant_step_with_current`; this module gives the
current itself (its configuration and its time series).

A varying current (``gauss_markov``) is held constant over each step [t_k, t_{k+1}) (one
:meth:`OceanCurrent.step` per plant step), so the formulas above are exact within a step;
from step to step nu_c jumps, nu (the state) does not. Its time constants (minutes) are
far longer than dt, so the neglected ``d nu_c / dt`` of the current itself is small.

Model mismatch (no module of its own)
--------------------------------------------------------
Who reads the coefficients (``scenario.model``, one ``ModelConfig``):

- the plant, i.e. the truth: ``VehicleParams.from_scenario`` -> ``Plant.from_scenario``
  (the plant node); the engine builds ``Plant.from_scenario`` and takes its local
  ``a_, b_, c_, d_, kappa_`` from ``plant.params``, so it follows whatever Plant gets;
- the nominal model the control side believes: ``VehicleController`` (a, c, d, kappa and
  rho = c / b in (62) and (72)), ``ScheduledReference`` (b, c: the virtual AUV's sway of
  (48)) and ``FollowerGuidance`` (b, c: the virtual structure's vdot_fd of (122)).

The ``plant_model:`` section (``auv_sim.scenario``) gives the plant's coefficients: the
same keys as ``model:`` (normalized a, b, c, d, kappa, each key it omits taken from
``model:``, or all six physical m11 ... d33, since each mass enters several coefficients)
and ``scale`` (a factor for every coefficient, or a mapping of some to factors, applied
last), validated like ``model:``, resolved to absolute values at load time and stored as
``Scenario.plant_model`` (None: same as ``model``). Only ``VehicleParams.from_scenario``
reads it (``scenario.plant_model or scenario.model``); the engine and the plant node
follow through ``Plant.from_scenario``. Controller, reference and guidance keep reading
``scenario.model``: they never see the plant's values. The actuator limits stay shared
(``limits:``; the plant saturates).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Mapping

import numpy as np

from auv_sim.validation import (MISSING, ScenarioError, check_integer, check_mapping,
                                check_number, join_key, key_context)

#: Values of ``current.kind``.
CURRENT_KINDS = ('none', 'constant', 'gauss_markov')
_KEYS = {
    'none': ('kind',),
    'constant': ('kind', 'speed', 'direction'),
    'gauss_markov': ('kind', 'speed', 'direction', 'speed_time_constant',
                     'direction_time_constant', 'speed_std', 'direction_std', 'seed'),
}
_ALL_KEYS = _KEYS['gauss_markov']


class CurrentError(ScenarioError):
    """Invalid ``current:`` configuration or call (bad input: the CLI exits 2)."""


@dataclass(frozen=True)
class CurrentConfig:
    """Ocean current of a run (scenario section ``current:``).

    YAML::

        current: {kind: constant, speed: 0.2, direction: 1.5708}
        current: {kind: gauss_markov, speed: 0.2, direction: 0.0,
                  speed_time_constant: 600.0, direction_time_constant: 1200.0,
                  speed_std: 0.05, direction_std: 0.2, seed: 7}

    Attributes
    ----------
    kind : str
        ``none`` (no current, the default), ``constant`` or ``gauss_markov``.
    speed : float
        V_c (constant) or its mean (gauss_markov), m/s, >= 0.
    direction : float
        beta_c (constant) or its mean (gauss_markov), rad: the direction the water flows
        **to**, in the world frame, from the x axis towards the y axis (like psi).
    speed_time_constant, direction_time_constant : float
        Gauss-Markov correlation times T_V, T_beta, s, > 0 (gauss_markov only).
    speed_std, direction_std : float
        Stationary standard deviations sigma_V (m/s), sigma_beta (rad), >= 0.
    seed : int
        Seed of the generator (gauss_markov), >= 0.
    """

    kind: str = 'none'
    speed: float = 0.0
    direction: float = 0.0
    speed_time_constant: float = math.inf
    direction_time_constant: float = math.inf
    speed_std: float = 0.0
    direction_std: float = 0.0
    seed: int = 0

    @classmethod
    def from_mapping(cls, mapping: Mapping | None, *, where: str = 'current',
                     source: str | None = None, ctx=None) -> 'CurrentConfig':
        """Validate a ``current:`` mapping (as parsed from YAML).

        Parameters
        ----------
        mapping : mapping or None
            None or an empty mapping: no current.
        where : str
            Key path of the section, used in messages (``current`` -> ``current.speed``).
        source : str, optional
            File (or ``--set``) the section came from, to start each message with.
        ctx : optional
            The scenario's key context (``auv_sim.scenario``), which names the file, base
            or ``--set`` of each key; replaces ``source``.

        Raises
        ------
        CurrentError
            Unknown key, key not used by the kind, missing key, wrong type or value out of
            range; the message names the key path and the value.
        """
        ctx = (ctx or key_context(source)).raising(CurrentError)

        def key(k):
            return join_key(where, k)

        if mapping is None:
            return cls()
        if not isinstance(mapping, Mapping):
            ctx.fail(where, mapping, 'must be a mapping')
        check_mapping(ctx, where, dict(mapping), _ALL_KEYS)
        kind = mapping.get('kind', 'none')
        if not isinstance(kind, str) or kind not in CURRENT_KINDS:
            ctx.fail(key('kind'), kind, f'must be one of {", ".join(CURRENT_KINDS)}')
        for k in mapping:
            if k not in _KEYS[kind]:
                ctx.fail(key(k), mapping[k], f'not used by kind {kind} (its keys: '
                         f'{", ".join(_KEYS[kind])})')
        if kind == 'none':
            return cls()

        def number(k, **bounds):
            value = mapping.get(k, MISSING)
            if value is MISSING:
                ctx.fail(key(k), value, f'required for kind {kind}')
            return check_number(ctx, key(k), value, **bounds)

        values = dict(kind=kind, speed=number('speed', low=0.0),
                      direction=number('direction'))
        if kind == 'gauss_markov':
            for k in ('speed_time_constant', 'direction_time_constant'):
                values[k] = number(k, low=0.0, low_open=True)
            for k in ('speed_std', 'direction_std'):
                values[k] = number(k, low=0.0)
            values['seed'] = check_integer(ctx, key('seed'), mapping.get('seed', 0))
        return cls(**values)

    def to_dict(self) -> dict:
        """The keys of this kind, as ``from_mapping`` takes them back."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name in _KEYS[self.kind]}



class OceanCurrent:
    """The current over successive steps of length dt.

    Parameters
    ----------
    config : CurrentConfig
    dt : float
        Step, s (> 0): one :meth:`step` per plant step.
    rng : numpy.random.Generator, optional
        Source of every draw (gauss_markov); default ``np.random.default_rng(config.seed)``.
        ``none`` and ``constant`` draw nothing.

    Notes
    -----
    gauss_markov: the deviations ``x = V_c - V_mean`` and ``y = beta_c - beta_mean`` are
    independent first-order Gauss-Markov processes ``T xdot = -x + noise``, discretized
    exactly (not Euler)::

        x_{k+1} = a x_k + sqrt(1 - a^2) sigma w_k,     a = exp(-dt / T),

    started from their stationary law (``x_0 = sigma w``), so ``Var x_k = sigma^2`` at every
    k and for any dt, and the lag-1 autocorrelation is a. Returned: ``V_c = max(0, V_mean +
    x)`` (the speed floor; it is applied to the output only, so the process underneath stays
    Gauss-Markov; the floored speed's mean exceeds V_mean, noticeably when V_mean <
    3 sigma_V) and
    ``beta_c = beta_mean + y`` (not wrapped).

    Draw order (what an engine and a graph must reproduce): call k of :meth:`step`
    (k = 0, 1, ...) draws ``rng.standard_normal(2)`` once, ``(w_speed, w_direction)``, and
    nothing else; call 0 uses them for the stationary start, later calls for the
    recursion. The draws do not depend on the sigmas (a zero sigma still draws).
    """

    def __init__(self, config: CurrentConfig, dt: float, *,
                 rng: np.random.Generator | None = None) -> None:
        if not isinstance(config, CurrentConfig):
            raise CurrentError(f'config must be a CurrentConfig, got {type(config).__name__}')
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (
                math.isfinite(dt) and dt > 0.0):
            raise CurrentError(f'dt must be finite and > 0, got {dt!r}')
        self.config = config
        self.dt = float(dt)
        self.k = 0
        self._value = (config.speed, config.direction) if config.kind == 'constant' \
            else (0.0, 0.0)
        self.rng = None
        if config.kind == 'gauss_markov':
            self.rng = rng if rng is not None else np.random.default_rng(config.seed)
            self.a_speed = math.exp(-self.dt / config.speed_time_constant)
            self.a_direction = math.exp(-self.dt / config.direction_time_constant)
            # sqrt(1 - a^2) sigma; expm1 keeps it accurate when dt << T
            self.q_speed = math.sqrt(-math.expm1(-2.0 * self.dt / config.speed_time_constant)
                                     ) * config.speed_std
            self.q_direction = math.sqrt(
                -math.expm1(-2.0 * self.dt / config.direction_time_constant)
            ) * config.direction_std
            self.deviation = (0.0, 0.0)

    def step(self) -> tuple[float, float]:
        """The current held over step k, [k dt, (k + 1) dt); then k advances.

        Returns
        -------
        V_c : float
            Speed, m/s (>= 0).
        beta_c : float
            Direction the water flows to, rad, world frame.
        """
        cfg = self.config
        if cfg.kind != 'gauss_markov':
            self.k += 1
            return self._value
        w_speed, w_direction = self.rng.standard_normal(2)
        x0, y0 = self.deviation
        x, y = gauss_markov_update(self.k == 0, x0, y0, float(w_speed), float(w_direction),
                                   cfg.speed_std, cfg.direction_std, self.a_speed,
                                   self.a_direction, self.q_speed, self.q_direction)
        self.deviation = (x, y)
        self.k += 1
        return gauss_markov_current(cfg.speed, cfg.direction, x, y)


def gauss_markov_update(first: bool, x0: float, y0: float, w_speed: float,
                        w_direction: float, speed_std: float, direction_std: float,
                        a_speed: float, a_direction: float, q_speed: float,
                        q_direction: float) -> tuple[float, float]:
    """The deviations (x, y) of one :meth:`OceanCurrent.step` from the previous ones
    (x0, y0) and the call's two standard normal draws: the stationary start at the first
    call, the exact recursion after (constants as :class:`OceanCurrent` computes them).
    A plain scalar function: the batched engine (``auv_sim.batch``) compiles this one."""
    if first:
        return speed_std * w_speed, direction_std * w_direction
    return a_speed * x0 + q_speed * w_speed, a_direction * y0 + q_direction * w_direction


def gauss_markov_current(speed: float, direction: float, x: float, y: float
                         ) -> tuple[float, float]:
    """(V_c, beta_c) from the means and the deviations: the speed floored at 0."""
    v = speed + x
    return (v if v > 0.0 else 0.0), direction + y
