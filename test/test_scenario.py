"""Scenario loading, overrides, validation and the dict round trip."""
import math
import warnings

import pytest
import yaml

from auv_sim.scenario import (AuvEtcError, ScenarioError, ScenarioWarning, load_scenario,
                              model_from_physical, preset_names, resolve_preset,
                              scenario_from_dict, scenario_to_dict)

PRESETS = ('stabilize', 'track', 'stabilize_etc', 'track_etc', 'formation', 'formation_etc')


def test_presets_listed_and_resolvable():
    assert set(PRESETS) <= set(preset_names())
    for name in PRESETS:
        assert resolve_preset(name).name == f'{name}.yaml'


@pytest.mark.parametrize('name', PRESETS)
def test_presets_carry_thesis_parameters(name):
    s = load_scenario(name)
    assert s.name == name
    assert (s.dt, s.duration, s.steps) == (0.01, 400.0, 40000)
    m = s.model
    assert (m.a, m.b, m.c, m.d, m.kappa) == (0.179, 0.561, 0.604, 0.126, -8.32e-4)
    assert m.c / m.b == pytest.approx(1.07665, abs=1e-5)
    assert (s.limits.surge_force_limit, s.limits.yaw_moment_limit) == (6.0, 3.0)
    g = s.gains
    assert (g.k_r, g.k_u, g.k_delta, g.C_delta, g.k_h, g.k_g) == (0.5, 5.0, 1.8, 2.0, 50.0, 2.0)
    assert s.leader.initial_state == (15.0, 15.0, 0.7, 0.0, 0.0, 0.0)
    if name.startswith('stabilize'):
        assert s.reference.kind == 'goal' and s.reference.goal == (0.5, 0.5, 0.2)
    else:
        assert s.reference.kind == 'trajectory'
        assert s.reference.start == (0.0, 0.0, 0.0)
        assert s.reference.segments == ((100.0, 1.0, 0.0), (400.0, 1.0, 0.02))
    expected_actuator = 'relative' if name in ('stabilize_etc', 'track_etc') else 'continuous'
    assert s.actuator_trigger.kind == expected_actuator
    assert s.actuator_trigger.C == (0.1, 0.1) and s.actuator_trigger.D == (0.003, 0.003)
    if name.startswith('formation'):
        assert [v.name for v in s.vehicles] == ['leader', 'follower_1', 'follower_2']
        f1, f2 = s.followers
        assert f1.offset == (-5.0, -5.0) and f2.offset == (-5.0, 5.0)
        assert f1.initial_state[:3] == (10.0, 10.0, 0.7)
        assert f2.initial_state[:3] == (20.0, 20.0, 0.7)
        assert (s.los.k_D1, s.los.k_D2) == (3.0, 1.0)
        c = s.communication_trigger
        assert c.kind == ('joint' if name == 'formation_etc' else 'continuous')
        assert c.A == (0.01, 0.005, 0.005) and c.B == (0.005, 0.005, 0.005)
    else:
        assert [v.name for v in s.vehicles] == ['auv'] and not s.is_formation


@pytest.mark.parametrize('name', PRESETS)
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
     'must be one of continuous, relative, periodic'),
    ('communication_trigger.kind=each', "'communication_trigger.kind' = 'each'",
     'must be one of continuous, joint, periodic'),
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
