"""Every key a scenario file accepts, one line each: the table behind the scenario reference.

:data:`KEYS` is what a user needs to write a scenario by hand: each key by its dotted name
as written in YAML and in ``--set`` (``actuator_trigger.C``, ``vehicles.<name>.offset``,
``channel.loss.p``; ``<name>`` stands for a vehicle's name), with its type as a user reads
it, its unit, the thesis equation or the paper it feeds and one line of meaning. Sections
(mappings) have a line too. ``doc/_tools/scenario_reference.py`` writes the reference page
from it when the documentation is built.

The table holds only what a person has to say. What the code knows is computed, so that
the page cannot drift from the validators:

- which keys exist: :func:`accepted_keys` records the allowed keys every
  :func:`auv_sim.validation.check_mapping` is given (:data:`auv_sim.validation.MAPPING_OBSERVERS`)
  while validating scenarios that together reach every section (:data:`REACHING`), plus
  the one key the loader takes before validation (``base``, :data:`LOADER_KEYS`);
  :func:`check_table` fails, naming them, when a key the validators accept has no line or
  a line names a key they do not accept;
- defaults: :func:`defaults` gives the value a key takes when a file leaves it out, from a
  minimal file loaded over ``config/thesis.yaml`` (:func:`auv_sim.scenario.load.load_scenario`,
  :func:`auv_sim.scenario.load.scenario_to_dict`), the fall-back the validators read
  (``mapping.get(key, default)``) and the dataclasses' defaults; a key whose default is not
  one value (required in some cases, or set by other keys) says so in its
  :attr:`ScenarioKey.absent`;
- the choices of the ``kind``-like keys: the validators' own tuples.

Pure Python: no ROS.

Size: about 400 of its lines are the table itself, one entry per key (177), which is read
as one list; the checks and the defaults are the rest, and they belong with the table they
check.
"""
from __future__ import annotations

import contextlib
import copy
import math
import re
import tempfile
from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path

import yaml

from auv_sim import validation
from auv_sim.scenario.files import apply_override, preset_names
from auv_sim.scenario.load import MergedTree, load_scenario, scenario_from_dict, scenario_to_dict
from auv_sim.scenario.schema import (BROADCAST_AGES, COMPENSATED_VEHICLES, COMPENSATION_KINDS,
                                     FILTER_KINDS, GUIDANCE_KINDS, SIGNALS)
from auv_sim.scenario.sections import _ACTUATOR_KINDS, _COMM_KINDS, _REFERENCE_KINDS
from auv_sim.scenario.shapes import SHAPES
from auv_sim.sea.channel.config import _LOSS_KEYS, MODEM_PRESETS, LossConfig
from auv_sim.sea.current import CURRENT_KINDS
from auv_sim.validation import MISSING, ScenarioError, join_key


@dataclass(frozen=True)
class ScenarioKey:
    """One line of the table.

    Attributes
    ----------
    key : str
        Dotted name as written in YAML and ``--set``; ``<name>`` stands for a vehicle's.
    type : str
        As a user reads it: ``float``, ``int``, ``str: a | b``, ``[float, float]``,
        ``mapping``, ...
    unit : str
        SI unit (``1``: dimensionless); empty where the key holds no quantity.
    feeds : str
        The thesis equation(s) the key enters, or the paper of a law from the
        literature; empty where neither applies.
    meaning : str
        One line for users.
    absent : str
        What a file that leaves the key out gets, for a key whose default is not one
        value (required in some cases, or given by other keys); shown instead of the
        computed default. Empty: the computed default is the whole story.
    """

    key: str
    type: str
    unit: str
    feeds: str
    meaning: str
    absent: str = ''

    @property
    def section(self) -> str:
        """The top-level key the line belongs to."""
        return self.key.split('.', 1)[0]


class KeyTableError(ValueError):
    """The table and the validators disagree; the message names the keys."""


def _one_of(choices) -> str:
    return 'str: ' + ' | '.join(choices)


_M = 'mapping'
_REF = 'the `modem` preset\'s; `micromodem_rate0`\'s without one'
_MODEL_NOTE = 'the physical form gives all six or none'
_NAV_NOTE = ('where the filter runs, the sensor noise\'s sigma of that channel (1e-3 where '
             'that is 0)')

