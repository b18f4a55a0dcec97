"""The definition of a study and the points it runs.

A study is a scenario (preset or file), fixed overrides (``set``), axes over scenario keys
and what to add (``baseline: periodic``). Axes:

``grid``
    A list of values per key; the points are the Cartesian product of the grid axes in the
    order given, the last axis varying fastest. On the command line
    ``--grid KEY=V1,V2,...``: the text after ``=`` is read as the YAML flow list
    ``[V1,V2,...]``, so ``--grid communication_trigger.B=[0.005,0.005,0.005],[0.01,0.01,0.01]``
    has two list values.
``random``
    ``--random KEY=LOW:HIGH[:SCALE]`` with SCALE ``uniform`` (default), ``log`` (log-uniform,
    0 < LOW) or ``int`` (integers LOW..HIGH, e.g. ``channel.seed``), ``--samples S`` draws
    and ``--seed``. The draws are ``u = default_rng(seed).random((S, n_random))`` (column j
    for the j-th random axis), mapped ``LOW + (HIGH - LOW) u``, ``exp(log LOW + log(HIGH /
    LOW) u)`` or ``floor(LOW + (HIGH - LOW + 1) u)``. Every grid combination is crossed
    with the same S draws (common random numbers: differences between grid values are not
    confounded with different starts), samples varying fastest.

Point ``i`` is grid combination ``i // S`` with draw ``i % S``. Point ``-1`` is the design
point: the scenario with the study's ``set`` and none of the swept values (for a preset,
the thesis's design).

YAML study file (what ``study.yaml`` beside a table holds; ``auv-etc sweep --study FILE``)::

    study: comm_thresholds            # name, optional
    scenario: formation_etc           # preset or path (relative to the study file)
    set: {duration: 400.0}            # fixed overrides, optional
    grid:
      communication_trigger.A.0: [0.005, 0.01, 0.02]
    random:
      vehicles.follower_1.initial_state.0: [5.0, 15.0]          # or [low, high, log|int]
    samples: 200
    seed: 1
    baseline: periodic                # or null
"""
from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from auv_sim.scenario import AuvEtcError, MergedTree, load_yaml


class StudyError(AuvEtcError):
    """A study definition or sweep option is invalid; the message names the key and value."""


#: Scales of a random axis.
SCALES = ('uniform', 'log', 'int')
#: Baselines ``--baseline`` adds.
BASELINES = ('periodic',)
#: Point index of the design point (the scenario without swept values).
DESIGN_POINT = -1
_STUDY_KEYS = ('study', 'scenario', 'set', 'grid', 'random', 'samples', 'seed', 'baseline')


@dataclass(frozen=True)
class Axis:
    """One swept scenario key.

    Parameters
    ----------
    key : str
        Dotted scenario key (``communication_trigger.A.0``), as ``--set`` takes it.
    values : tuple
        Grid values (empty for a random axis).
    low, high : float
        Random axis range (inclusive for ``int``).
    scale : str or None
        ``None`` for a grid axis, else one of :data:`SCALES`.
    """

    key: str
    values: tuple = ()
    low: float = 0.0
    high: float = 0.0
    scale: str | None = None

    @property
    def is_random(self) -> bool:
        return self.scale is not None

    def draw(self, u: np.ndarray) -> list:
        """Values of this random axis for uniform draws ``u`` in [0, 1), as Python numbers."""
        if self.scale == 'uniform':
            x = self.low + (self.high - self.low) * u
        elif self.scale == 'log':
            x = np.exp(math.log(self.low) + math.log(self.high / self.low) * u)
        else:
            x = np.minimum(np.floor(self.low + (self.high - self.low + 1.0) * u), self.high)
            return [int(v) for v in x]
        return [float(v) for v in x]


