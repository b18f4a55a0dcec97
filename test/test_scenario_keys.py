"""The scenario key table (auv_sim/scenario/keys.py) against the validators, its computed
defaults against config/thesis.yaml and the loader, and the reference page written from it."""
from __future__ import annotations

import copy
import dataclasses
import math
import re
import sys
from pathlib import Path

import pytest
import yaml

from auv_sim.paths import config_dir
from auv_sim.scenario import (THESIS_BASE, GainsConfig, ScenarioError, load_scenario,
                              preset_names, scenario_from_dict, scenario_to_dict)
from auv_sim.scenario import keys
from auv_sim.sea.channel import MODEM_PRESETS, ChannelConfig, LossConfig

DOC_TOOLS = Path(__file__).resolve().parents[1] / 'doc' / '_tools'


def _reference():
    sys.path.insert(0, str(DOC_TOOLS))
    try:
        import scenario_reference
    finally:
        sys.path.remove(str(DOC_TOOLS))
    return scenario_reference


@pytest.fixture
def fresh_recording():
    """accepted_keys() recorded anew (a validator is patched), and anew after the test."""
    keys._recorded.cache_clear()
    yield
    keys._recorded.cache_clear()


def _get(tree, dotted):
    for part in dotted.split('.'):
        tree = tree[part]
    return tree


def _write(tmp_path, tree, name='mine.yaml') -> str:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(tree), encoding='utf-8')
    return str(path)


# a single AUV, unlike keys.MINIMAL's formation: the defaults must not hang on that file
OWN_MINIMAL = {'dt': 0.02, 'duration': 2.0,
               'reference': {'kind': 'goal', 'goal': [0.5, 0.5, 0.2]},
               'vehicles': {'auv': {'initial_state': [15.0, 15.0, 0.7]}}}


# --------------------------------------------------------------------------- the drift check

def test_every_accepted_key_has_exactly_one_line():
    keys.check_table()
    assert keys.table_drift() == ([], [], [])
    assert len(keys.KEYS) == len(keys.accepted_keys())


def test_the_enumeration_reaches_every_section_of_the_format():
    accepted = keys.accepted_keys()
    # one key deep in each section only a given section reaches
    for key in ('formation.shape.scatter', 'channel.encoding.r.resolution',
                'channel.loss.p_bad_to_good', 'current.direction_time_constant',
                'plant_model.scale.kappa', 'sensor_noise.sonar.dropout',
                'navigation_filter.leader_process.heading', 'current_compensation.min_speed',
                'formation.ilos.sigma', 'vehicles.<name>.offset', 'base'):
        assert key in accepted, key
    # vehicles by the placeholder only, whatever the presets name theirs
    assert {k for k in accepted if k.startswith('vehicles.')} == {
        'vehicles.<name>', 'vehicles.<name>.initial_state', 'vehicles.<name>.offset'}


@pytest.mark.parametrize('change, named, kind', [
    (lambda table, accepted: (table, accepted | {'gains.k_fake'}), 'gains.k_fake',
     'without a line'),
    (lambda table, accepted: ([e for e in table if e.key != 'channel.loss.p'], accepted),
     'channel.loss.p', 'without a line'),
    (lambda table, accepted: (table + [keys.ScenarioKey('limits.depth', 'float', 'm', '', 'x')],
                              accepted), 'limits.depth', 'no validator accepts'),
    (lambda table, accepted: (table + [table[3]], accepted), keys.KEYS[3].key, 'more than one'),
], ids=['accepted-key-without-line', 'line-removed', 'stale-line', 'duplicated-line'])
def test_drift_is_reported_naming_the_key(change, named, kind):
    table, accepted = change(list(keys.KEYS), set(keys.accepted_keys()))
    with pytest.raises(keys.KeyTableError, match=kind) as err:
        keys.check_table(table, accepted)
    assert re.search(rf'(: |, ){re.escape(named)}(,|;|$)', str(err.value)), str(err.value)