#: The table, one line per key a scenario file accepts (:func:`check_table`); the
#: reference page of the scenario format is written from it.
#:
#: :meta hide-value:
KEYS: tuple[ScenarioKey, ...] = (
    # ------------------------------------------------------------------ top level
    ScenarioKey('scenario', 'str', '', '',
                'The scenario\'s name, carried by runs, bags and plots; not inherited '
                'from a base.', absent='the file\'s name without `.yaml`'),
    ScenarioKey('description', 'str', '', '',
                'Free text that `auv-etc list` shows; not inherited from a base.'),
    ScenarioKey('base', 'str', '', '',
                'A preset name, or the path of a YAML file (relative to this file\'s '
                'folder), this file is merged over; bases chain.',
                absent='none: the file sits on `config/thesis.yaml` directly'),
    ScenarioKey('dt', 'float', 's', '(38)/(40); (97), (124)-(126)',
                'The control and integration step (RK4) and the triggers\' sampling '
                'period; trigger counts depend on it.'),
    ScenarioKey('duration', 'float', 's', '',
                'Length of the run, >= dt; the run has N = round(duration / dt) steps.'),
    ScenarioKey('record_every', 'int', '1', '',
                'The in-process engine keeps every n-th step\'s row of the record.'),
    ScenarioKey('markers_period', 'float', 's', '',
                'Simulated time between two `/sim/markers` of the graph\'s plant (0: '
                'none); the engine draws none.'),
    # ------------------------------------------------------------------ model
    ScenarioKey('model', _M, '', '(38)/(40)',
                'The controllers\' nominal model, and the plant\'s unless `plant_model` '
                'says otherwise: normalized `a, b, c, d, kappa` or the physical '
                '`m11 ... d33`. A file giving one form replaces the inherited model.'),
    ScenarioKey('model.a', 'float', '1/s', '(40)', 'a = d11/m11: surge damping.'),
    ScenarioKey('model.b', 'float', '1/s', '(40), (48), (122)', 'b = d22/m22: sway damping.'),
    ScenarioKey('model.c', 'float', '1', '(40), (48), (122)',
                'c = m11/m22 (0.604 in every simulation of the thesis, not the 0.694 of '
                'its printed masses).'),
    ScenarioKey('model.d', 'float', '1/s', '(40)', 'd = d33/m33: yaw damping.'),
    ScenarioKey('model.kappa', 'float', '1/m²', '(40)',
                'kappa = (m11 - m22)/m33: the Munk moment\'s coefficient (the thesis\'s k).'),
    ScenarioKey('model.m11', 'float', 'kg', '(39)', 'Surge mass, added mass included.',
                absent=_MODEL_NOTE),
    ScenarioKey('model.m22', 'float', 'kg', '(39)', 'Sway mass, added mass included.',
                absent=_MODEL_NOTE),
    ScenarioKey('model.m33', 'float', 'kg m²', '(39)', 'Yaw inertia, added inertia included.',
                absent=_MODEL_NOTE),
    ScenarioKey('model.d11', 'float', 'kg/s', '(39)', 'Linear surge damping.',
                absent=_MODEL_NOTE),
    ScenarioKey('model.d22', 'float', 'kg/s', '(39)', 'Linear sway damping.',
                absent=_MODEL_NOTE),
    ScenarioKey('model.d33', 'float', 'kg m²/s', '(39)',
                'Linear yaw damping (8.02e6 gives the thesis\'s d = 0.126, not its printed '
                '636e5).', absent=_MODEL_NOTE),
    # ------------------------------------------------------------------ limits
    ScenarioKey('limits', _M, '', '(95)-(96)',
                'The actuators\' bounds; the plant saturates the inputs it is given.'),
    ScenarioKey('limits.surge_force_limit', 'float', 'm/s²', '(95)',
                'Bound on the normalized surge input: abs(tau1) <= it (tau1 = tau_u/m11).'),
    ScenarioKey('limits.yaw_moment_limit', 'float', 'rad/s²', '(96)',
                'Bound on the normalized yaw input: abs(tau2) <= it (tau2 = tau_r/m33).'),
    # ------------------------------------------------------------------ gains
    ScenarioKey('gains', _M, '', '(57)-(62), (72)',
                'The control law\'s gains, the same for every vehicle.'),
    ScenarioKey('gains.k_r', 'float', 'rad/s²', '(62)',
                'Yaw law: the saturated feedback -k_r tanh(rbar_e + psibar_e).'),
    ScenarioKey('gains.k_u', 'float', 'm/s²', '(72)', 'Surge law: the saturated feedback '
                '-k_u tanh(z1).'),
    ScenarioKey('gains.k_delta', 'float', 'rad/s²', '(57)',
                'Input gain of the excitation filter that drives delta.'),
    ScenarioKey('gains.C_delta', 'float', '1/s', '(57)',
                'Excitation filter: deltaddot + 2 C_delta deltadot + C_delta² delta = ... '
                '(a critically damped pair of poles at -C_delta).'),
    ScenarioKey('gains.k_h', 'float', 's', '(58)',
                'Decay of h: hdot = -k_h r_d² h (the excitation fades on a turn).'),
    ScenarioKey('gains.k_g', 'float', 's/m²', '(59)',
                'Damping of g: gddot = -k_g u_d² gdot - omega_g² g (the excitation fades '
                'when moving).'),
    ScenarioKey('gains.omega_g', 'float', 'rad/s', '(59)',
                'Natural frequency of g; 1 is the thesis\'s (59), lower gives a smoother '
                'point stabilization.'),
    # ------------------------------------------------------------------ reference
    ScenarioKey('reference', _M, '', '(48)',
                'The leader\'s (or the single AUV\'s) reference: a virtual AUV to track, or '
                'a point to stabilize to.'),
    ScenarioKey('reference.kind', _one_of(_REFERENCE_KINDS), '', '(48)',
                '`trajectory`: tracking the virtual AUV of (48); `goal`: point '
                'stabilization.'),
    ScenarioKey('reference.start', '[x_d, y_d, psi_d]', 'm, m, rad', '(48)',
                'The virtual AUV\'s pose at t = 0 (kind trajectory).'),
    ScenarioKey('reference.segments', 'list of [t_end, u_d, r_d]', 's, m/s, rad/s', '(48)',
                'u_d and r_d held until t_end, the end times increasing (kind trajectory).',
                absent='required by kind trajectory, refused by kind goal'),
    ScenarioKey('reference.goal', '[x, y, psi]', 'm, m, rad', '(48) with u_d = r_d = 0',
                'The pose to stabilize to (kind goal).',
                absent='required by kind goal, refused by kind trajectory'),
    # ------------------------------------------------------------------ vehicles
    ScenarioKey('vehicles', _M, '', '',
                '`auv` alone, or `leader` and `follower_1`, `follower_2`, ...; '
                'followers are ordered by number, and a base\'s vehicles merge by name.'),
    ScenarioKey('vehicles.<name>', _M, '', '',
                'One vehicle (`null` drops an inherited one).',
                absent='the file names its vehicles'),
    ScenarioKey('vehicles.<name>.initial_state', '[x, y, psi] or [x, y, psi, u, v, r]',
                'm, m, rad, m/s, m/s, rad/s', '(38), (40)',
                'The initial state; with three numbers the vehicle starts at rest.'),
    ScenarioKey('vehicles.<name>.offset', '[L_x, L_y]', 'm', '(112), (117)',
                'A follower\'s slot in the leader\'s body frame (x ahead, y to its side).',
                absent='required for every follower, refused for the leader and `auv`'),
    # ------------------------------------------------------------------ actuator trigger
    ScenarioKey('actuator_trigger', _M, '', '(97)',
                'When each vehicle re-sends its inputs tau1, tau2 to its actuators.'),
    ScenarioKey('actuator_trigger.kind', _one_of(_ACTUATOR_KINDS), '', '(97); Girard 2015',
                '`continuous`: every step; `relative`: (97), each input on its own; '
                '`dynamic`: Girard\'s dynamic rule on (97); `periodic`: every '
                '`period`.'),
    ScenarioKey('actuator_trigger.C', '[float, float]', '1', '(97)',
                'Relative thresholds C_1, C_2 of tau1, tau2: resend when '
                'abs(tau_i - tauhat_i) >= C_i abs(tauhat_i) + D_i.'),
    ScenarioKey('actuator_trigger.D', '[float, float]', 'm/s², rad/s²', '(97)',
                'Absolute thresholds D_1, D_2 of tau1, tau2.'),
    ScenarioKey('actuator_trigger.period', 'float', 's', '',
                'Sampling period of kind periodic (not in the thesis).'),
    ScenarioKey('actuator_trigger.min_interval', 'float', 's', '(133)-(135)',
                'Zeno guard: no event sooner than this after the last one (0: one step); '
                'the thesis proves a minimum only in continuous time.'),
    ScenarioKey('actuator_trigger.theta', 'float', 's', 'Girard 2015',
                'Kind dynamic: an input is resent when eta + theta slack <= 0 (large '
                'theta: the static rule).'),
    ScenarioKey('actuator_trigger.decay', 'float', '1/s', 'Girard 2015',
                'Kind dynamic: etadot = -decay eta + slack.'),
    ScenarioKey('actuator_trigger.eta0', 'float', '(m/s², rad/s²) s', 'Girard 2015',
                'Kind dynamic: eta(0), the same on both inputs.'),
    # ------------------------------------------------------------------ communication trigger
    ScenarioKey('communication_trigger', _M, '', '(124)-(126)',
                'When the leader broadcasts its velocity (u, v, r) to the followers '
                '(formations only).'),
    ScenarioKey('communication_trigger.kind', _one_of(_COMM_KINDS), '',
                '(124)-(126); Girard 2015',
                '`continuous`: every step; `joint`: (124)-(126), all three resent when '
                'any fires; `dynamic`: Girard\'s rule on it; `periodic`: every '
                '`period`.'),
    ScenarioKey('communication_trigger.A', '[float, float, float]', '1', '(124)-(126)',
                'Relative thresholds A_u, A_v, A_r: broadcast when abs(x - xhat) >= '
                'A_x abs(xhat) + B_x for any of u, v, r.'),
    ScenarioKey('communication_trigger.B', '[float, float, float]', 'm/s, m/s, rad/s',
                '(124)-(126)', 'Absolute thresholds B_u, B_v, B_r.'),
    ScenarioKey('communication_trigger.period', 'float', 's', '',
                'Broadcast period of kind periodic (not in the thesis).'),
    ScenarioKey('communication_trigger.min_interval', 'float', 's', '(133)-(135)',
                'Zeno guard: no broadcast sooner than this after the last one (0: one '
                'step).'),
    ScenarioKey('communication_trigger.signal', _one_of(SIGNALS), '', '(124)-(126), (48)',
                'What is sampled and sent: the leader\'s measured (u, v, r) (the '
                'thesis\'s) or its reference\'s (u_d, v_d, r_d) of (48).'),
    ScenarioKey('communication_trigger.theta', 'float', 's', 'Girard 2015',
                'Kind dynamic: broadcast when eta + theta slack <= 0 on any channel.'),
    ScenarioKey('communication_trigger.decay', 'float', '1/s', 'Girard 2015',
                'Kind dynamic: etadot = -decay eta + slack, one eta a channel.'),
    ScenarioKey('communication_trigger.eta0', 'float', '(m/s, m/s, rad/s) s', 'Girard 2015',
                'Kind dynamic: eta(0), the same on every channel.'),
    # ------------------------------------------------------------------ formation
    ScenarioKey('formation', _M, '', '(112)-(122)',
                'How the followers compute their references from the leader\'s pose and '
                'velocity.'),
    ScenarioKey('formation.guidance', _one_of(GUIDANCE_KINDS), '',
                '(113)-(122); Børhaug, Pavlov & Pettersen 2008',
                '`los`: the thesis\'s LOS heading and virtual structure; `slot`: the '
                'slot as a full reference (48); `ilos`: integral LOS.'),
    ScenarioKey('formation.los', _M, '', '(116)',
                'The LOS look-ahead distance Delta = k_D1 + k_D2 sgn(e_x - e_y).'),
    ScenarioKey('formation.los.k_D1', 'float', 'm', '(116)',
                'Delta\'s mean (not given in the thesis).'),
    ScenarioKey('formation.los.k_D2', 'float', 'm', '(116)',
                'Delta\'s switching part, < k_D1 so that Delta > 0 (not given in the '
                'thesis).'),
    ScenarioKey('formation.ilos', _M, '', 'Børhaug, Pavlov & Pettersen 2008',
                'Integral LOS (guidance `ilos`).'),
    ScenarioKey('formation.ilos.sigma', 'float', 'm/s', 'Børhaug, Pavlov & Pettersen 2008',
                'Integral gain: psi_fd = psi_l - atan((e_y + sigma y_int) / Delta); 0 gives '
                'the thesis\'s LOS.'),
    ScenarioKey('formation.shape', _M, '', '(112)',
                'Generates `follower_1` ... `follower_N`, offsets and initial states; '
                'explicit `vehicles` entries win key by key.'),
    ScenarioKey('formation.shape.kind', _one_of(SHAPES), '', '(112)',
                'The slots: a V, abreast, in trail, rows behind the leader, or a circle '
                'about it.', absent='required in a shape'),
    ScenarioKey('formation.shape.followers', 'int', '1', '', 'How many followers.',
                absent='required in a shape'),
    ScenarioKey('formation.shape.spacing', 'float', 'm', '(112)',
                'Distance between neighbouring slots.', absent='required in a shape'),
    ScenarioKey('formation.shape.angle', 'float', 'rad', '(112)',
                'Half-angle of the wedge\'s V (kind wedge).'),
    ScenarioKey('formation.shape.columns', 'int', '1', '(112)', 'Followers a row (kind grid).',
                absent='ceil(sqrt(followers))'),
    ScenarioKey('formation.shape.scatter', 'float', 'm', '',
                'Standard deviation of each follower\'s initial x and y about its slot.'),
    ScenarioKey('formation.shape.seed', 'int', '1', '', 'Seed of the scatter.'),
    # ------------------------------------------------------------------ channel
    ScenarioKey('channel', _M, '', '(124)-(126)',
                'The link that carries the leader\'s broadcasts: ideal (the thesis\'s) or '
                'an acoustic modem.'),
    ScenarioKey('channel.kind', 'str: ideal | acoustic', '', '',
                '`ideal`: every broadcast reaches every follower at the next step, '
                'exact; `acoustic`: a half-duplex modem (every other key then applies).'),
    ScenarioKey('channel.modem', 'str: ' + ' | '.join(MODEM_PRESETS) + ' or null', '',
                'WHOI Micro-Modem',
                'Preset of bit_rate, frame_bytes and preamble; keys given beside it win.'),
    ScenarioKey('channel.bit_rate', 'float', 'bit/s', '', 'The modem\'s bit rate.',
                absent=_REF),
    ScenarioKey('channel.frame_bytes', 'int', 'byte', '',
                'Bytes of a frame on air, whatever the payload.', absent=_REF),
    ScenarioKey('channel.preamble', 'float', 's', '', 'Extra time on air per frame.',
                absent=_REF),
    ScenarioKey('channel.processing_delay', 'float', 's', '',
                'Decoding time after a frame\'s last bit has arrived.'),
    ScenarioKey('channel.sound_speed', 'float', 'm/s', '', 'Speed of sound in the water.'),
    ScenarioKey('channel.max_range', 'float', 'm', '',
                'A frame to a follower farther than this is lost.'),
    ScenarioKey('channel.encoding', _M, '', 'DCCL',
                'How a broadcast is packed: bounded fields for u, v, r, an id and a time '
                'tag.'),
    *(ScenarioKey(f'channel.encoding.{f}', _M, '', 'DCCL',
                  f'The bounded field of {f}.') for f in ('u', 'v', 'r')),
    *(ScenarioKey(f'channel.encoding.{f}.{b}', 'float', unit, 'DCCL', text)
      for f, unit in (('u', 'm/s'), ('v', 'm/s'), ('r', 'rad/s'))
      for b, text in (('min', f'Lowest {f} sent (smaller values are clamped).'),
                      ('max', f'Highest {f} sent (larger values are clamped).'),
                      ('resolution', f'Quantization step of {f}.'))),
    ScenarioKey('channel.encoding.id', 'int', '1', 'DCCL', 'Message id, 0-127.'),
    ScenarioKey('channel.encoding.time_tag_bits', 'int', 'bit', '',
                'Bits of the sample-time tag (0: no tag).'),
    ScenarioKey('channel.encoding.time_tag_resolution', 'float', 's', '',
                'Time step of the sample-time tag.'),
    ScenarioKey('channel.loss', _M, '', '', 'Random packet loss, per follower and packet.'),
    ScenarioKey('channel.loss.model', _one_of(_LOSS_KEYS), '', 'Gilbert 1960; Elliott 1963',
                '`none`; `bernoulli`: independent losses; `gilbert_elliott`: bursts '
                'from a two-state Markov chain.'),
    ScenarioKey('channel.loss.p', 'float', '1', '', 'Loss probability (model bernoulli).',
                absent='required by model bernoulli'),
    ScenarioKey('channel.loss.p_good_to_bad', 'float', '1', 'Gilbert 1960; Elliott 1963',
                'Probability of moving from the good state to the bad before a packet.',
                absent='required by model gilbert_elliott'),
    ScenarioKey('channel.loss.p_bad_to_good', 'float', '1', 'Gilbert 1960; Elliott 1963',
                'Probability of moving from the bad state to the good before a packet.',
                absent='required by model gilbert_elliott'),
    ScenarioKey('channel.loss.loss_good', 'float', '1', 'Gilbert 1960; Elliott 1963',
                'Loss probability in the good state (model gilbert_elliott).'),
    ScenarioKey('channel.loss.loss_bad', 'float', '1', 'Gilbert 1960; Elliott 1963',
                'Loss probability in the bad state (model gilbert_elliott).'),
    ScenarioKey('channel.seed', 'int', '1', '', 'Seed of the run\'s one generator of the '
                'channel\'s draws.'),
    # ------------------------------------------------------------------ current
    ScenarioKey('current', _M, '', 'Fossen 2011, sec. 8.3',
                'An ocean current in the plant only (the controllers do not know it).'),
    ScenarioKey('current.kind', _one_of(CURRENT_KINDS), '', 'Fossen 2011, sec. 8.3',
                '`none`; `constant`; `gauss_markov`: speed and direction as '
                'first-order Gauss-Markov processes.'),
    ScenarioKey('current.speed', 'float', 'm/s', 'Fossen 2011, sec. 8.3',
                'V_c (the mean for gauss_markov).',
                absent='required by kinds constant and gauss_markov'),
    ScenarioKey('current.direction', 'float', 'rad', 'Fossen 2011, sec. 8.3',
                'beta_c: where the water flows to, in the world frame, measured as psi (the '
                'mean for gauss_markov).', absent='required by kinds constant and gauss_markov'),
    ScenarioKey('current.speed_time_constant', 'float', 's', '',
                'Correlation time T_V of the speed (gauss_markov).',
                absent='required by kind gauss_markov'),
    ScenarioKey('current.direction_time_constant', 'float', 's', '',
                'Correlation time T_beta of the direction (gauss_markov).',
                absent='required by kind gauss_markov'),
    ScenarioKey('current.speed_std', 'float', 'm/s', '',
                'Stationary standard deviation of the speed (gauss_markov).',
                absent='required by kind gauss_markov'),
    ScenarioKey('current.direction_std', 'float', 'rad', '',
                'Stationary standard deviation of the direction (gauss_markov).',
                absent='required by kind gauss_markov'),
    ScenarioKey('current.seed', 'int', '1', '', 'Seed of the Gauss-Markov draws.'),
    # ------------------------------------------------------------------ plant model
    ScenarioKey('plant_model', f'{_M} or null', '', '(38)/(40)',
                'The plant\'s own coefficients (model mismatch); the controllers, the '
                'reference and the guidance keep `model`. `null`: the plant is '
                '`model`.'),
    *(ScenarioKey(f'plant_model.{k}', 'float', unit, '(40)',
                  f'The plant\'s {k}; the others stay `model`\'s.',
                  absent=f'`model.{k}`')
      for k, unit in (('a', '1/s'), ('b', '1/s'), ('c', '1'), ('d', '1/s'),
                      ('kappa', '1/m²'))),
    *(ScenarioKey(f'plant_model.{k}', 'float', unit, '(39)',
                  f'The plant\'s {k} (all six of the physical form, no normalized key).',
                  absent='`model`\'s coefficients')
      for k, unit in (('m11', 'kg'), ('m22', 'kg'), ('m33', 'kg m²'), ('d11', 'kg/s'),
                      ('d22', 'kg/s'), ('d33', 'kg m²/s'))),
    ScenarioKey('plant_model.scale', 'float or mapping', '1', '(40)',
                'A factor on every coefficient, or a mapping of some coefficients to '
                'factors; applied last.', absent='none: no factor'),
    *(ScenarioKey(f'plant_model.scale.{k}', 'float', '1', '(40)', f'The factor on {k}.',
                  absent='unscaled')
      for k in ('a', 'b', 'c', 'd', 'kappa')),
    # ------------------------------------------------------------------ sensor noise
    ScenarioKey('sensor_noise', _M, '', '',
                'Seeded white Gaussian noise on every vehicle\'s odometry and the '
                'followers\' sonar; the record keeps the true state.'),
    ScenarioKey('sensor_noise.odometry', _M, '', '',
                'Standard deviations of the odometry\'s channels (0: exact).'),
    *(ScenarioKey(f'sensor_noise.odometry.{k}', 'float', unit, '', f'Sigma of {k}.')
      for k, unit in (('x', 'm'), ('y', 'm'), ('psi', 'rad'), ('u', 'm/s'), ('v', 'm/s'),
                      ('r', 'rad/s'))),
    ScenarioKey('sensor_noise.sonar', _M, '', '',
                'The followers\' sonar of the leader\'s pose: sigmas and dropout.'),
    *(ScenarioKey(f'sensor_noise.sonar.{k}', 'float', unit, '', f'Sigma of the leader\'s {k}.')
      for k, unit in (('x', 'm'), ('y', 'm'), ('psi', 'rad'))),
    ScenarioKey('sensor_noise.sonar.dropout', 'float', '1',
                '', 'Probability that a sonar sample after the first is lost (the follower '
                'holds the last one).'),
    ScenarioKey('sensor_noise.seed', 'int', '1', '',
                'Seed of the vehicles\' noise streams.'),
    # ------------------------------------------------------------------ current compensation
    ScenarioKey('current_compensation', _M, '', 'Kalman 1960; Fossen 2011, ch. 11',
                'A current observer and tracking in the water frame for the chosen '
                'vehicles\' controllers.'),
    ScenarioKey('current_compensation.kind', _one_of(COMPENSATION_KINDS), '',
                'Kalman 1960; Fossen 2011, ch. 11',
                '`none`: the thesis\'s laws; `observer`: estimate the current and track '
                'in the water frame.'),
    ScenarioKey('current_compensation.vehicles', _one_of(COMPENSATED_VEHICLES), '', '',
                'Whose controllers compensate (a single AUV is the leader).'),
    ScenarioKey('current_compensation.velocity_noise', 'float', 'm/s', '(40)',
                'Sigma of the odometry\'s u and v the observer assumes.'),
    ScenarioKey('current_compensation.acceleration_noise', 'float', 'm/s²/√Hz', '(40)',
                'Noise of the observer\'s velocity model.'),
    ScenarioKey('current_compensation.current_walk', 'float', 'm/s/√s', '',
                'How fast the current may change: its random walk.'),
    ScenarioKey('current_compensation.initial_std', 'float', 'm/s', '',
                'Sigma of each current component before the first measurement.'),
    ScenarioKey('current_compensation.min_speed', 'float', 'm/s', '',
                'Below this speed through the water the reference keeps its heading.'),
    # ------------------------------------------------------------------ free running
    ScenarioKey('free', _M, '', '',
                'How the free-running graph (`auv-etc run --free`) samples; lockstep runs '
                'and the engine sample every step.'),
    ScenarioKey('free.odometry_rate', 'float', 'Hz', '',
                'Rate of the plant\'s odometry, 1/(n dt) for a whole n (null: 1/dt).'),
    ScenarioKey('free.sonar_rate', 'float', 'Hz', '',
                'Rate of the followers\' sonar fixes of the leader, 1/(n dt) (null: 1/dt).'),
    # ------------------------------------------------------------------ navigation filter
    ScenarioKey('navigation_filter', _M, '', '(38)/(40); Kalman 1960; Fossen 2011, ch. 11',
                'An extended Kalman filter per vehicle whose estimate replaces the odometry '
                'before the laws and the triggers.'),
    ScenarioKey('navigation_filter.kind', _one_of(FILTER_KINDS), '',
                '(38)/(40); Kalman 1960; Fossen 2011, ch. 11',
                '`none`: the odometry as measured; `ekf`: the filter.'),
    ScenarioKey('navigation_filter.odometry', _M, '', '',
                'The odometry sigmas the filter assumes.'),
    *(ScenarioKey(f'navigation_filter.odometry.{k}', 'float', unit, '',
                  f'Sigma of {k} the filter assumes.', absent=_NAV_NOTE)
      for k, unit in (('x', 'm'), ('y', 'm'), ('psi', 'rad'), ('u', 'm/s'), ('v', 'm/s'),
                      ('r', 'rad/s'))),
    ScenarioKey('navigation_filter.acceleration_noise', _M, '', '(40)',
                'Noise of the filter\'s velocity model.'),
    *(ScenarioKey(f'navigation_filter.acceleration_noise.{k}', 'float', unit, '(40)',
                  f'On {k}.')
      for k, unit in (('u', 'm/s²/√Hz'), ('v', 'm/s²/√Hz'), ('r', 'rad/s²/√Hz'))),
    ScenarioKey('navigation_filter.current_walk', 'float', 'm/s/√s', '',
                'The current\'s random walk the filter assumes.'),
    ScenarioKey('navigation_filter.initial_std', 'float', 'm/s', '',
                'Sigma of the current before the first measurement (and of the '
                'tracked leader\'s drift).'),
    ScenarioKey('navigation_filter.sonar', _M, '', '',
                'Sigmas the follower\'s tracker of the leader\'s pose assumes for its sonar.'),
    *(ScenarioKey(f'navigation_filter.sonar.{k}', 'float', unit, '',
                  f'Sigma of the leader\'s {k}.', absent=_NAV_NOTE)
      for k, unit in (('x', 'm'), ('y', 'm'), ('psi', 'rad'))),
    ScenarioKey('navigation_filter.leader_process', _M, '', '',
                'How fast the tracked leader may leave the last broadcast\'s motion.'),
    ScenarioKey('navigation_filter.leader_process.position', 'float', 'm/√s', '',
                'Random walk of the leader\'s position.'),
    ScenarioKey('navigation_filter.leader_process.heading', 'float', 'rad/√s', '',
                'Random walk of the leader\'s heading.'),
    ScenarioKey('navigation_filter.leader_process.drift', 'float', 'm/s/√s', 'Friedland 1969',
                'Random walk of the leader\'s drift over ground from the broadcast '
                'velocity (a current, a crabbed heading).',
                absent='1e-4 with `communication_trigger.signal: measured`, 0.01 with '
                '`reference` (`auv_sim.scenario.schema.DRIFT_WALK`)'),
    ScenarioKey('navigation_filter.broadcast_age', _one_of(BROADCAST_AGES), '',
                'Larsen et al. 1998',
                '`arrival`: the tracker of the leader takes a broadcast\'s velocity from its '
                'arrival on; `sample`: from its sample time (its time tag), the tracker '
                're-run over the broadcast\'s age with it.'),
)

