"""Scenario loading, bases and merge, overrides, validation and the dict round trip."""
import copy
import dataclasses
import math
import os
import shutil
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import pytest
import yaml

from auv_sim.scenario import (ActuatorTriggerConfig, AuvEtcError, CommunicationTriggerConfig,
                              LosConfig, ScenarioError, ScenarioWarning, load_scenario,
                              model_from_physical, preset_names, resolve_preset,
                              scenario_from_dict, scenario_to_dict)

ROOT = Path(__file__).resolve().parents[1]
EXE = Path(sys.executable).parent / 'auv-etc'
if not EXE.exists():
    EXE = ROOT / '.venv' / 'bin' / 'auv-etc'

PRESETS = ('stabilize', 'track', 'stabilize_etc', 'track_etc', 'formation', 'formation_etc')


def test_presets_listed_and_resolvable():
    assert set(PRESETS) <= set(preset_names())
    assert 'thesis' not in preset_names()  # the implicit base is not a runnable scenario
    with pytest.raises(ScenarioError, match="'thesis': .*thesis.yaml holds the thesis values"):
        load_scenario('thesis')
    for name in PRESETS:
        assert resolve_preset(name).name == f'{name}.yaml'


#: The thesis's setups (reading notes, "Parameters used in the thesis simulations"), written
#: out in full; the values the thesis leaves open are the project's: dt, the periodic
#: triggers' periods, min_interval 0 (one sample), the LOS constants and the reference start.
THESIS_SECTIONS = {
    'model': {'a': 0.179, 'b': 0.561, 'c': 0.604, 'd': 0.126, 'kappa': -8.32e-4},
    'limits': {'surge_force_limit': 6.0, 'yaw_moment_limit': 3.0},
    # omega_g: (59) as printed, g'' = -k_g u_d^2 g' - g
    'gains': {'k_r': 0.5, 'k_u': 5.0, 'k_delta': 1.8, 'C_delta': 2.0, 'k_h': 50.0, 'k_g': 2.0,
              'omega_g': 1.0},
    # theta, decay, eta0: the dynamic rule's keys (issue 18.3), unused by the thesis's kinds
    'actuator_trigger': {'kind': 'continuous', 'C': [0.1, 0.1], 'D': [0.003, 0.003],
                         'period': 0.1, 'min_interval': 0.0, 'theta': 1.0, 'decay': 1.0,
                         'eta0': 0.0},
    'communication_trigger': {'kind': 'continuous', 'A': [0.01, 0.005, 0.005],
                              'B': [0.005, 0.005, 0.005], 'period': 1.0, 'min_interval': 0.0,
                              'signal': 'measured', 'theta': 1.0, 'decay': 1.0, 'eta0': 0.0},
    # ilos: integral LOS's gain (m/s), unused by the thesis's guidance (los)
    'formation': {'los': {'k_D1': 3.0, 'k_D2': 1.0}, 'guidance': 'los',
                  'ilos': {'sigma': 0.05}},
    # the thesis's link: next step, exact, lossless (issue 10's default)
    'channel': {'kind': 'ideal', 'modem': None, 'bit_rate': 80.0, 'frame_bytes': 32,
                'preamble': 0.0, 'processing_delay': 0.3, 'sound_speed': 1500.0,
                'max_range': 2000.0,
                'encoding': {'u': {'min': -3.0, 'max': 3.0, 'resolution': 0.01},
                             'v': {'min': -1.0, 'max': 1.0, 'resolution': 0.01},
                             'r': {'min': -1.0, 'max': 1.0, 'resolution': 0.001},
                             'id': 124, 'time_tag_bits': 8, 'time_tag_resolution': 0.1},
                'loss': {'model': 'none'}, 'seed': 0},
}
AT_REST = [0.0, 0.0, 0.0]


def thesis_setup(name):
    """The complete tree of preset ``name``, from the thesis's numbers alone."""
    tree = copy.deepcopy(THESIS_SECTIONS)
    tree.update(scenario=name, dt=0.01, duration=400.0)
    if name.startswith('stabilize'):
        tree['reference'] = {'kind': 'goal', 'start': [0.0, 0.0, 0.0], 'segments': [],
                             'goal': [0.5, 0.5, 0.2]}
    else:
        tree['reference'] = {'kind': 'trajectory', 'start': [0.0, 0.0, 0.0],
                             'segments': [[100.0, 1.0, 0.0], [400.0, 1.0, 0.02]], 'goal': None}
    if name.startswith('formation'):
        tree['vehicles'] = {
            'leader': {'initial_state': [15.0, 15.0, 0.7] + AT_REST},
            'follower_1': {'initial_state': [10.0, 10.0, 0.7] + AT_REST, 'offset': [-5.0, -5.0]},
            'follower_2': {'initial_state': [20.0, 20.0, 0.7] + AT_REST, 'offset': [-5.0, 5.0]}}
    else:
        tree['vehicles'] = {'auv': {'initial_state': [15.0, 15.0, 0.7] + AT_REST}}
    if name == 'formation_etc':
        tree['communication_trigger']['kind'] = 'joint'
    elif name.endswith('_etc'):
        tree['actuator_trigger']['kind'] = 'relative'
    return tree