@pytest.mark.parametrize('module, name, extra, key', [
    ('auv_sim.scenario.sections', '_TOP_KEYS', 'wind', 'wind'),
    ('auv_sim.sea.current', '_ALL_KEYS', 'gust_speed', 'current.gust_speed'),
    ('auv_sim.scenario.shapes', 'SHAPE_KEYS', 'rotation', 'formation.shape.rotation'),
])
def test_a_key_a_validator_starts_accepting_fails_the_check(monkeypatch, fresh_recording,
                                                             module, name, extra, key):
    """The enumeration comes from the validators: one more allowed key there, and the
    check names it, with no file edited."""
    mod = sys.modules[module] if module in sys.modules else __import__(module, fromlist=['x'])
    monkeypatch.setattr(mod, name, getattr(mod, name) + (extra,))
    assert key in keys.accepted_keys()
    with pytest.raises(keys.KeyTableError, match=re.escape(key)):
        keys.check_table()


def test_a_key_a_validator_stops_accepting_is_stale(monkeypatch, fresh_recording):
    import auv_sim.scenario.sections as sections
    monkeypatch.setattr(sections, '_TOP_KEYS',
                        tuple(k for k in sections._TOP_KEYS if k != 'markers_period'))
    with pytest.raises(keys.KeyTableError, match='no validator accepts.*markers_period'):
        keys.check_table()


def test_base_is_the_loaders_key_not_the_validators(tmp_path):
    tree = scenario_to_dict(load_scenario('track'))
    with pytest.raises(ScenarioError, match="key 'base' = 'track': unknown key"):
        scenario_from_dict({**tree, 'base': 'track'})
    s = load_scenario(_write(tmp_path, {'base': 'track', 'dt': 0.02}))
    assert s.dt == 0.02 and s.reference == load_scenario('track').reference
    assert 'base' in keys.LOADER_KEYS and 'base' in keys.accepted_keys()


@pytest.mark.parametrize('name', preset_names())
def test_every_preset_validates(name):
    s = load_scenario(name)
    assert s.name == name
    assert scenario_from_dict(scenario_to_dict(s), source=s.source) == s


def test_every_reaching_scenario_validates():
    labels = [label for label, tree, source, origins in keys._reaching_trees()]
    assert len(labels) == len(keys.REACHING) + len(preset_names())
    keys.accepted_keys()    # raises KeyTableError naming one that does not


# --------------------------------------------------------------------------- defaults

THESIS_KEYS = ['model.a', 'model.kappa', 'limits.surge_force_limit', 'limits.yaw_moment_limit',
               'gains.k_u', 'gains.k_delta', 'gains.C_delta', 'actuator_trigger.kind',
               'actuator_trigger.C', 'actuator_trigger.D', 'communication_trigger.A',
               'communication_trigger.B', 'communication_trigger.period',
               'formation.los.k_D1', 'formation.los.k_D2']


@pytest.mark.parametrize('key', THESIS_KEYS)
def test_defaults_are_the_thesis_values_the_loader_gives(key, tmp_path):
    thesis = yaml.safe_load((config_dir() / THESIS_BASE).read_text(encoding='utf-8'))
    loaded = load_scenario(_write(tmp_path, OWN_MINIMAL)).raw
    assert keys.defaults()[key] == _get(thesis, key) == _get(loaded, key)


@pytest.mark.parametrize('key, code_default', [
    ('gains.omega_g', GainsConfig.__dataclass_fields__['omega_g'].default),
    ('channel.processing_delay', ChannelConfig().processing_delay),
    ('channel.sound_speed', ChannelConfig().sound_speed),
    ('channel.encoding.r.resolution', ChannelConfig().encoding.r.resolution),
    ('communication_trigger.signal', 'measured'),
    ('navigation_filter.acceleration_noise.r', 0.0003),
    ('markers_period', 0.5),
    ('record_every', 1),
    ('reference.start', [0.0, 0.0, 0.0]),
    ('plant_model', None),
    ('channel.modem', None),
])
def test_defaults_not_in_the_thesis_are_the_codes(key, code_default, tmp_path):
    loaded = load_scenario(_write(tmp_path, OWN_MINIMAL)).raw
    assert keys.defaults()[key] == code_default == _get(loaded, key)