#: Keys the loader takes from each file before validation (the validators never see them).
LOADER_KEYS = ('base',)

#: Placeholders of keys whose names a file chooses (the segment after ``vehicles``).
_PLACEHOLDER = re.compile(r'^vehicles\.[^.]+')
_NAME = '<name>'

#: Scenarios whose validation reaches every section and sub-section (with every preset;
#: formation_etc with every optional section switched on, so that what is enumerated does
#: not hang on what the presets happen to use), as ``(preset, --set overrides)``.
REACHING: tuple[tuple[str, tuple[str, ...]], ...] = (
    ('formation_etc', (
        'formation.guidance=ilos',
        'formation.ilos={sigma: 0.05}',
        'formation.shape={kind: wedge, followers: 2, spacing: 7.0}',
        'channel={kind: acoustic, modem: micromodem_rate0, loss: {model: gilbert_elliott, '
        'p_good_to_bad: 0.01, p_bad_to_good: 0.5}}',
        'current={kind: gauss_markov, speed: 0.2, direction: 0.0, speed_time_constant: 600.0,'
        ' direction_time_constant: 1200.0, speed_std: 0.05, direction_std: 0.2}',
        'plant_model={scale: {a: 1.05}}',
        'sensor_noise={odometry: {x: 0.1}, sonar: {x: 0.5}}',
        'current_compensation={kind: observer}',
        'navigation_filter={kind: ekf}',
    )),
)