@pytest.mark.parametrize('name', PRESETS)
def test_presets_are_exactly_the_thesis_setups(name):
    # Every field of every preset, whichever files (bases, thesis.yaml) it is spread over.
    # Keys added to the layout later (not part of the thesis's setups) are not compared.
    s = load_scenario(name)
    tree = scenario_to_dict(s)
    expected = thesis_setup(name)
    assert {k: tree[k] for k in expected} == expected
    assert s.description and s.steps == 40000
    assert s.model.c / s.model.b == pytest.approx(1.07665, abs=1e-5)


@pytest.mark.parametrize('name', preset_names())
def test_dict_round_trip_is_exact(name):
    s = load_scenario(name, ['dt=0.005', 'actuator_trigger.C=[0.2, 0.3]'])
    tree = scenario_to_dict(s)
    # Through YAML text too, as the ROS-graph helper may do.
    again = scenario_from_dict(yaml.safe_load(yaml.safe_dump(tree)), source=s.source)
    assert again == s
    assert scenario_to_dict(again) == tree
    assert s.raw == tree


def test_overrides_values_and_indices():
    s = load_scenario('formation_etc', [
        'vehicles.follower_1.offset=[-4,-4]', 'actuator_trigger.C=[0.2,0.2]',
        'actuator_trigger.kind=relative', 'communication_trigger.A.0=0.02',
        'communication_trigger.B[2]=0.001', 'duration=1.5', 'formation.los.k_D1=4'])
    assert s.followers[0].offset == (-4.0, -4.0)
    assert s.actuator_trigger.C == (0.2, 0.2) and s.actuator_trigger.kind == 'relative'
    assert s.communication_trigger.A == (0.02, 0.005, 0.005)
    assert s.communication_trigger.B == (0.005, 0.005, 0.001)
    assert s.duration == 1.5 and s.steps == 150 and s.los.k_D1 == 4.0


def test_override_exponent_without_dot_is_a_float():
    assert load_scenario('track', ['dt=5e-3']).dt == 0.005