def test_shape_defaults_are_what_a_shape_without_them_gives(tmp_path):
    d = keys.defaults()
    assert d['formation.shape.angle'] == pytest.approx(math.pi / 4)
    assert d['formation.shape.scatter'] == 0.0 and d['formation.shape.seed'] == 0
    base = {'base': 'formation_etc', 'vehicles': {'follower_1': None, 'follower_2': None}}
    bare = {**base, 'formation': {'shape': {'kind': 'wedge', 'followers': 3, 'spacing': 4.0}}}
    given = copy.deepcopy(bare)
    given['formation']['shape'].update(angle=d['formation.shape.angle'],
                                       scatter=d['formation.shape.scatter'],
                                       seed=d['formation.shape.seed'])
    assert (load_scenario(_write(tmp_path, bare, 'bare.yaml')).vehicles
            == load_scenario(_write(tmp_path, given, 'given.yaml')).vehicles)


def test_loss_defaults_are_what_gilbert_elliott_without_them_gives(tmp_path):
    d = keys.defaults()
    s = load_scenario('formation_etc_acoustic', [
        'channel.loss={model: gilbert_elliott, p_good_to_bad: 0.1, p_bad_to_good: 0.4}'])
    assert (s.channel.loss.loss_good, s.channel.loss.loss_bad) == (
        d['channel.loss.loss_good'], d['channel.loss.loss_bad']) == (
        LossConfig().loss_good, LossConfig().loss_bad) == (0.0, 1.0)


@pytest.mark.parametrize('key', ['dt', 'duration', 'reference', 'reference.kind', 'vehicles',
                                 'vehicles.<name>.initial_state'])
def test_required_keys_are_those_a_file_without_base_must_give(key, tmp_path):
    assert keys.defaults()[key] is keys.REQUIRED
    tree = copy.deepcopy(OWN_MINIMAL)
    node = tree
    *parents, last = key.replace('<name>', 'auv').split('.')
    for part in parents:
        node = node[part]
    del node[last]
    with pytest.raises(ScenarioError, match=re.escape(f"key '{key.replace('<name>', 'auv')}'")):
        load_scenario(_write(tmp_path, tree))
    load_scenario(_write(tmp_path, OWN_MINIMAL))


def test_minimal_file_gives_only_required_keys():
    d = keys.defaults()
    leaves = [k for k in keys._file_keys(keys.MINIMAL)
              if not isinstance(_get(keys.MINIMAL, k), dict)]
    # else the defaults computed from it would be its own values
    assert all(d[keys.normalize(k)] is keys.REQUIRED for k in leaves), leaves


REQUIRED_NOTES = [e.key for e in keys.KEYS if e.absent.startswith('required')]


@pytest.mark.parametrize('key', REQUIRED_NOTES)
def test_lines_that_say_required_are(key):
    """Every scenario of the enumeration that gives the key fails without it, naming it
    (a vehicle's key where no shape generates the vehicles: a shape's count as given)."""
    held = 0
    for label, tree, source, origins in keys._reaching_trees():
        if key.startswith('vehicles.') and (tree.get('formation') or {}).get('shape'):
            continue
        names = list(tree.get('vehicles', {})) if '<name>' in key else [None]
        for name in names:
            concrete = key.replace('<name>', name) if name else key
            *parents, last = concrete.split('.')
            try:
                node = _get(tree, '.'.join(parents)) if parents else tree
            except (KeyError, TypeError):
                continue
            if not isinstance(node, dict) or last not in node:
                continue
            held += 1
            without = copy.deepcopy(tree)
            del (_get(without, '.'.join(parents)) if parents else without)[last]
            with pytest.raises(ScenarioError, match=re.escape(f"'{concrete}")):
                scenario_from_dict(without, source=source, _origins=origins)
    assert held, f'no scenario of keys.REACHING or the presets gives {key}'