def normalize(key: str) -> str:
    """A concrete dotted key as the table names it (``vehicles.follower_1.offset`` ->
    ``vehicles.<name>.offset``)."""
    return _PLACEHOLDER.sub(f'vehicles.{_NAME}', key)


class _Probe(dict):
    """A mapping of a tree being validated that records the fall-back a validator reads
    for a key it lacks (``get(key, default)``); it survives the validators' deep copy."""

    def __init__(self, path: str, items):
        super().__init__(items)
        self.path = path

    def get(self, key, default=None):
        if key not in self and _FALLBACKS is not None:
            _FALLBACKS.setdefault(normalize(join_key(self.path, key)), []).append(default)
        return super().get(key, default)


_FALLBACKS: dict[str, list] | None = None


def _probed(tree, path: str = ''):
    if isinstance(tree, dict):
        return _Probe(path, {k: _probed(v, join_key(path, k)) for k, v in tree.items()})
    return tree


@contextlib.contextmanager
def _recording():
    """Record, while validating, what every check_mapping allows and every fall-back read."""
    global _FALLBACKS
    allowed: list[tuple[str, tuple[str, ...]]] = []

    def observe(key, keys):
        allowed.append((key, keys))

    validation.MAPPING_OBSERVERS.append(observe)
    _FALLBACKS = {}
    record = {'allowed': allowed, 'fallbacks': _FALLBACKS}
    try:
        yield record
    finally:
        validation.MAPPING_OBSERVERS.remove(observe)
        _FALLBACKS = None