@pytest.mark.parametrize('override, key, why', [
    ('dt=0', "'dt' = 0", 'must be > 0'),
    ('dt=-0.01', "'dt' = -0.01", 'must be > 0'),
    ('duration=0.001', "'duration' = 0.001", 'must be >= dt'),
    ('limits.yaw_moment_limit=-3', "'limits.yaw_moment_limit' = -3", 'must be > 0'),
    ('actuator_trigger.D=[0.003,-1]', "'actuator_trigger.D[1]' = -1", 'must be >= 0'),
    ('communication_trigger.A=[0.01,-0.1,0]', "'communication_trigger.A[1]' = -0.1",
     'must be >= 0'),
    ('actuator_trigger.kind=sometimes', "'actuator_trigger.kind' = 'sometimes'",
     'must be one of continuous, relative, dynamic, periodic'),
    ('communication_trigger.kind=each', "'communication_trigger.kind' = 'each'",
     'must be one of continuous, joint, dynamic, periodic'),
    ('vehicles.follower_2.offset=null', "'vehicles.follower_2.offset' = None",
     'must be a list of 2 numbers'),
    ('gains.k_u=.nan', "'gains.k_u' = nan", 'must be finite'),
    ('gains.k_h=.inf', "'gains.k_h' = inf", 'must be finite'),
    ('dt="0.01"', "'dt' = '0.01'", 'must be a number'),
    ('dt=true', "'dt' = True", 'must be a number'),
    ('warp=9', "'warp' = 9", 'unknown key'),
    ('gains.k_x=1', "'gains.k_x' = 1", 'unknown key'),
    ('reference.segments=[[100,1,0],[100,1,0.02]]', "'reference.segments[1][0]' = 100",
     'increasing'),
    ('reference.kind=circle', "'reference.kind' = 'circle'", 'must be one of'),
    ('vehicles.follower_1.initial_state=[1,2]', "'vehicles.follower_1.initial_state' = [1, 2]",
     'list of 3 or 6 numbers'),
    ('formation.los.k_D2=3', "'formation.los.k_D2' = 3", 'must be < k_D1'),
    ('actuator_trigger.period=0', "'actuator_trigger.period' = 0", 'must be > 0'),
    # issue 17's keys
    ('formation.guidance=pursuit', "'formation.guidance' = 'pursuit'",
     'must be one of los, slot'),
    ('formation.guidance=1', "'formation.guidance' = 1", 'must be a string'),
    # integral LOS
    ('formation.guidance=ILOS', "'formation.guidance' = 'ILOS'",
     'must be one of los, slot, ilos'),
    ('formation.ilos.sigma=-0.1', "'formation.ilos.sigma' = -0.1", 'must be >= 0'),
    ('formation.ilos.sigma=.inf', "'formation.ilos.sigma' = inf", 'must be finite'),
    ('formation.ilos.sigma=fast', "'formation.ilos.sigma' = 'fast'", 'must be a number'),
    ('formation.ilos.sigma=null', "'formation.ilos.sigma' = None", 'must be a number'),
    ('formation.ilos.gain=1', "'formation.ilos.gain' = 1", 'unknown key'),
    ('formation.ilos=0.1', "'formation.ilos' = 0.1", 'must be a mapping'),
    ('communication_trigger.signal=odometry', "'communication_trigger.signal' = 'odometry'",
     'must be one of measured, reference'),
    ('gains.omega_g=0', "'gains.omega_g' = 0", 'must be > 0'),
    ('gains.omega_g=-0.5', "'gains.omega_g' = -0.5", 'must be > 0'),
    ('gains.omega_g=.inf', "'gains.omega_g' = inf", 'must be finite'),
    # issue 18.3: Girard's dynamic rule
    ('actuator_trigger.theta=0', "'actuator_trigger.theta' = 0", 'must be > 0'),
    ('actuator_trigger.theta=.inf', "'actuator_trigger.theta' = inf", 'must be finite'),
    ('actuator_trigger.decay=-1', "'actuator_trigger.decay' = -1", 'must be >= 0'),
    ('actuator_trigger.eta0=-0.1', "'actuator_trigger.eta0' = -0.1", 'must be >= 0'),
    ('actuator_trigger.eta0=x', "'actuator_trigger.eta0' = 'x'", 'must be a number'),
    ('communication_trigger.theta=-2', "'communication_trigger.theta' = -2", 'must be > 0'),
    ('communication_trigger.decay=.nan', "'communication_trigger.decay' = nan",
     'must be finite'),
    ('communication_trigger.eta0=-1', "'communication_trigger.eta0' = -1", 'must be >= 0'),
    ('communication_trigger.lambda=1', "'communication_trigger.lambda' = 1", 'unknown key'),
])
def test_invalid_values_name_file_key_and_value(override, key, why):
    with pytest.raises(ScenarioError) as info:
        load_scenario('formation_etc', [override])
    text = str(info.value)
    assert 'formation_etc.yaml' in text
    assert f'--set {override}' in text
    assert f'key {key}' in text
    assert why in text
    assert isinstance(info.value, AuvEtcError)


@pytest.mark.parametrize('override, key, why', [
    ('channel.kind=radio', "'channel.kind' = 'radio'", 'must be ideal or acoustic'),
    ('channel.loss={model: bernoulli, p: 2}', "'channel.loss.p' = 2", 'must be <= 1'),
    ('channel.modem=rate9', "'channel.modem' = 'rate9'", 'no such preset'),
    ('channel.frame_bytes=4', "'channel.frame_bytes' = 4", 'smaller than the encoded'),
    ('channel.warp=1', "'channel.warp' = 1", 'unknown key'),
    ('channel=3', "'channel' = 3", 'must be a mapping'),
])
def test_invalid_channel_names_file_key_and_value(override, key, why):
    with pytest.raises(ScenarioError) as info:
        load_scenario('formation_etc', [override])
    text = str(info.value)
    assert f'formation_etc.yaml (--set {override}): key {key}' in text and why in text


