"""The combination matrix (auv_sim.study.combinations, bench/study_specs/combinations_*.yaml):
the rule on hand-computed cases, the study files cover every cell once, and the study's
rows (the batched engine, through the study runner) are the in-process engine's."""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from auv_sim.engine import run_scenario
from auv_sim.results.summary import summarize
from auv_sim.scenario import load_scenario
from auv_sim.study import combinations as cm
from auv_sim.study.runner import ENGINES, POINT, Task, flatten, run_tasks
from auv_sim.study.spec import (BaseTree, StudyError, design_point, generate_points,
                                load_study)

SPECS = Path(__file__).resolve().parents[1] / 'bench' / 'study_specs'
BASES = {'formation_etc': 'calm', 'formation_etc_sea': 'sea', 'formation_stabilize': 'stop'}


def _study(base, **sets):
    study = load_study(SPECS / f'combinations_{base}.yaml')
    return dataclasses.replace(study, sets=study.sets + tuple(sets.items()))


# ----------------------------------------------------------------------------- the rule

@pytest.mark.parametrize('setting, thesis, bound', [
    ('sea', 0.4, 0.5),                 # max(0.5, 1.25 * 0.4 = 0.5)
    ('sea', 0.3, 0.5),                 # max(0.5, 0.375)
    ('sea', 0.6, 0.75),                # max(0.5, 0.75)
    ('calm', 0.32, 0.4),               # max(0.35, 0.4)
    ('calm', 0.2, 0.35),               # max(0.35, 0.25)
    ('calm', 0.28, 0.35),              # max(0.35, 0.35)
    ('stop', 0.8, 0.5),                # the absolute bound alone
    ('stop', None, 0.5),
])
def test_the_bound_is_the_larger_of_the_absolute_one_and_a_quarter_over_the_thesis(
        setting, thesis, bound):
    assert cm.error_bound(setting, thesis_error=thesis) == pytest.approx(bound, rel=1e-15)


@pytest.mark.parametrize('setting, thesis, words', [
    ('calm', None, 'thesis'), ('sea', math.nan, 'thesis'), ('sea', -0.1, 'thesis'),
    ('windy', 0.3, "'windy'")])
def test_a_bound_without_what_it_needs_is_refused(setting, thesis, words):
    with pytest.raises(StudyError, match=words):
        cm.error_bound(setting, thesis_error=thesis)


def test_classify_within_the_bound_holds_above_is_over_no_figure_failed():
    bound = cm.error_bound('calm', thesis_error=0.32)
    assert cm.classify(0.39, bound) == cm.HOLDS
    assert cm.classify(0.4, 0.4) == cm.HOLDS            # within: the bound itself holds
    assert cm.classify(0.41, bound) == cm.OVER
    assert cm.classify(None, bound) == cm.FAILED
    assert cm.classify(math.nan, bound) == cm.FAILED


def test_worst_follower_is_the_largest_and_none_without_a_figure():
    row = {'formation.follower_1.mean_error_m_after_150s': 0.21,
           'formation.follower_2.mean_error_m_after_150s': 0.28,
           'formation.follower_1.final_error_m': 0.3,
           'formation.follower_2.final_error_m': 0.1, 'error_type': None}
    assert cm.worst_follower(row) == 0.28
    assert cm.worst_follower(row, 'final_error_m') == 0.3
    assert cm.worst_follower({**row, 'error_type': 'Diverged'}) is None
    assert cm.worst_follower({**row, 'formation.follower_2.mean_error_m_after_150s': None}) \
        is None
    assert cm.worst_follower({'error_type': None}) is None


def _rows(setting, errors):
    """Rows of every cell of ``setting``: error of cell i is ``errors(cell)``, both
    followers, the second follower the worse by 0.01 m."""
    out = []
    for i, cell in enumerate(cm.cells(setting)):
        e = errors(dict(cell))
        row = {'point': i, 'variant': POINT, 'error_type': None, 'warnings': None,
               'communication.leader_velocity.messages': 100 + i,
               'formation.follower_1.mean_error_m_after_150s': e - 0.01,
               'formation.follower_2.mean_error_m_after_150s': e,
               'formation.follower_1.final_error_m': e,
               'formation.follower_2.final_error_m': e}
        row.update({f'param.{k}': v for k, v in cell})
        out.append(row)
    return out


