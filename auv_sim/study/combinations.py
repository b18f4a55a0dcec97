"""The combination matrix: every combination of the control options on a base scenario,
and the rule that says whether a combination holds.

The factors (:data:`FACTORS`: scenario keys and their levels) are the guidance
(``formation.guidance``), the current compensation (``current_compensation.kind`` and,
with the observer at sea, ``current_compensation.vehicles``), the navigation filter
(``navigation_filter.kind`` and, with the filter at sea, ``navigation_filter.broadcast_age``),
the actuator trigger (``actuator_trigger.kind``), what the
leader's link samples (``communication_trigger.signal``) and the link's trigger
(``communication_trigger.kind``: ``joint`` is the thesis's static rule (124)-(126),
``dynamic`` Girard's). A *cell* is one combination: the (key, level) pairs of
:func:`cell_key`. Whose controllers compensate is a factor only at sea with the observer
on (:func:`factors`): without a current there is nothing to compensate, and without the
observer the key changes nothing; so is the broadcast's age with the filter on (over the
ideal link a broadcast is one step old, and without the filter the key changes nothing).
A grid study that sweeps such a key everywhere (the study files of
``bench/study_specs/combinations_*.yaml``) therefore has each cell without its level
twice: :func:`one_run_a_cell` leaves the second out before anything runs, and
:func:`matrix` keeps one run a cell of a table that has both and checks that they agree.

The setting of a base (:func:`setting_of`): ``stop`` when the leader stabilizes to a goal,
``sea`` when anything is off the ideal (a current, an acoustic link, model mismatch or
sensor noise), else ``calm``.

The rule (:func:`error_bound`, :func:`classify`), on the worst follower's mean distance to
its slot after 150 s (``formation.<f>.mean_error_m_after_150s``, :func:`worst_follower`):
a cell *holds* when that error is within the bound of its base,

- ``stop``: 0.5 m;
- ``calm``: max(0.35 m, 1.25 e_thesis);
- ``sea``: max(0.5 m, 1.25 e_thesis);

e_thesis the same error of the thesis's own law on the same base (:data:`THESIS_LAW`: LOS,
no compensation, no filter, the relative actuator trigger (97), the measured signal and
the static link trigger). A run that failed, or has no figure (shorter than 150 s), is
``failed``.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
import re

from auv_sim.study.spec import StudyError

#: The settings a base can be (:func:`setting_of`).
SETTINGS = ('calm', 'sea', 'stop')
#: The factors of the matrix, (scenario key, levels), in grid order (last fastest).
FACTORS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ('formation.guidance', ('los', 'ilos', 'slot')),
    ('current_compensation.kind', ('none', 'observer')),
    ('current_compensation.vehicles', ('leader', 'all')),
    ('navigation_filter.kind', ('none', 'ekf')),
    ('navigation_filter.broadcast_age', ('arrival', 'sample')),
    ('actuator_trigger.kind', ('relative', 'dynamic')),
    ('communication_trigger.signal', ('measured', 'reference')),
    ('communication_trigger.kind', ('joint', 'dynamic')),
)
#: The factor that exists only at sea with the observer on.
VEHICLES = 'current_compensation.vehicles'
#: The factor that exists only at sea with the navigation filter on: over the ideal link
#: a broadcast is one step old, and a formation that stops does not look at the leader.
AGE = 'navigation_filter.broadcast_age'
#: The factors that exist only at sea, each with the (key, level) it needs; elsewhere, or
#: without that level, a cell is at the factor's first level.
CONDITIONAL = {VEHICLES: ('current_compensation.kind', 'observer'),
               AGE: ('navigation_filter.kind', 'ekf')}
#: The thesis's own law: its cell on every base.
THESIS_LAW = {'formation.guidance': 'los', 'current_compensation.kind': 'none',
              'navigation_filter.kind': 'none', 'actuator_trigger.kind': 'relative',
              'communication_trigger.signal': 'measured',
              'communication_trigger.kind': 'joint'}
#: The absolute bound of each setting, m.
ABSOLUTE_BOUNDS = {'calm': 0.35, 'sea': 0.5, 'stop': 0.5}
#: How far above the thesis's law a cell may be on a calm or a sea base (a fraction).
RELATIVE_MARGIN = 0.25
#: The classes of a cell.
HOLDS, OVER, FAILED = 'holds', 'over the bound', 'failed'
#: The summary field of the figure of merit, per follower (``formation.<f>.<METRIC>``).
METRIC = 'mean_error_m_after_150s'
#: The row's column of the leader-velocity broadcasts.
MESSAGES = 'communication.leader_velocity.messages'
_PARAM = 'param.'


def setting_of(scenario) -> str:
    """The setting of a base scenario (module docstring).

    Parameters
    ----------
    scenario : auv_sim.scenario.schema.Scenario
        A formation.

    Returns
    -------
    str
        ``'stop'``, ``'sea'`` or ``'calm'`` (:data:`SETTINGS`).
    """
    if scenario.reference.kind == 'goal':
        return 'stop'
    noise = scenario.sensor_noise
    at_sea = (scenario.current.kind != 'none' or scenario.channel.kind != 'ideal'
              or scenario.plant_model is not None
              or any(s > 0.0 for s in tuple(noise.odometry_std) + tuple(noise.sonar_std))
              or noise.sonar_dropout > 0.0)
    return 'sea' if at_sea else 'calm'


def _check_setting(setting: str) -> None:
    if setting not in SETTINGS:
        raise StudyError(f'setting {setting!r}: must be one of {", ".join(SETTINGS)}')


def factors(setting: str) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """The factors swept on a base of ``setting``: :data:`FACTORS`, the
    :data:`CONDITIONAL` ones (whose controllers compensate, the broadcast's age) only at
    sea.

    Raises
    ------
    StudyError
        ``setting`` is not one of :data:`SETTINGS`.
    """
    _check_setting(setting)
    return tuple(f for f in FACTORS if f[0] not in CONDITIONAL or setting == 'sea')


def cell_key(values, setting: str) -> tuple[tuple[str, str], ...]:
    """The cell of a point: its (key, level) pairs in :data:`FACTORS` order.

    Parameters
    ----------
    values : mapping
        Scenario key -> value of the point (a study point's ``values``); every factor of
        ``setting`` except the :data:`CONDITIONAL` ones must be there (they default to
        their first level).
    setting : str
        The base's setting.

    Returns
    -------
    tuple of (str, str)
        A :data:`CONDITIONAL` factor only at sea with the level it needs: two points that
        differ in it elsewhere are the same cell.

    Raises
    ------
    StudyError
        A factor is missing, or a level is not one of its levels.
    """
    out = []
    for key, levels in factors(setting):
        if key in CONDITIONAL:
            needs, level = CONDITIONAL[key]
            if values.get(needs) != level:
                continue
            value = values.get(key, levels[0])
        elif key not in values:
            raise StudyError(f'factor {key!r} is not swept (values: {sorted(values)})')
        else:
            value = values[key]
        if value not in levels:
            raise StudyError(f'{key} = {value!r}: not a level of the matrix '
                             f'({", ".join(levels)})')
        out.append((key, value))
    return tuple(out)


def cells(setting: str) -> list[tuple[tuple[str, str], ...]]:
    """Every cell of a base of ``setting``, each once, in grid order (last factor
    fastest)."""
    keys = factors(setting)
    out: dict = {}
    for combo in itertools.product(*(levels for _, levels in keys)):
        out.setdefault(cell_key(dict(zip((k for k, _ in keys), combo)), setting), None)
    return list(out)


def one_run_a_cell(points, setting: str) -> list:
    """The first of ``points`` of each cell, in order: a grid study's points (or the tasks
    of one, :class:`auv_sim.study.runner.Task`) without those that repeat a cell.

    Parameters
    ----------
    points : iterable
        Objects with ``values``, the point's (key, value) pairs; one whose ``values`` are
        empty (the design point) is kept.
    setting : str

    Returns
    -------
    list
    """
    seen, out = set(), []
    for p in points:
        if not p.values:
            out.append(p)
            continue
        key = cell_key(dict(p.values), setting)
        if key not in seen:
            seen.add(key)
            out.append(p)
    return out


def thesis_cell(setting: str) -> tuple[tuple[str, str], ...]:
    """The cell of the thesis's own law (:data:`THESIS_LAW`) on a base of ``setting``."""
    return cell_key(THESIS_LAW, setting)


def worst_follower(row, field: str = METRIC) -> float | None:
    """The largest ``formation.<f>.<field>`` of a study table's row (the worst follower).

    Parameters
    ----------
    row : mapping
        A flattened row (:func:`auv_sim.study.runner.flatten` of a summary).
    field : str
        A per-follower field of the summary's ``formation`` block
        (``mean_error_m_after_150s``, ``final_error_m``).

    Returns
    -------
    float or None
        None for a failed run, a run without followers, or any follower without the
        figure (a run shorter than 150 s has no mean after 150 s).
    """
    if not _missing(row.get('error_type')):
        return None
    pattern = re.compile(r'formation\.[^.]+\.' + re.escape(field) + '$')
    values = [row[c] for c in row if pattern.match(c)]
    if not values or any(_missing(v) for v in values):
        return None
    return float(max(values))


def _missing(value) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def error_bound(setting: str, *, thesis_error: float | None = None) -> float:
    """The bound (m) a cell's worst follower's mean error after 150 s must be within.

    Parameters
    ----------
    setting : str
        ``'stop'``: :data:`ABSOLUTE_BOUNDS` alone; ``'calm'`` or ``'sea'``: the larger of
        the absolute bound and ``(1 + RELATIVE_MARGIN) * thesis_error``.
    thesis_error : float, optional
        The thesis's law's figure on the same base, m (needed unless ``'stop'``).

    Returns
    -------
    float

    Raises
    ------
    StudyError
        An unknown setting, or no finite non-negative ``thesis_error`` where it is needed.
    """
    _check_setting(setting)
    absolute = ABSOLUTE_BOUNDS[setting]
    if setting == 'stop':
        return absolute
    if (thesis_error is None or isinstance(thesis_error, bool)
            or not math.isfinite(thesis_error) or thesis_error < 0.0):
        raise StudyError(f'setting {setting!r}: the bound needs the thesis law\'s error '
                         f'(a finite number >= 0), got {thesis_error!r}')
    return max(absolute, (1.0 + RELATIVE_MARGIN) * float(thesis_error))


def classify(error: float | None, bound: float) -> str:
    """:data:`HOLDS` when ``error <= bound``, :data:`OVER` above it, :data:`FAILED` without
    a figure (None or NaN: the run failed or was too short)."""
    if _missing(error):
        return FAILED
    return HOLDS if float(error) <= bound else OVER


@dataclasses.dataclass(frozen=True)
class CellResult:
    """One cell of the matrix with its run's figures.

    Attributes
    ----------
    cell : tuple of (str, str)
        :func:`cell_key`.
    point : int
        The study's point that ran it.
    error : float or None
        The worst follower's mean error after 150 s, m.
    final_error : float or None
        The worst follower's final distance to its slot, m.
    messages : int or None
        Leader-velocity broadcasts.
    warnings : str or None
        The row's warnings (``'; '``-joined), the run's error for a failed one.
    status : str
        :func:`classify` of ``error`` against the base's bound.
    """

    cell: tuple
    point: int
    error: float | None
    final_error: float | None
    messages: int | None
    warnings: str | None
    status: str

    @property
    def levels(self) -> dict:
        """The cell as a dict, key -> level."""
        return dict(self.cell)


@dataclasses.dataclass(frozen=True)
class Matrix:
    """The matrix of one base: its setting, the thesis's law's figure, the bound and the
    cells in :func:`cells` order."""

    setting: str
    thesis_error: float | None
    bound: float
    results: tuple[CellResult, ...]

    def count(self, status: str) -> int:
        """Cells of class ``status``."""
        return sum(1 for r in self.results if r.status == status)

    def worst(self) -> CellResult | None:
        """The cell with the largest error (None if no cell has one)."""
        rated = [r for r in self.results if r.error is not None]
        return max(rated, key=lambda r: r.error) if rated else None


def _messages(row) -> int | None:
    value = row.get(MESSAGES)
    return None if _missing(value) else int(value)


def matrix(rows, setting: str) -> Matrix:
    """The classified matrix of a study's rows on a base of ``setting``.

    Parameters
    ----------
    rows : iterable of mapping
        The study table's rows (``read_table(dir).to_dict('records')``): ``point``,
        ``variant``, the factors' ``param.<key>`` columns and the summary's. The design
        point (``point < 0``) and baselines are left out.
    setting : str

    Returns
    -------
    Matrix

    Raises
    ------
    StudyError
        A cell of :func:`cells` has no row; two rows of one cell disagree (their worst
        errors, final errors or broadcasts differ); or the thesis's law has no figure on
        a calm or sea base.
    """
    keys = [k for k, _ in factors(setting)]
    by_cell: dict = {}
    for row in rows:
        if row.get('point', -1) < 0 or row.get('variant', 'point') != 'point':
            continue
        values = {k: row[_PARAM + k] for k in keys if not _missing(row.get(_PARAM + k))}
        cell = cell_key(values, setting)
        if _missing(row.get('error_type')):
            notes = None if _missing(row.get('warnings')) else str(row['warnings'])
        else:
            notes = f"{row['error_type']}: {row.get('error')}"
        result = CellResult(
            cell=cell, point=int(row['point']), error=worst_follower(row),
            final_error=worst_follower(row, 'final_error_m'), messages=_messages(row),
            warnings=notes, status=FAILED)
        seen = by_cell.get(cell)
        if seen is None:
            by_cell[cell] = result
        elif (seen.error, seen.final_error, seen.messages) != (
                result.error, result.final_error, result.messages):
            raise StudyError(f'points {seen.point} and {result.point} are the same cell '
                             f'({dict(cell)}) but their runs differ')
    missing = [c for c in cells(setting) if c not in by_cell]
    if missing:
        raise StudyError(f'{len(missing)} cells have no run, the first {dict(missing[0])}')
    thesis = by_cell[thesis_cell(setting)].error
    bound = error_bound(setting, thesis_error=thesis)
    results = tuple(dataclasses.replace(r, status=classify(r.error, bound))
                    for r in (by_cell[c] for c in cells(setting)))
    return Matrix(setting=setting, thesis_error=thesis, bound=bound, results=results)