def _reaching_trees():
    """(label, tree, source, origins) of every scenario of :data:`REACHING` and every preset."""
    runs = list(REACHING) + [(name, ()) for name in preset_names()]
    for name, overrides in runs:
        merged = MergedTree.load(name)
        tree = copy.deepcopy(merged.tree)
        for item in overrides:
            apply_override(tree, item)
        label = name + ''.join(f' --set {o}' for o in overrides)
        yield label, tree, merged.source, merged.origins


@lru_cache(maxsize=1)
def _recorded() -> tuple[frozenset[str], dict[str, tuple]]:
    with _recording() as record:
        for label, tree, source, origins in _reaching_trees():
            try:
                scenario_from_dict(_probed(tree), source=source, _origins=origins)
            except ScenarioError as err:
                raise KeyTableError(f'{label}: a scenario that should reach every section '
                                    f'does not validate: {err}') from err
    keys: set[str] = set()
    for path, allowed in record['allowed']:
        path = normalize(path)
        if path:
            keys.add(path)
        keys.update(normalize(join_key(path, k)) for k in allowed)
    fallbacks = {k: tuple(v) for k, v in record['fallbacks'].items()}
    return frozenset(keys), fallbacks


def accepted_keys() -> frozenset[str]:
    """Every key a scenario file accepts, by dotted name (``<name>`` for a vehicle's).

    The allowed keys the validators themselves give :func:`auv_sim.validation.check_mapping`
    while validating the scenarios of :data:`REACHING` and every preset, the paths they
    check as mappings, and :data:`LOADER_KEYS`.

    Raises
    ------
    KeyTableError
        One of those scenarios does not validate (naming it and the error).
    """
    return _recorded()[0] | frozenset(LOADER_KEYS)