def test_channel_section_inherited_through_base_and_round_trips(tmp_path):
    (tmp_path / 'sea.yaml').write_text(textwrap.dedent('''\
        base: formation_etc
        channel: {kind: acoustic, modem: modem_500, loss: {model: bernoulli, p: 0.1}, seed: 7}
        '''))
    (tmp_path / 'top.yaml').write_text('base: sea.yaml\nchannel: {processing_delay: 0.5}\n')
    s = load_scenario(str(tmp_path / 'top.yaml'))
    ch = s.channel
    assert (ch.kind, ch.modem, ch.bit_rate, ch.frame_bytes) == ('acoustic', 'modem_500',
                                                                500.0, 32)
    assert (ch.loss.model, ch.loss.p, ch.seed, ch.processing_delay) == ('bernoulli', 0.1, 7,
                                                                        0.5)
    tree = scenario_to_dict(s)
    assert scenario_from_dict(yaml.safe_load(yaml.safe_dump(tree)), source=s.source) == s
    # a bad value is reported against the file that gave it, here the base
    (tmp_path / 'sea.yaml').write_text('base: formation_etc\nchannel: {bit_rate: -1}\n')
    with pytest.raises(ScenarioError, match=r"sea.yaml \(base of .*top.yaml\): key "
                                            r"'channel.bit_rate' = -1: must be > 0"):
        load_scenario(str(tmp_path / 'top.yaml'))
    with pytest.raises(ScenarioError, match="'channel.kind' = 'acoustic': .*needs a formation"):
        load_scenario('track', ['channel.kind=acoustic'])


def test_sea_sections_default_off_in_every_preset():
    for name in PRESETS:
        tree = scenario_to_dict(load_scenario(name))
        assert tree['current'] == {'kind': 'none'} and tree['plant_model'] is None
        assert tree['sensor_noise'] == {
            'odometry': dict.fromkeys(('x', 'y', 'psi', 'u', 'v', 'r'), 0.0),
            'sonar': {'x': 0.0, 'y': 0.0, 'psi': 0.0, 'dropout': 0.0}, 'seed': 0}


@pytest.mark.parametrize('overrides, expected', [
    # normalized keys replace the model's one by one
    (['plant_model={a: 0.2, kappa: -0.001}'], dict(a=0.2, kappa=-0.001)),
    # a number scales every coefficient, a mapping some, after the absolute keys
    (['plant_model.scale=1.05'], {k: 1.05 * v for k, v in THESIS_SECTIONS['model'].items()}),
    (['plant_model={d: 0.2, scale: {d: 0.5, b: 2}}'], dict(d=0.1, b=2 * 0.561)),
    # the physical form: the definitions under (40)
    (['plant_model={m11: 200, m22: 250, m33: 80, d11: 40, d22: 150, d33: 20}'],
     dict(a=0.2, b=0.6, c=0.8, d=0.25, kappa=-50 / 80)),
])
def test_plant_model_forms_resolve_to_absolute_coefficients(overrides, expected):
    s = load_scenario('track', overrides)
    want = {**THESIS_SECTIONS['model'], **expected}
    assert {k: getattr(s.plant_model, k) for k in want} == pytest.approx(want, rel=1e-15)
    assert s.model == load_scenario('track').model          # the controllers' nominal
    tree = scenario_to_dict(s)
    assert tree['plant_model'] == pytest.approx(want, rel=1e-15)
    assert scenario_from_dict(yaml.safe_load(yaml.safe_dump(tree)), source=s.source) == s


@pytest.mark.parametrize('overrides, drift', [
    ([], 1e-4),
    (['communication_trigger.signal=reference'], 0.01),
    (['communication_trigger.signal=reference', 'navigation_filter.leader_process.drift=0.003'],
     0.003),
])
def test_the_tracker_s_drift_follows_the_signal_and_round_trips(overrides, drift):
    """The drift's walk defaults by what the link samples (DRIFT_WALK); a value given
    survives the dict the graph's nodes are started with."""
    s = load_scenario('formation_etc_sea', ['navigation_filter.kind=ekf'] + overrides)
    assert s.navigation_filter.leader_process == (0.01, 0.0005, drift)
    tree = scenario_to_dict(s)
    assert tree['navigation_filter']['leader_process']['drift'] == drift
    again = scenario_from_dict(yaml.safe_load(yaml.safe_dump(tree)), source=s.source)
    assert again == s


