"""The warnings for the combinations of options that do not hold their formation
(auv_sim.results.option_warnings): which keys give which, by hand; and, run on the batched
engine, that a warned cell of the combination matrix is over its bound with the figure
its warning quotes, and that the cells of the other families hold, unwarned."""
from __future__ import annotations

import re

import pytest

from auv_sim.batch import run_batch
from auv_sim.results.option_warnings import WARNINGS, option_warnings
from auv_sim.scenario import load_scenario, scenario_to_dict
from auv_sim.study.combinations import error_bound

SEA_CURRENT = 'current={kind: constant, speed: 0.2, direction: 1.5707963267948966}'


def _warned(preset, *overrides):
    return option_warnings(scenario_to_dict(load_scenario(preset, list(overrides))))


@pytest.mark.parametrize('preset, overrides, families', [
    ('formation_etc', [], []),
    ('formation_etc', ['formation.guidance=slot'], [0]),
    ('formation_etc', ['formation.guidance=slot', 'communication_trigger.signal=reference'],
     []),
    ('formation_etc', ['formation.guidance=slot', 'communication_trigger.signal=reference',
                       SEA_CURRENT], [1]),
    ('formation_etc_sea', ['formation.guidance=slot'], [0]),
    ('formation_etc_sea', ['navigation_filter.kind=ekf'], []),
    ('formation_etc_sea', ['navigation_filter.kind=ekf',
                           'communication_trigger.signal=reference'], [2]),
    ('formation_etc_sea', ['navigation_filter.kind=ekf', 'formation.guidance=ilos',
                           'communication_trigger.signal=reference'], [2]),
    # a formation that stops holds with every combination; a single AUV has no formation
    ('formation_stabilize', ['communication_trigger.signal=measured', SEA_CURRENT], []),
    ('track_etc', [], []),
])
def test_which_keys_give_which_warning(preset, overrides, families):
    assert _warned(preset, *overrides) == [WARNINGS[i][1] for i in families]


def test_each_warning_names_its_keys_figure_and_page():
    for _, text in WARNINGS:
        assert re.search(r'[a-z_]+\.[a-z_]+=\w+', text), text
        assert re.search(r'\d+(\.\d+)? to \d+(\.\d+)? m mean slot error after 150 s', text)
        assert 'doc/reference/combinations.md' in text


#: (setting, preset, overrides, expected family or None, figure range it quotes, m)
CELLS = [
    ('calm', 'formation_etc', ['formation.guidance=slot'], 0, (2.5, 3.95)),
    ('sea', 'formation_etc_sea', ['formation.guidance=slot'], 0, (1.3, 24.5)),
    ('sea', 'formation_etc_sea', ['formation.guidance=slot',
                                  'communication_trigger.signal=reference'], 1, (0.67, 1.5)),
    ('sea', 'formation_etc_sea', ['formation.guidance=slot',
                                  'communication_trigger.signal=reference',
                                  'current_compensation.kind=observer',
                                  'current_compensation.vehicles=all'], 1, (9.15, 9.95)),
    ('sea', 'formation_etc_sea', ['navigation_filter.kind=ekf',
                                  'communication_trigger.signal=reference'], 2, (0.64, 1.52)),
    # the other families: they hold, and nothing warns
    ('calm', 'formation_etc', ['formation.guidance=slot',
                               'communication_trigger.signal=reference',
                               'navigation_filter.kind=ekf'], None, None),
    ('sea', 'formation_etc_sea', ['formation.guidance=ilos',
                                  'communication_trigger.signal=reference',
                                  'current_compensation.kind=observer',
                                  'current_compensation.vehicles=leader'], None, None),
    ('sea', 'formation_etc_sea', ['navigation_filter.kind=ekf',
                                  'current_compensation.kind=observer',
                                  'current_compensation.vehicles=all',
                                  'actuator_trigger.kind=dynamic'], None, None),
    ('stop', 'formation_stabilize', ['formation.guidance=los',
                                     'communication_trigger.signal=measured',
                                     'navigation_filter.kind=ekf'], None, None),
]


def _worst(summary) -> float:
    return max(f['mean_error_m_after_150s'] for f in summary['formation'].values())


def _cell(preset, overrides):
    # a cell of the matrix: its actuator trigger is one of its factors (relative unless
    # the cell says dynamic), where the presets formation_etc and _sea have continuous
    return load_scenario(preset, ['actuator_trigger.kind=relative'] + overrides)


def test_a_warned_cell_is_over_its_bound_with_the_figure_its_warning_quotes():
    thesis = {'calm': _cell('formation_etc', []), 'sea': _cell('formation_etc_sea', [])}
    runs = list(thesis.values()) + [_cell(p, o) for _, p, o, _, _ in CELLS]
    results = run_batch(runs)
    bounds = {s: error_bound(s, thesis_error=_worst(r)) for s, r in zip(thesis, results)}
    bounds['stop'] = error_bound('stop')
    for (setting, preset, overrides, family, quoted), got in zip(CELLS, results[2:]):
        error = _worst(got)
        label = f'{preset} {overrides}: {error:.3f} m'
        if family is None:
            assert error <= bounds[setting], label
            assert got['warnings'] == [], label
        else:
            assert error > bounds[setting], label
            assert quoted[0] <= error <= quoted[1], label
            assert WARNINGS[family][1] in got['warnings'], label