def table_drift(table=None, accepted=None) -> tuple[list[str], list[str], list[str]]:
    """(missing, stale, duplicated): keys accepted without a line, lines naming a key not
    accepted, keys with more than one line; each sorted. Defaults as :func:`check_table`'s."""
    table = KEYS if table is None else table
    accepted = accepted_keys() if accepted is None else frozenset(accepted)
    named = [entry.key for entry in table]
    seen: set[str] = set()
    duplicated = sorted({k for k in named if k in seen or seen.add(k)})
    return (sorted(accepted - set(named)), sorted(set(named) - accepted), duplicated)


def check_table(table=None, accepted=None) -> None:
    """Every key the validators accept has exactly one line, and every line names a key
    they accept.

    Parameters
    ----------
    table : sequence of ScenarioKey, optional
        Default :data:`KEYS`.
    accepted : set of str, optional
        Default :func:`accepted_keys`.

    Raises
    ------
    KeyTableError
        Naming the keys without a line, the lines no validator accepts and the keys with
        more than one line.
    """
    missing, stale, duplicated = table_drift(table, accepted)
    problems = []
    if missing:
        problems.append('accepted by the validators but without a line in '
                        f'auv_sim/scenario/keys.py KEYS: {", ".join(missing)}')
    if stale:
        problems.append('lines in KEYS that no validator accepts (or that no scenario of '
                        f'REACHING reaches): {", ".join(stale)}')
    if duplicated:
        problems.append(f'keys with more than one line in KEYS: {", ".join(duplicated)}')
    if problems:
        raise KeyTableError('the scenario key table has drifted from the validators: '
                            + '; '.join(problems))