def test_sea_sections_round_trip_and_come_from_a_base(tmp_path):
    (tmp_path / 'sea.yaml').write_text(textwrap.dedent('''\
        base: formation_etc
        current: {kind: gauss_markov, speed: 0.2, direction: 1.5, speed_time_constant: 600,
                  direction_time_constant: 1200, speed_std: 0.05, direction_std: 0.2, seed: 7}
        plant_model: {a: 0.2}
        sensor_noise: {odometry: {x: 0.1}, sonar: {dropout: 0.05}, seed: 3}
        '''))
    # the physical form over the base's normalized keys replaces them (as in model:)
    (tmp_path / 'top.yaml').write_text(
        'base: sea.yaml\nplant_model: {m11: 200, m22: 250, m33: 80, d11: 40, d22: 150, '
        'd33: 20}\n')
    s = load_scenario(str(tmp_path / 'top.yaml'))
    assert (s.current.kind, s.current.speed, s.current.seed) == ('gauss_markov', 0.2, 7)
    assert s.plant_model.a == pytest.approx(0.2) and s.plant_model.c == pytest.approx(0.8)
    assert s.sensor_noise.odometry_std[0] == 0.1 and s.sensor_noise.enabled
    tree = scenario_to_dict(s)
    again = scenario_from_dict(yaml.safe_load(yaml.safe_dump(tree)), source=s.source)
    assert again == s and scenario_to_dict(again) == tree
    # a bad value is reported against the file that gave it, here the base
    (tmp_path / 'sea.yaml').write_text('base: formation_etc\nsensor_noise: {seed: -1}\n')
    with pytest.raises(ScenarioError, match=r"sea.yaml \(base of .*top.yaml\): key "
                                            r"'sensor_noise.seed' = -1: must be an integer"):
        load_scenario(str(tmp_path / 'top.yaml'))


@pytest.mark.parametrize('override, key, why', [
    ('current={kind: constant, speed: 0.2}', "'current.direction' = <missing>",
     'required for kind constant'),
    ('current.speed_std=0.1', "'current.speed_std' = 0.1", 'not used by kind none'),
    ('plant_model={m11: 200}', "'plant_model.m22' = <missing>", 'needs all of m11'),
    ('plant_model.scale=-1', "'plant_model.scale' = -1", 'must be > 0'),
    ('plant_model.kappa=.inf', "'plant_model.kappa' = inf", 'must be finite'),
    ('sensor_noise.sonar.psi=x', "'sensor_noise.sonar.psi' = 'x'", 'must be a number'),
    ('sensor_noise=[1]', "'sensor_noise' = [1]", 'must be a mapping'),
])
def test_invalid_sea_sections_name_file_key_and_value(override, key, why):
    with pytest.raises(ScenarioError) as info:
        load_scenario('formation_etc', [override])
    text = str(info.value)
    assert f'formation_etc.yaml (--set {override}): key {key}' in text and why in text


def test_missing_follower_offset_in_file(tmp_path):
    tree = scenario_to_dict(load_scenario('formation'))
    del tree['vehicles']['follower_2']['offset']
    path = tmp_path / 'broken.yaml'
    path.write_text(yaml.safe_dump(tree))
    with pytest.raises(ScenarioError, match=r"broken\.yaml: key 'vehicles\.follower_2\.offset'"
                       r" = <missing>: required: every follower needs its offset"):
        load_scenario(str(path))


@pytest.mark.parametrize('mutate, match', [
    (lambda t: t['vehicles'].update(auv=t['vehicles'].pop('leader')), "'auv' is the single"),
    (lambda t: t['vehicles'].update(boat_7={'initial_state': [0, 0, 0]}), 'vehicle names'),
    (lambda t: [t['vehicles'].pop(k) for k in ('follower_1', 'follower_2')], 'needs at least'),
    (lambda t: t['vehicles'].pop('leader'), 'followers need a leader'),
    (lambda t: t['vehicles']['leader'].update(offset=[1, 1]), 'only followers'),
    (lambda t: t['reference'].update(kind='goal'), 'kind goal needs goal'),
    (lambda t: t.pop('dt'), "'dt' = <missing>: required"),
    (lambda t: t.update(model={'a': 1}), 'needs all of a, b, c, d, kappa'),
])
def test_structural_errors(mutate, match):
    tree = scenario_to_dict(load_scenario('formation_etc'))
    mutate(tree)
    with pytest.raises(ScenarioError, match=match) as info:
        scenario_from_dict(tree, source='mine.yaml')
    assert str(info.value).startswith('mine.yaml')


def test_communication_trigger_needs_formation():
    with pytest.raises(ScenarioError, match='needs a formation'):
        load_scenario('track', ['communication_trigger.kind=joint'])


def test_bad_override_syntax_and_unknown_preset():
    with pytest.raises(ScenarioError, match='expected key.path=value'):
        load_scenario('track', ['dt'])
    with pytest.raises(ScenarioError, match='no such list element'):
        load_scenario('track', ['actuator_trigger.C.7=1'])
    with pytest.raises(ScenarioError, match='no such scenario preset'):
        load_scenario('no_such_preset')
    with pytest.raises(ScenarioError, match='not found'):
        load_scenario('/nonexistent/x.yaml')