@dataclass(frozen=True)
class Study:
    """A study definition (module docstring).

    ``sets`` are ``(key, value)`` pairs, values already parsed; ``base_dir`` is the folder
    a relative scenario path is resolved against (the study file's; not saved).
    """

    scenario: str
    sets: tuple[tuple[str, object], ...] = ()
    axes: tuple[Axis, ...] = ()
    samples: int | None = None
    seed: int = 0
    baseline: str | None = None
    name: str = ''
    base_dir: str = field(default='', compare=False)

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if not a.is_random)

    @property
    def random_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.is_random)

    @property
    def n_points(self) -> int:
        """Swept points (the design point not counted; none without axes)."""
        if not self.axes:
            return 0
        n = self.samples if self.random_axes else 1
        for a in self.grid_axes:
            n *= len(a.values)
        return n

    def scenario_path(self) -> str:
        """The scenario as :func:`auv_sim.scenario.load.load_scenario` takes it: a preset name,
        or a file's absolute path (a relative one is relative to ``base_dir``, the study
        file's folder, else to the working directory)."""
        p = Path(self.scenario).expanduser()
        if p.suffix in ('.yaml', '.yml') or '/' in self.scenario:
            return str((Path(self.base_dir or '.') / p).resolve())
        return self.scenario

    def set_overrides(self) -> list[str]:
        return [override_text(k, v) for k, v in self.sets]

    def to_dict(self) -> dict:
        """The YAML study file layout (module docstring); ``from_dict`` reads it back."""
        out: dict = {}
        if self.name:
            out['study'] = self.name
        out['scenario'] = self.scenario_path()
        if self.sets:
            out['set'] = {k: v for k, v in self.sets}
        grid = {a.key: list(a.values) for a in self.grid_axes}
        if grid:
            out['grid'] = grid
        rand = {a.key: [a.low, a.high] + ([] if a.scale == 'uniform' else [a.scale])
                for a in self.random_axes}
        if rand:
            out['random'] = rand
            out['samples'] = self.samples
        out['seed'] = self.seed
        out['baseline'] = self.baseline
        return out


def override_text(key: str, value) -> str:
    """``key=value`` with the value written as JSON (a YAML flow value that reads back
    as the same float, list or string)."""
    return f'{key}={json.dumps(value, allow_nan=False)}'


# ----------------------------------------------------------------------------- parsing

def _yaml_value(text: str, what: str):
    try:
        return load_yaml(text)
    except yaml.YAMLError as err:
        raise StudyError(f'{what}: {text!r} is not valid YAML') from err


def _split(item: str, option: str) -> tuple[str, str]:
    key, sep, text = item.partition('=')
    key = key.strip()
    if not sep or not key or not text.strip():
        raise StudyError(f'{option} {item!r}: expected KEY=VALUES')
    return key, text


def parse_set(item: str) -> tuple[str, object]:
    """``--set KEY=VALUE`` -> (key, parsed value)."""
    key, text = _split(item, '--set')
    return key, _yaml_value(text, f'--set {key}')


def parse_grid(item: str) -> Axis:
    """``--grid KEY=V1,V2,...`` -> grid axis (values read as the YAML list ``[V1,V2,...]``)."""
    key, text = _split(item, '--grid')
    values = _yaml_value(f'[{text}]', f'--grid {key}')
    return _grid_axis(key, values, f'--grid {key}')


def _grid_axis(key: str, values, what: str) -> Axis:
    if not isinstance(values, list) or not values:
        raise StudyError(f'{what}: {values!r}: expected a non-empty list of values')
    for v in values:
        try:
            json.dumps(v, allow_nan=False)
        except (TypeError, ValueError) as err:
            raise StudyError(f'{what}: value {v!r} is not a number, string or list of '
                             'them') from err
    return Axis(key=key, values=tuple(values))


def parse_random(item: str) -> Axis:
    """``--random KEY=LOW:HIGH[:SCALE]`` -> random axis."""
    key, text = _split(item, '--random')
    parts = text.split(':')
    if len(parts) not in (2, 3):
        raise StudyError(f'--random {key}: {text!r}: expected LOW:HIGH or LOW:HIGH:SCALE '
                         f'(SCALE {", ".join(SCALES)})')
    bounds = [_yaml_value(p, f'--random {key}') for p in parts[:2]]
    return _random_axis(key, bounds + parts[2:], f'--random {key}')