# --------------------------------------------------------------------------- defaults

class _Required:
    """The default of a key a file must give: one object, kept by copies."""

    def __repr__(self):
        return 'REQUIRED'

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


#: A key a file must give (:func:`defaults`).
REQUIRED = _Required()

#: The smallest file that loads, what a file must give when it has no base of its own
#: (its keys are tested one by one: each is required, or its default is taken without it).
MINIMAL = {
    'dt': 0.01,
    'duration': 1.0,
    'reference': {'kind': 'trajectory', 'segments': [[1.0, 1.0, 0.0]]},
    'vehicles': {'leader': {'initial_state': [0.0, 0.0, 0.0]},
                 'follower_1': {'initial_state': [-5.0, -5.0, 0.0], 'offset': [-5.0, -5.0]}},
}
#: The vehicle that stands for ``<name>`` when a default is looked up.
_STAND_IN = 'follower_1'
#: Sections whose validator takes its dataclass's default for a key it is not given
#: (the loss model's parameters), where neither the tree nor a fall-back read shows it.
_SECTION_DATACLASSES = {'channel.loss': LossConfig}


def _lookup(tree, key: str):
    node = tree
    for part in key.replace(_NAME, _STAND_IN).split('.'):
        if not isinstance(node, dict) or part not in node:
            return MISSING
        node = node[part]
    return node