def test_yaml_errors_name_the_file(tmp_path):
    dup = tmp_path / 'dup.yaml'
    dup.write_text('dt: 0.01\ndt: 0.02\n')
    with pytest.raises(ScenarioError, match="dup.yaml: invalid YAML: duplicate key 'dt'"):
        load_scenario(str(dup))
    junk = tmp_path / 'junk.yaml'
    junk.write_text('- 1\n- 2\n')
    with pytest.raises(ScenarioError, match='must be a YAML mapping'):
        load_scenario(str(junk))


PHYSICAL_PRINTED = dict(m11=120e3, m22=172.9e3, m33=636e5, d11=215e2, d22=97e3, d33=636e5)


def test_physical_model_only():
    tree = scenario_to_dict(load_scenario('track'))
    tree['model'] = dict(PHYSICAL_PRINTED, d33=8.02e6)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        s = scenario_from_dict(tree, source='phys.yaml')
    ref = model_from_physical(**tree['model'])
    assert s.model == ref
    assert s.model.c == pytest.approx(120 / 172.9)
    assert s.model.a == pytest.approx(0.179, rel=2e-3)
    assert s.model.kappa == pytest.approx(-8.32e-4, rel=2e-3)


def test_both_model_forms_disagree_warns_and_normalized_wins():
    overrides = [f'model.{k}={v!r}' for k, v in PHYSICAL_PRINTED.items()]
    with pytest.warns(ScenarioWarning) as rec:
        s = load_scenario('track', overrides)
    text = ' '.join(str(w.message) for w in rec)
    assert 'c = 0.604' in text and '0.694' in text
    assert 'd = 0.126' in text
    assert 'a = ' not in text  # a agrees within rounding
    assert s.model.c == 0.604 and s.model.d == 0.126


def test_both_model_forms_agree_no_warning():
    overrides = [f'model.{k}={v!r}' for k, v in PHYSICAL_PRINTED.items()]
    overrides += ['model.c=0.694', f'model.d={1.0!r}']
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        s = load_scenario('track', overrides)
    assert s.model.c == 0.694 and math.isfinite(s.model.kappa)


# --------------------------------------------------------------------------- bases and merge

def write(folder, name, text):
    path = Path(folder) / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))
    return path


MINIMAL = '''\
    dt: 0.02
    duration: 10.0
    reference: {kind: goal, goal: [1.0, 2.0, 0.3]}
    vehicles:
      auv: {initial_state: [0.0, 0.0, 0.0]}
    '''


def test_file_without_model_takes_the_thesis_values(tmp_path):
    path = write(tmp_path, 'mine.yaml', MINIMAL)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        s = load_scenario(str(path))
    tree = scenario_to_dict(s)
    assert {k: tree[k] for k in THESIS_SECTIONS} == THESIS_SECTIONS
    assert (s.name, s.description, s.source) == ('mine', '', str(path))
    assert (s.dt, s.duration, s.reference.goal) == (0.02, 10.0, (1.0, 2.0, 0.3))
    assert s.vehicles[0].initial_state == (0.0,) * 6
    # the dataclasses' own defaults (direct construction) are the thesis's as well
    assert s.actuator_trigger == ActuatorTriggerConfig()
    assert s.communication_trigger == CommunicationTriggerConfig()
    assert s.los == LosConfig()


@pytest.mark.parametrize('drop, key', [
    ('dt', "'dt' = <missing>: required"),
    ('reference', "'reference' = <missing>: required"),
    ('vehicles', "'vehicles' = <missing>: must be a non-empty mapping"),
])
def test_sections_without_a_thesis_value_are_required(tmp_path, drop, key):
    tree = yaml.safe_load(textwrap.dedent(MINIMAL))
    del tree[drop]
    path = tmp_path / 'mine.yaml'
    path.write_text(yaml.safe_dump(tree))
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    assert str(info.value).startswith(f'{path}: key {key}')