def test_notes_that_name_other_keys_hold():
    s = load_scenario('formation_etc', ['plant_model={a: 0.2}', 'channel.kind=acoustic',
                                        'channel.modem=modem_500', 'sensor_noise.odometry.x=0.1',
                                        'navigation_filter.kind=ekf'])
    assert s.plant_model == dataclasses.replace(s.model, a=0.2)         # the others: model's
    assert (s.channel.bit_rate, s.channel.frame_bytes) == (
        MODEM_PRESETS['modem_500']['bit_rate'], MODEM_PRESETS['modem_500']['frame_bytes'])
    assert s.navigation_filter.odometry[:2] == (0.1, 1e-3)   # sensor noise's, 1e-3 where 0
    assert load_scenario('formation_etc').channel.bit_rate == \
        MODEM_PRESETS['micromodem_rate0']['bit_rate']


def test_a_key_without_default_nor_note_stops_the_page():
    entry = next(e for e in keys.KEYS if e.key == 'formation.shape.kind')
    bare = dataclasses.replace(entry, absent='')
    with pytest.raises(keys.KeyTableError, match='formation.shape.kind: no default'):
        keys.default_text(bare)
    assert keys.default_text(entry) == '— (required in a shape)'


@pytest.mark.parametrize('value, text', [
    (0.01, '0.01'), (-8.32e-4, '-0.000832'), ([0.1, 0.1], '[0.1, 0.1]'), (None, 'null'),
    ('', "''"), ('continuous', 'continuous'), (124, '124'), (math.inf, '.inf')])
def test_values_are_shown_in_yaml(value, text):
    assert keys.format_value(value) == text
    assert yaml.safe_load(text) == value


# --------------------------------------------------------------------------- the page

CELL_SPLIT = re.compile(r'(?<!\\)\|')


def _rows(text):
    return [line for line in text.splitlines() if line.startswith('| <span id="key-')]


def test_render_gives_one_row_per_key_with_six_cells():
    text = _reference().render()['scenario_keys.md']
    rows = _rows(text)
    assert len(rows) == len(keys.KEYS)
    shown = [re.search(r'</span>`([^`]+)`', row).group(1) for row in rows]
    assert shown == [e.key for e in keys.KEYS]
    for row in rows:
        assert len(CELL_SPLIT.split(row)) == 8, row          # 6 cells and the two edges
    ids = re.findall(r'<span id="([^"]+)">', text)
    assert len(ids) == len(set(ids)) == len(keys.KEYS)


def test_render_shows_the_computed_defaults_and_the_sections():
    ref = _reference()
    text = ref.render()['scenario_keys.md']
    row = next(r for r in _rows(text) if '`actuator_trigger.D`' in r)
    assert '| `[0.003, 0.003]` |' in row and '| (97) |' in row
    row = next(r for r in _rows(text) if '`actuator_trigger.kind`' in r)
    assert 'str: continuous \\| relative \\| dynamic \\| periodic' in row
    assert '| — (required) |' in next(r for r in _rows(text) if '`dt`' in r)
    for name in ref.sections():
        heading = name if name == ref.TOP_LEVEL else f'`{name}`'
        assert f'({ref.label(name)})=\n### {heading}\n' in text
    for name in preset_names():
        assert re.search(rf'^\| `{name}` \| ', text, re.M), name


def test_render_fails_naming_a_key_without_line(monkeypatch):
    ref = _reference()
    monkeypatch.setattr(keys, 'KEYS', tuple(e for e in keys.KEYS if e.key != 'current.seed'))
    with pytest.raises(keys.KeyTableError, match=r'without a line.*current\.seed'):
        ref.render()