def test_matrix_classifies_every_cell_against_the_thesis_law_of_its_base():
    thesis = cm.THESIS_LAW

    def errors(levels):
        if all(levels[k] == v for k, v in thesis.items()):
            return 0.32                                     # bound max(0.35, 0.4) = 0.4
        return 0.41 if levels['formation.guidance'] == 'slot' else 0.39

    m = cm.matrix(_rows('calm', errors), 'calm')
    assert m.setting == 'calm' and m.thesis_error == pytest.approx(0.32)
    assert m.bound == pytest.approx(0.4)
    n_slot = len(cm.cells('calm')) // 3
    assert m.count(cm.OVER) == n_slot and m.count(cm.HOLDS) == 2 * n_slot
    assert m.worst().error == pytest.approx(0.41)
    assert [r.cell for r in m.results] == cm.cells('calm')


@pytest.mark.parametrize('setting, values, cell', [
    # at sea, the broadcast's age is a factor with the filter on, and without it the cell
    # is at the first level ('arrival') whatever the point says
    ('sea', {cm.AGE: 'sample', 'navigation_filter.kind': 'ekf'},
     {'navigation_filter.kind': 'ekf', cm.AGE: 'sample'}),
    ('sea', {cm.AGE: 'sample', 'navigation_filter.kind': 'none'},
     {'navigation_filter.kind': 'none'}),
    ('sea', {'navigation_filter.kind': 'ekf'}, {'navigation_filter.kind': 'ekf',
                                                cm.AGE: 'arrival'}),
    # in calm water and with a stopping leader it is no factor at all
    ('calm', {cm.AGE: 'sample', 'navigation_filter.kind': 'ekf'},
     {'navigation_filter.kind': 'ekf'}),
    ('stop', {cm.AGE: 'sample', 'navigation_filter.kind': 'ekf'},
     {'navigation_filter.kind': 'ekf'}),
])
def test_the_broadcast_s_age_is_a_factor_at_sea_with_the_filter_on(setting, values, cell):
    rest = {k: v for k, v in cm.THESIS_LAW.items() if k != 'navigation_filter.kind'}
    got = dict(cm.cell_key({**rest, **values}, setting))
    assert {k: got[k] for k in got if k.startswith('navigation_filter')} == cell
    assert len(cm.cells(setting)) == {'sea': 216, 'calm': 96, 'stop': 96}[setting]


def test_matrix_keeps_one_run_a_cell_and_refuses_two_that_disagree():
    rows = _rows('sea', lambda lv: 0.3)
    # the same cell swept twice (the vehicles key without the observer): kept once
    twin = [dict(r, point=1000 + r['point'], **{'param.current_compensation.vehicles': 'all'})
            for r in rows if r['param.current_compensation.kind'] == 'none']
    m = cm.matrix(rows + twin, 'sea')
    assert len(m.results) == len(cm.cells('sea')) and m.bound == pytest.approx(0.5)
    twin[0]['formation.follower_2.mean_error_m_after_150s'] = 0.31
    with pytest.raises(StudyError, match='same cell'):
        cm.matrix(rows + twin, 'sea')
    with pytest.raises(StudyError, match='no run'):
        cm.matrix(rows[1:], 'sea')


# ----------------------------------------------------------------------------- the study files