def test_deep_merge_vehicles_by_name_lists_whole(tmp_path):
    path = write(tmp_path, 'mine.yaml', '''\
        base: formation_etc
        duration: 150.0
        reference:
          segments: [[150.0, 0.5, 0.0]]          # replaces both segments
        actuator_trigger: {C: [0.2, 0.3]}        # replaces the list, keeps the kind
        vehicles:
          follower_1: {offset: [-4.0, -4.0]}     # merged over the base's follower_1
          follower_3: {initial_state: [5.0, 5.0, 0.0], offset: [-10.0, 0.0]}   # added
        ''')
    s = load_scenario(str(path))
    base = load_scenario('formation_etc')
    assert (s.name, s.description, s.duration) == ('mine', '', 150.0)
    assert s.reference.segments == ((150.0, 0.5, 0.0),)
    assert s.reference.start == base.reference.start and s.reference.kind == 'trajectory'
    assert s.actuator_trigger.C == (0.2, 0.3) and s.actuator_trigger.D == (0.003, 0.003)
    assert s.communication_trigger == base.communication_trigger  # joint, from formation_etc
    assert [v.name for v in s.vehicles] == ['leader', 'follower_1', 'follower_2', 'follower_3']
    f1, f2, f3 = s.followers
    assert f1.offset == (-4.0, -4.0) and f1.initial_state == base.followers[0].initial_state
    assert f2 == base.followers[1]
    assert f3.offset == (-10.0, 0.0) and f3.initial_state == (5.0, 5.0, 0.0, 0.0, 0.0, 0.0)
    assert s.leader == base.leader and s.model == base.model and s.gains == base.gains


def test_null_removes_an_inherited_key(tmp_path):
    path = write(tmp_path, 'pair.yaml', '''\
        base: formation
        vehicles: {follower_2: null}
        ''')
    s = load_scenario(str(path))
    assert [v.name for v in s.vehicles] == ['leader', 'follower_1']


def test_physical_model_replaces_the_inherited_normalized_one(tmp_path):
    phys = dict(m11=120e3, m22=172.9e3, m33=636e5, d11=215e2, d22=97e3, d33=8.02e6)
    path = write(tmp_path, 'phys.yaml', 'base: track\nmodel: ' + yaml.safe_dump(
        phys, default_flow_style=True))
    with warnings.catch_warnings():
        warnings.simplefilter('error')  # no "both forms disagree" warning: one form only
        s = load_scenario(str(path))
    assert s.model == model_from_physical(**phys)
    # one coefficient over the base merges into the base's normalized form
    path = write(tmp_path, 'c.yaml', 'base: track\nmodel: {c: 0.694}\n')
    m = load_scenario(str(path)).model
    assert (m.a, m.b, m.c, m.d, m.kappa) == (0.179, 0.561, 0.694, 0.126, -8.32e-4)


def test_chained_bases_and_relative_paths(tmp_path, monkeypatch):
    write(tmp_path, 'common/team.yaml', '''\
        base: formation_etc                      # a preset, by name
        gains: {k_u: 4.0}
        vehicles:
          follower_1: {offset: [-6.0, -6.0]}
        ''')
    write(tmp_path, 'common/slow.yaml', '''\
        base: team.yaml                          # beside slow.yaml, not the working folder
        gains: {k_r: 0.4}
        reference: {segments: [[400.0, 0.5, 0.0]]}
        ''')
    path = write(tmp_path, 'runs/mine.yaml', '''\
        base: ../common/slow.yaml
        gains: {k_h: 40.0}
        ''')
    monkeypatch.chdir(ROOT)  # relative to the including file, whatever the working folder
    s = load_scenario(str(path))
    g = s.gains
    assert (g.k_u, g.k_r, g.k_h, g.k_delta) == (4.0, 0.4, 40.0, 1.8)
    assert s.reference.segments == ((400.0, 0.5, 0.0),)
    assert s.followers[0].offset == (-6.0, -6.0) and s.followers[1].offset == (-5.0, 5.0)
    assert s.communication_trigger.kind == 'joint' and s.name == 'mine'


def test_base_cycle_names_the_files(tmp_path):
    a = write(tmp_path, 'a.yaml', 'base: b.yaml\ndt: 0.01\n')
    b = write(tmp_path, 'b.yaml', 'base: ./a.yaml\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(a))
    assert str(info.value) == f'{a}: base cycle: {a} -> {b} -> {a}'
    me = write(tmp_path, 'me.yaml', 'base: me.yaml\n')
    with pytest.raises(ScenarioError, match='base cycle'):
        load_scenario(str(me))


@pytest.mark.parametrize('base, why', [
    ('nowhere.yaml', 'base file {folder}/nowhere.yaml not found'),
    ('no_such_preset', 'no such preset (presets: formation, formation_10'),
    (5, 'must be a preset name or the path of a YAML file'),
])
def test_bad_base_exit_2_through_sim_and_show(tmp_path, base, why):
    path = write(tmp_path, 'mine.yaml', f'base: {base}\n')
    for command in ('sim', 'show'):
        p = subprocess.run([str(EXE), command, str(path)], capture_output=True, text=True,
                           timeout=60, cwd=ROOT)
        assert p.returncode == 2 and p.stdout == '' and 'Traceback' not in p.stderr
        assert f"{path}: key 'base' = {base!r}: " in p.stderr
        assert why.format(folder=tmp_path) in p.stderr


@pytest.mark.parametrize('where', ['base', 'child', 'set'])
def test_error_names_the_file_the_bad_value_came_from(tmp_path, where):
    base = write(tmp_path, 'base.yaml', 'base: track\ngains: {k_u: %s}\n'
                 % ('-1.0' if where == 'base' else '4.0'))
    child = write(tmp_path, 'child.yaml', 'base: base.yaml\ngains: {k_r: %s}\n'
                  % ('-1.0' if where == 'child' else '0.4'))
    overrides = ['gains.k_delta=-1'] if where == 'set' else []
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(child), overrides)
    expected = {
        'base': f"{base} (base of {child}): key 'gains.k_u' = -1.0: must be > 0",
        'child': f"{child}: key 'gains.k_r' = -1.0: must be > 0",
        'set': f"{child} (--set gains.k_delta=-1): key 'gains.k_delta' = -1: must be >= 0",
    }[where]
    assert str(info.value) == expected


