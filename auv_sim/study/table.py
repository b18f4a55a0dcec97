"""The study's table on disk: one row a run, written as runs finish.

A study directory holds::

    study.yaml            the definition (a study file: ``auv-etc sweep --study`` reruns it)
    scenario.yaml         the scenario every point starts from, resolved (as ``auv-etc show``
                          prints it), to refuse resuming over a changed scenario file
    parts/part-NNNNNN.parquet   rows of the batches finished so far (one file a batch)
    table.parquet         all rows, once the study is complete (parts compacted into it)
    table.csv             the same, with ``--csv``

Each part is written to a temporary name and renamed, so a part on disk is complete: an
interrupted study loses only the batches still running. :func:`read_table` reads the
table and the parts together (duplicates of a run, as a crash between compaction and the
removal of the parts would leave, keep the newest). Rows are ordered by ``point``
(``-1`` the design point first) and variant (the point's run, then its periodic baseline);
columns: :data:`auv_sim.study.runner.ID_COLUMNS`, the swept values ``param.*``, the run's
error and warnings, ``trigger.*``, ``baseline.*``, then every metric by name.
"""
from __future__ import annotations

import os
import re
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from auv_sim.study.runner import ID_COLUMNS, PERIODIC, POINT

STUDY_FILE, SCENARIO_FILE, TABLE_FILE, CSV_FILE = (
    'study.yaml', 'scenario.yaml', 'table.parquet', 'table.csv')
PARTS = 'parts'
_PART_RE = re.compile(r'part-(\d+)\.parquet$')
_VARIANT_ORDER = {POINT: 0, PERIODIC: 1}
_LEADING = ID_COLUMNS + ('error_type', 'error', 'warnings')


def _natural(name: str):
    return [int(t) if t.isdigit() else t for t in re.split(r'(\d+)', name)]


def _column_rank(name: str):
    if name in _LEADING:
        return (0, _LEADING.index(name))
    for i, prefix in enumerate(('param.', 'trigger.', 'baseline.')):
        if name.startswith(prefix):
            return (1 + i, _natural(name))
    return (9, _natural(name))


def _write_atomic(table: pa.Table, path: Path) -> None:
    tmp = path.with_name(path.name + '.tmp')
    pq.write_table(table, tmp)
    os.replace(tmp, path)


class StudyTable:
    """Rows of a study directory (module docstring)."""

    def __init__(self, directory):
        self.dir = Path(directory)
        self.parts_dir = self.dir / PARTS
        self._next_part = None        # number of the next part file (listed once)

    @property
    def table_path(self) -> Path:
        return self.dir / TABLE_FILE

    def part_paths(self) -> list[Path]:
        if not self.parts_dir.is_dir():
            return []
        parts = [(int(m.group(1)), p) for p in self.parts_dir.iterdir()
                 if (m := _PART_RE.match(p.name))]
        return [p for _, p in sorted(parts)]

    def _sources(self) -> list[Path]:
        return ([self.table_path] if self.table_path.is_file() else []) + self.part_paths()

    def write_part(self, rows: list[dict]) -> Path | None:
        """Append finished rows as a new part file."""
        if not rows:
            return None
        self.parts_dir.mkdir(parents=True, exist_ok=True)
        if self._next_part is None:
            existing = self.part_paths()
            self._next_part = (int(_PART_RE.match(existing[-1].name).group(1)) + 1
                               if existing else 1)
        path = self.parts_dir / f'part-{self._next_part:06d}.parquet'
        self._next_part += 1
        names = list(dict.fromkeys(k for row in rows for k in row))   # every row's keys
        _write_atomic(pa.table({k: [row.get(k) for row in rows] for k in names}), path)
        return path

    def done(self) -> set[tuple[int, str]]:
        """(point, variant) of every run in the table."""
        keys: set = set()
        for path in self._sources():
            t = pq.read_table(path, columns=['point', 'variant'])
            keys.update(zip(t.column('point').to_pylist(), t.column('variant').to_pylist()))
        return keys

    def read(self, columns=None) -> pa.Table | None:
        """The table and the parts, deduplicated and ordered (module docstring).

        Parameters
        ----------
        columns : callable(list of str) -> list of str, optional
            Picks the columns to read from each file's columns (default all).
        """
        tables = []
        for path in self._sources():
            names = pq.read_schema(path).names
            tables.append(pq.read_table(path, columns=columns(names) if columns else None))
        if not tables:
            return None
        table = pa.concat_tables(tables, promote_options='permissive')
        keys = list(zip(table.column('point').to_pylist(), table.column('variant').to_pylist()))
        last = {k: i for i, k in enumerate(keys)}          # the newest copy of a run wins
        order = sorted(last.values(), key=lambda i: (keys[i][0],
                                                     _VARIANT_ORDER.get(keys[i][1], 9),
                                                     keys[i][1]))
        table = table.take(pa.array(order, type=pa.int64()))
        names = sorted(table.column_names, key=_column_rank)
        return table.select(names)

    def compact(self, *, csv: bool = False) -> Path | None:
        """Merge the parts into ``table.parquet`` (then remove them); ``csv``: also
        write ``table.csv``."""
        table = self.read()
        if table is None:
            return None
        parts = self.part_paths()
        if parts or not self.table_path.is_file():
            _write_atomic(table, self.table_path)
            for p in parts:
                p.unlink()
            with_tmp = list(self.parts_dir.glob('*.tmp')) if self.parts_dir.is_dir() else []
            for p in with_tmp:
                p.unlink()
            if self.parts_dir.is_dir() and not any(self.parts_dir.iterdir()):
                self.parts_dir.rmdir()
            self._next_part = None
        if csv:
            tmp = self.dir / (CSV_FILE + '.tmp')
            table.to_pandas().to_csv(tmp, index=False)
            os.replace(tmp, self.dir / CSV_FILE)
        return self.table_path


def read_table(directory):
    """The study's table as a :class:`pandas.DataFrame` (parts of an unfinished study
    included)."""
    table = StudyTable(directory).read()
    if table is None:
        raise FileNotFoundError(f'{directory}: no study table (no {TABLE_FILE}, no parts)')
    return table.to_pandas()