@pytest.mark.parametrize('base', BASES)
def test_each_study_file_covers_every_combination_exactly_once(base):
    study = load_study(SPECS / f'combinations_{base}.yaml')
    assert study.scenario == base and not study.sets and study.baseline is None
    setting = cm.setting_of(BaseTree.of(study).scenario([]))
    assert setting == BASES[base]
    points = generate_points(study)
    keys = [cm.cell_key(dict(p.values), setting) for p in points]
    cells = cm.cells(setting)
    assert set(keys) == set(cells) and len(set(cells)) == len(cells)
    # every grid point is its own cell, but at sea: there the vehicles key is swept
    # without the observer too, and the broadcast's age without the filter, and those
    # points are the cells at the key's first level again
    first = {}
    for p, k in zip(points, keys):
        first.setdefault(k, p)
    twins = [p for p, k in zip(points, keys) if first[k] is not p]
    levels = {k: v for k, v in cm.factors(setting)}
    if setting == 'sea':
        # a conditional factor and the one it needs make len(needs) - 1 + len(its) levels
        needed = {needs for needs, _ in cm.CONDITIONAL.values()}
        expected = math.prod(len(v) for k, v in levels.items()
                             if k not in cm.CONDITIONAL and k not in needed)
        for key, (needs, _) in cm.CONDITIONAL.items():
            expected *= len(levels[needs]) - 1 + len(levels[key])
        assert len(twins) == len(points) - expected == 384 - 216
        for p in twins:
            v = dict(p.values)
            assert any(v[needs] != level and v[key] != levels[key][0]
                       for key, (needs, level) in cm.CONDITIONAL.items()), v
    else:
        expected = math.prod(len(v) for v in levels.values())
        assert not twins and not set(cm.CONDITIONAL) & set(levels)
    assert len(cells) == expected
    assert cm.thesis_cell(setting) in cells
    # what bench/combinations.py runs: the design point and the first point of each cell
    kept = cm.one_run_a_cell([design_point()] + points, setting)
    assert kept[0] == design_point() and kept[1:] == list(first.values())
    assert [cm.cell_key(dict(p.values), setting) for p in kept[1:]] == cells


# ----------------------------------------------------------------------------- the engines

#: (base, cell overrides, duration s): the study's rows against the in-process engine.
SAMPLED = [
    ('formation_etc', {'formation.guidance': 'los', 'current_compensation.kind': 'none',
                       'navigation_filter.kind': 'none', 'actuator_trigger.kind': 'relative',
                       'communication_trigger.signal': 'measured',
                       'communication_trigger.kind': 'joint'}, 155.0),
    ('formation_etc_sea', {'formation.guidance': 'ilos', 'current_compensation.kind': 'observer',
                           cm.VEHICLES: 'all', 'navigation_filter.kind': 'ekf',
                           cm.AGE: 'sample', 'actuator_trigger.kind': 'dynamic',
                           'communication_trigger.signal': 'reference',
                           'communication_trigger.kind': 'dynamic'}, 20.0),
    ('formation_etc_sea', {'formation.guidance': 'slot', 'current_compensation.kind': 'none',
                           cm.VEHICLES: 'leader', 'navigation_filter.kind': 'none',
                           cm.AGE: 'arrival', 'actuator_trigger.kind': 'relative',
                           'communication_trigger.signal': 'measured',
                           'communication_trigger.kind': 'dynamic'}, 20.0),
    ('formation_stabilize', {'formation.guidance': 'slot',
                             'current_compensation.kind': 'observer',
                             'navigation_filter.kind': 'ekf',
                             'actuator_trigger.kind': 'dynamic',
                             'communication_trigger.signal': 'reference',
                             'communication_trigger.kind': 'joint'}, 20.0),
]


def _point(study, levels):
    for p in generate_points(study):
        if dict(p.values) == levels:
            return p
    raise AssertionError(f'no point {levels}')


def _study_row(base, levels, duration):
    """The row the study makes of one of its points (the runner, the batched engine)."""
    study = _study(base, duration=duration)
    p = _point(study, levels)
    task = Task(point=p.index, variant=POINT, sample=None, values=p.values,
                overrides=tuple(p.overrides()))
    (row,) = run_tasks(BaseTree.of(study), [task], ENGINES['batch'])
    return row, p


@pytest.mark.parametrize('base, levels, duration', SAMPLED)
def test_the_study_rows_are_the_in_process_engines(base, levels, duration):
    row, point = _study_row(base, levels, duration)
    assert row['error_type'] is None, row['error']
    scenario = load_scenario(base, [f'duration={duration}'] + point.overrides())
    want = summarize(run_scenario(scenario))
    assert (row['warnings'] or None) == ('; '.join(want['warnings']) or None)
    expected = flatten({k: v for k, v in want.items() if k != 'warnings'})
    for key, value in expected.items():
        got = row[key]
        if value is None or isinstance(value, (str, bool)):
            if key != 'communication.leader_velocity.bytes':  # the runner fills it in
                assert got == value, key
        else:
            np.testing.assert_allclose(got, value, rtol=1e-12, atol=1e-12, err_msg=key)
    setting = BASES[base]
    assert cm.cell_key(levels, setting) == cm.cell_key(
        {k[len('param.'):]: v for k, v in row.items() if k.startswith('param.')}, setting)
    if duration > 150.0:
        # the mean after 150 s is summed in another order (test/test_batch.py)
        assert cm.worst_follower(row) == pytest.approx(max(
            f['mean_error_m_after_150s'] for f in want['formation'].values()), rel=1e-12)