def test_set_applies_after_the_merge(tmp_path):
    path = write(tmp_path, 'mine.yaml', '''\
        base: track_etc
        actuator_trigger: {C: [0.2, 0.2]}
        ''')
    s = load_scenario(str(path), ['actuator_trigger.C.0=0.3', 'actuator_trigger.D[1]=0.01',
                                  'vehicles.auv.initial_state=[1, 2, 3]'])
    assert s.actuator_trigger.C == (0.3, 0.2)          # the child's list, one element set
    assert s.actuator_trigger.D == (0.003, 0.01)       # the thesis's list, one element set
    assert s.actuator_trigger.kind == 'relative'       # track_etc's
    assert s.vehicles[0].initial_state == (1.0, 2.0, 3.0, 0.0, 0.0, 0.0)
    with pytest.raises(ScenarioError, match=r"\(--set actuator_trigger\.D\[1\]=-1\): key "
                       r"'actuator_trigger\.D\[1\]' = -1"):
        load_scenario(str(path), ['actuator_trigger.D[1]=-1'])
    # an element the --set did not touch still names the file
    write(tmp_path, 'mine.yaml', 'base: track_etc\nactuator_trigger: {C: [0.2, -2]}\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path), ['actuator_trigger.C.0=0.3'])
    assert str(info.value) == f"{path}: key 'actuator_trigger.C[1]' = -2: must be >= 0"


def test_show_prints_the_merged_scenario_and_it_round_trips(tmp_path):
    path = write(tmp_path, 'mine.yaml', '''\
        base: formation_etc
        vehicles:
          follower_1: {offset: [-4.0, -4.0]}
        ''')
    overrides = ['duration=20', 'communication_trigger.A.0=0.02']
    p = subprocess.run([str(EXE), 'show', str(path), *sum((['--set', o] for o in overrides),
                                                         [])],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith(f'# {path}\n')
    shown = yaml.safe_load(p.stdout)
    expected = load_scenario(str(path), overrides)
    assert shown == scenario_to_dict(expected)
    assert 'base' not in shown and shown['vehicles']['follower_1']['offset'] == [-4.0, -4.0]
    again = tmp_path / 'shown.yaml'
    again.write_text(p.stdout)
    assert load_scenario(str(again)) == dataclasses.replace(expected, source=str(again))


def test_presets_and_their_bases_resolve_in_an_installed_share(tmp_path):
    # share/auv_etc/config of an install (setup.py data_files) found through the ament index
    prefix = tmp_path / 'install' / 'auv_etc'
    share = prefix / 'share' / 'auv_etc'
    (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'auv_etc').touch()
    shutil.copytree(ROOT / 'config', share / 'config')
    installed = share / 'config' / 'track.yaml'
    installed.write_text(installed.read_text().replace('duration: 400.0', 'duration: 123.0'))
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix))
    p = subprocess.run([str(EXE), 'show', 'track_etc'], capture_output=True, text=True,
                       timeout=60, cwd=tmp_path, env=env)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith(f'# {share / "config" / "track_etc.yaml"}\n')
    shown = yaml.safe_load(p.stdout)
    assert shown['duration'] == 123.0  # the installed track.yaml, not the checkout's
    assert shown['actuator_trigger']['kind'] == 'relative'
    p = subprocess.run([str(EXE), 'list'], capture_output=True, text=True, timeout=60,
                       cwd=tmp_path, env=env)
    assert p.returncode == 0, p.stderr
    listed = [line.split()[0] for line in p.stdout.splitlines()]
    assert listed == preset_names() and set(PRESETS) <= set(listed) and 'thesis' not in listed