def _random_axis(key: str, spec, what: str) -> Axis:
    if isinstance(spec, dict):
        spec = [spec.get('low'), spec.get('high')] + (
            [spec['scale']] if 'scale' in spec else [])
    if not isinstance(spec, list) or len(spec) not in (2, 3):
        raise StudyError(f'{what}: {spec!r}: expected [low, high] or [low, high, scale]')
    scale = spec[2] if len(spec) == 3 else 'uniform'
    if scale not in SCALES:
        raise StudyError(f'{what}: scale {scale!r}: must be one of {", ".join(SCALES)}')
    low, high = spec[0], spec[1]
    for name, v in (('low', low), ('high', high)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise StudyError(f'{what}: {name} = {v!r}: must be a finite number')
    if not low <= high:
        raise StudyError(f'{what}: low = {low!r} > high = {high!r}')
    if scale == 'log' and not low > 0:
        raise StudyError(f'{what}: low = {low!r}: a log scale needs low > 0')
    if scale == 'int' and (low != int(low) or high != int(high)):
        raise StudyError(f'{what}: [{low!r}, {high!r}]: an int scale needs integer bounds')
    if scale == 'int':
        low, high = int(low), int(high)
    else:
        low, high = float(low), float(high)
    return Axis(key=key, low=low, high=high, scale=scale)


def _check(study: Study) -> Study:
    keys = [a.key for a in study.axes]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise StudyError(f'key {dup[0]!r} is swept twice')
    if study.random_axes:
        if study.samples is None:
            raise StudyError('--random needs --samples N (the number of draws)')
    elif study.samples is not None:
        raise StudyError(f'--samples {study.samples}: only with --random axes')
    if study.samples is not None and (isinstance(study.samples, bool) or not isinstance(
            study.samples, int) or study.samples < 1):
        raise StudyError(f'samples = {study.samples!r}: must be an integer >= 1')
    if isinstance(study.seed, bool) or not isinstance(study.seed, int) or study.seed < 0:
        raise StudyError(f'seed = {study.seed!r}: must be an integer >= 0')
    if study.baseline is not None and study.baseline not in BASELINES:
        raise StudyError(f'baseline = {study.baseline!r}: must be one of '
                         f'{", ".join(BASELINES)} (or none)')
    if not isinstance(study.scenario, str) or not study.scenario:
        raise StudyError(f'scenario = {study.scenario!r}: must be a preset name or a path')
    return study


def study_from_args(*, scenario: str, sets=(), grid=(), random=(), samples=None, seed=0,
                    baseline=None, name='') -> Study:
    """A study from command-line items (``--set``, ``--grid``, ``--random`` strings)."""
    pairs: dict = {}
    for item in sets:
        k, v = parse_set(item)
        pairs.pop(k, None)            # a later --set of the same key wins, in its place
        pairs[k] = v
    axes = tuple(parse_grid(g) for g in grid) + tuple(parse_random(r) for r in random)
    return _check(Study(scenario=scenario, sets=tuple(pairs.items()), axes=axes,
                        samples=samples, seed=seed, baseline=baseline, name=name))


def study_from_dict(tree, *, source: str = '<study>', base_dir: str = '') -> Study:
    """A study from the YAML study file layout (module docstring)."""
    if not isinstance(tree, dict):
        raise StudyError(f'{source}: a study must be a YAML mapping, got '
                         f'{type(tree).__name__}')
    unknown = [k for k in tree if k not in _STUDY_KEYS]
    if unknown:
        raise StudyError(f'{source}: unknown key {unknown[0]!r} (keys: '
                         f'{", ".join(_STUDY_KEYS)})')
    if 'scenario' not in tree:
        raise StudyError(f"{source}: key 'scenario' is missing")

    def mapping(key):
        value = tree.get(key) or {}
        if not isinstance(value, dict):
            raise StudyError(f'{source}: key {key!r} = {value!r}: must be a mapping')
        return value

    raw_sets = tree.get('set') or {}
    if isinstance(raw_sets, list):
        sets = []
        for item in raw_sets:
            if not isinstance(item, str):
                raise StudyError(f"{source}: key 'set': item {item!r}: expected 'key=value'")
            sets.append(parse_set(item))
    else:
        sets = [(str(k), v) for k, v in mapping('set').items()]
    axes = [_grid_axis(str(k), v, f'{source}: grid.{k}') for k, v in mapping('grid').items()]
    axes += [_random_axis(str(k), v, f'{source}: random.{k}')
             for k, v in mapping('random').items()]
    try:
        return _check(Study(scenario=tree['scenario'], sets=tuple(sets), axes=tuple(axes),
                            samples=tree.get('samples'), seed=tree.get('seed', 0),
                            baseline=tree.get('baseline'), name=str(tree.get('study') or ''),
                            base_dir=base_dir))
    except StudyError as err:
        raise StudyError(f'{source}: {err}') from err


def load_study(path) -> Study:
    """Read a YAML study file; a relative ``scenario`` path is relative to its folder."""
    path = Path(path)
    try:
        tree = load_yaml(path.read_text(encoding='utf-8'))
    except OSError as err:
        raise StudyError(f'{path}: cannot read study file: {err}') from err
    except yaml.YAMLError as err:
        raise StudyError(f'{path}: invalid YAML: {err}') from err
    return study_from_dict(tree, source=str(path), base_dir=str(path.parent.resolve()))


def dump_study(study: Study) -> str:
    """The study as a YAML study file."""
    return yaml.safe_dump(study.to_dict(), sort_keys=False, default_flow_style=None)


# ----------------------------------------------------------------------------- points

@dataclass(frozen=True)
class Point:
    """One run of a study: index, draw and the swept (key, value) pairs in axis order."""

    index: int
    sample: int | None
    values: tuple[tuple[str, object], ...]

    def overrides(self) -> list[str]:
        return [override_text(k, v) for k, v in self.values]


def generate_points(study: Study) -> list[Point]:
    """The study's points in order (module docstring), the design point not included
    (a study without axes has none: it runs the design point, and its baseline)."""
    if not study.axes:
        return []
    grid = study.grid_axes
    rand = study.random_axes
    samples = study.samples if rand else 1
    draws: list[list] = [[] for _ in range(samples)]
    if rand:
        u = np.random.default_rng(study.seed).random((samples, len(rand)))
        columns = [axis.draw(u[:, j]) for j, axis in enumerate(rand)]
        draws = [[(axis.key, columns[j][s]) for j, axis in enumerate(rand)]
                 for s in range(samples)]
    out = []
    for g, combo in enumerate(itertools.product(*(a.values for a in grid))):
        fixed = [(a.key, v) for a, v in zip(grid, combo)]
        for s in range(samples):
            out.append(Point(index=g * samples + s, sample=s if rand else None,
                             values=tuple(fixed + draws[s])))
    return out


def design_point() -> Point:
    """The design point: the scenario as given, no swept value (index :data:`DESIGN_POINT`)."""
    return Point(index=DESIGN_POINT, sample=None, values=())


# ----------------------------------------------------------------------------- scenarios

@dataclass(frozen=True)
class BaseTree(MergedTree):
    """The study's scenario merged over its bases with the study's ``set`` applied, not
    validated: what every point starts from (shipped to workers, so a remote worker needs
    neither the scenario file nor to re-read it)."""

    @classmethod
    def of(cls, study: Study) -> 'BaseTree':
        return cls.load(study.scenario_path(), study.set_overrides())

    def scenario(self, overrides, *, label: str = 'sweep'):
        """The validated scenario with ``overrides`` (``key=value`` strings) applied.

        Raises
        ------
        ScenarioError
            The override or the resulting scenario is invalid (names key and value).
        """
        return super().scenario(overrides, label=label)