def test_the_calm_base_at_its_length_the_thesis_law_sets_the_bound():
    """400 s, as the study runs: the thesis's law on formation_etc and the slot guidance
    on the measured velocity (which holds with its cross-track term, and beats the
    thesis's law)."""
    duration = load_scenario('formation_etc').duration
    thesis = {**cm.THESIS_LAW}
    slot = {**thesis, 'formation.guidance': 'slot'}
    (law, _), (row, _) = (_study_row('formation_etc', lv, duration) for lv in (thesis, slot))
    e_thesis, e_slot = cm.worst_follower(law), cm.worst_follower(row)
    want = summarize(run_scenario(load_scenario('formation_etc', [
        f'{k}={v}' for k, v in thesis.items()])))
    assert e_thesis == pytest.approx(max(f['mean_error_m_after_150s']
                                         for f in want['formation'].values()), rel=1e-12)
    bound = cm.error_bound('calm', thesis_error=e_thesis)
    assert bound == max(0.35, 1.25 * e_thesis)
    assert cm.classify(e_thesis, bound) == cm.HOLDS
    assert e_slot < e_thesis and cm.classify(e_slot, bound) == cm.HOLDS


#: Cells of every family that was over its bound before the slot guidance's cross-track
#: term and the leader tracker's drift (the worst cell of each, and one of each
#: compensation): (setting, preset, overrides, the error they had, m).
ONCE_OVER = [
    ('calm', 'formation_etc', ['formation.guidance=slot'], 3.94),
    ('sea', 'formation_etc_sea', ['formation.guidance=slot'], 24.3),
    ('sea', 'formation_etc_sea', ['formation.guidance=slot',
                                  'communication_trigger.signal=reference'], 1.5),
    ('sea', 'formation_etc_sea', ['formation.guidance=slot',
                                  'current_compensation.kind=observer',
                                  'current_compensation.vehicles=all'], 9.9),
    ('sea', 'formation_etc_sea', ['navigation_filter.kind=ekf',
                                  'communication_trigger.signal=reference'], 1.52),
    ('sea', 'formation_etc_sea', ['navigation_filter.kind=ekf', 'formation.guidance=ilos',
                                  'communication_trigger.signal=reference',
                                  'current_compensation.kind=observer',
                                  'current_compensation.vehicles=all'], 0.79),
    ('sea', 'formation_etc_sea', ['navigation_filter.kind=ekf', 'formation.guidance=slot',
                                  'communication_trigger.signal=reference',
                                  'current_compensation.kind=observer'], 0.59),
]


def _worst(summary) -> float:
    return max(f['mean_error_m_after_150s'] for f in summary['formation'].values())


def test_the_cells_once_over_their_bound_hold():
    from auv_sim.batch import run_batch

    def cell(preset, overrides):
        # the matrix's actuator trigger is one of its factors: relative, where the
        # presets formation_etc and _sea have continuous
        return load_scenario(preset, ['actuator_trigger.kind=relative'] + overrides)
    thesis = {'calm': cell('formation_etc', []), 'sea': cell('formation_etc_sea', [])}
    results = run_batch(list(thesis.values()) + [cell(p, o) for _, p, o, _ in ONCE_OVER])
    bounds = {s: cm.error_bound(s, thesis_error=_worst(r)) for s, r in zip(thesis, results)}
    for (setting, preset, overrides, before), got in zip(ONCE_OVER, results[2:]):
        error = _worst(got)
        label = f'{preset} {overrides}: {error:.3f} m (was {before} m)'
        assert error <= bounds[setting] < before, label
        assert got['warnings'] == [], label