def _without(tree: dict, key: str) -> dict:
    out = copy.deepcopy(tree)
    *parents, last = key.replace(_NAME, _STAND_IN).split('.')
    node = out
    for part in parents:
        node = node[part]
    del node[last]
    return out


def _file_keys(tree, prefix=''):
    for k, v in tree.items():
        key = join_key(prefix, k)
        yield key
        if isinstance(v, dict):
            yield from _file_keys(v, key)


def _load_tree(tree: dict, folder: Path):
    path = folder / 'minimal.yaml'
    path.write_text(yaml.safe_dump(tree), encoding='utf-8')
    return scenario_to_dict(load_scenario(str(path)))


@lru_cache(maxsize=1)
def _computed_defaults() -> dict[str, object]:
    out: dict[str, object] = {}
    with tempfile.TemporaryDirectory(prefix='scenario_keys_') as folder:
        full = _load_tree(MINIMAL, Path(folder))
        for key in _file_keys(MINIMAL):
            try:
                loaded = _load_tree(_without(MINIMAL, key), Path(folder))
            except ScenarioError:
                out[normalize(key)] = REQUIRED
            else:
                value = _lookup(loaded, key)
                if value is not MISSING:
                    out[normalize(key)] = value
    fallbacks = _recorded()[1]
    for entry in KEYS:
        if entry.key in out:
            continue
        value = _lookup(full, entry.key)
        if value is MISSING:
            seen = fallbacks.get(entry.key, ())
            if seen and all(s is MISSING for s in seen):
                value = REQUIRED
            elif len({repr(s) for s in seen}) == 1 and seen[0] is not MISSING:
                value = copy.deepcopy(seen[0])
        if value is MISSING:
            section, _, name = entry.key.rpartition('.')
            cls = _SECTION_DATACLASSES.get(section)
            if cls is not None and name in {f.name for f in fields(cls)}:
                value = getattr(cls(), name)
        if value is not MISSING:
            out[entry.key] = value
    return out


def defaults() -> dict[str, object]:
    """The value each key of :data:`KEYS` takes when a scenario file leaves it out.

    A key :data:`MINIMAL` gives is left out of it and the file loaded: :data:`REQUIRED`
    if it then fails, else the value loaded. Any other key: its value in the complete tree
    of :data:`MINIMAL` loaded over ``config/thesis.yaml``
    (:func:`~auv_sim.scenario.load.scenario_to_dict`), else the fall-back the validators read
    for it while validating :data:`REACHING` (:data:`REQUIRED` if they read none), else its
    section's dataclass default. A key none of these gives is left out of the result (its
    line says why in :attr:`ScenarioKey.absent`).

    Returns
    -------
    dict
        Key (as in :data:`KEYS`) -> plain value (float, int, str, list, dict, None) or
        :data:`REQUIRED`.
    """
    return copy.deepcopy(_computed_defaults())


def default_text(entry: ScenarioKey, computed: dict | None = None) -> str:
    """The default of a line as the reference shows it: the line's own word where the
    default is not one value, ``—`` (required) where a file must give it, else the value
    in YAML.

    Raises
    ------
    KeyTableError
        The key has no computed default and its line does not say why.
    """
    if entry.absent:
        return f'— ({entry.absent})'
    computed = defaults() if computed is None else computed
    if entry.key not in computed:
        raise KeyTableError(f'{entry.key}: no default found in the code and its line in '
                            'auv_sim/scenario/keys.py KEYS gives no absent= note saying why')
    value = computed[entry.key]
    if value is REQUIRED:
        return '— (required)'
    if isinstance(value, dict):
        return 'see its keys'
    return f'`{format_value(value)}`'


def format_value(value) -> str:
    """A plain value in YAML flow style (``0.01``, ``[0.1, 0.1]``, ``null``, ``''``)."""
    if value is None:
        return 'null'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        if math.isinf(value):
            return '.inf' if value > 0 else '-.inf'
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(format_value(v) for v in value) + ']'
    if isinstance(value, str):
        return value if value else "''"
    return str(value)
