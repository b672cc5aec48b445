"""A sweep's folder: its record, its points and its result table, kept as rows finish.

The folder holds ``sweep.json`` (the spec's name, hash and entropy, the point count),
``spec.yaml`` (a copy of the spec), ``points/`` (each point's parameter file),
``results.parquet`` and ``results.csv`` (a row per finished point; see
:func:`~.run.run_point` for the columns). The Parquet table is rewritten whole after each
row (to a temporary file, then renamed, so a kill leaves the previous table), the CSV
gets the row appended; a rerun of the same spec reads the Parquet table and skips the
points in it.
"""

from __future__ import annotations

import csv
import json
import os
import secrets
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .spec import SweepError, SweepSpec, describe

__all__ = ['ResultTable', 'open_folder']

RECORD = 'sweep.json'
TABLE = 'results.parquet'
CSV = 'results.csv'


def open_folder(folder: Path, spec: SweepSpec, points: int | None = None) -> int:
    """Make or reopen the sweep's folder; the sweep's entropy (the spec's ``seed``, else
    the one recorded at the first start, else drawn now and recorded).

    Raises:
        SweepError: the folder holds a sweep of another spec (its hash differs).
    """
    record_path = folder / RECORD
    if record_path.exists():
        try:
            record = json.loads(record_path.read_text())
        except (OSError, ValueError) as err:
            raise SweepError(f'{record_path}: unreadable sweep record ({err})') from err
        if record.get('spec_sha256') != spec.digest:
            raise SweepError(f'{folder} holds the sweep of another spec ({record.get("spec")}, '
                             f'sha256 {str(record.get("spec_sha256"))[:12]}...): give another '
                             '--out, or remove the folder to start again')
        return int(record['entropy'])
    folder.mkdir(parents=True, exist_ok=True)
    entropy = spec.seed if spec.seed is not None else secrets.randbits(64)
    record = {**describe(spec), 'entropy': entropy, 'entropy_from': 'spec' if spec.seed
              is not None else 'drawn at the first start', 'points': points}
    shutil.copyfile(spec.path, folder / 'spec.yaml')
    tmp = record_path.with_suffix('.tmp')
    tmp.write_text(json.dumps(record, indent=2) + '\n')
    os.replace(tmp, record_path)
    return entropy


def _csv_value(value: Any) -> Any:
    return json.dumps(value) if isinstance(value, (list, tuple)) else value


class ResultTable:
    """The rows of a sweep, in the folder's Parquet and CSV files."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.rows: list[dict[str, Any]] = []
        table = folder / TABLE
        if table.exists():
            import pyarrow.parquet as pq

            try:
                self.rows = pq.read_table(table).to_pylist()
            except Exception as err:  # pyarrow raises its own errors for a bad file
                raise SweepError(f'{table}: unreadable result table ({err}); remove it to '
                                 'run every point again') from err
        self._csv_rows = self._rewrite_csv()

    def _rewrite_csv(self) -> int:
        """The CSV as the Parquet table has it (a kill between the two writes leaves the
        CSV a row ahead)."""
        path = self.folder / CSV
        if not self.rows:
            path.unlink(missing_ok=True)
            return 0
        tmp = path.with_suffix('.tmp')
        with tmp.open('w', newline='') as f:
            writer = csv.DictWriter(f, fieldnames=list(self.rows[0]))
            writer.writeheader()
            writer.writerows({k: _csv_value(v) for k, v in row.items()} for row in self.rows)
        os.replace(tmp, path)
        return len(self.rows)

    @property
    def done(self) -> set[int]:
        """Indices of the points with a row."""
        return {int(r['point']) for r in self.rows}

    def add(self, row: Mapping[str, Any]) -> None:
        """Keep a finished point's row (in both files at once)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.rows.append(dict(row))
        table = self.folder / TABLE
        tmp = table.with_suffix('.tmp')
        pq.write_table(pa.Table.from_pylist(self.rows), tmp)
        os.replace(tmp, table)
        path = self.folder / CSV
        if self._csv_rows == 0:
            self._csv_rows = self._rewrite_csv()
            return
        with path.open('a', newline='') as f:
            csv.DictWriter(f, fieldnames=list(self.rows[0])).writerow(
                {k: _csv_value(v) for k, v in row.items()})
        self._csv_rows += 1
