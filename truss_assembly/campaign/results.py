"""``results.csv`` of a campaign: one row per mission, written as each one finishes.

Every row is one physical line (values never hold a newline: see
:func:`~truss_assembly.campaign.cases.run_campaign_case`), appended with a single
``os.write`` on a file opened with ``O_APPEND``, so a process killed at any moment leaves
whole rows plus at most one torn last line. :meth:`ResultsFile.open` drops such a line
(rewriting the file through a temporary file and ``os.replace``), so the next run reads a
valid CSV and runs that case again. Replacing rows (``--rerun-failures``) rewrites the
file the same atomic way.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

from truss_assembly.core.errors import UserError


def _line(values: list[str]) -> bytes:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(values)
    text = buf.getvalue()
    if text.count("\n") != 1:
        raise ValueError("a results row must be one line")
    return text.encode()


class ResultsFile:
    """The results table at ``path`` with ``columns`` (the campaign's,
    :func:`~truss_assembly.campaign.cases.columns`)."""

    def __init__(self, path: str | Path, columns: list[str]):
        self.path = Path(path)
        self.columns = list(columns)
        self.dropped_torn_line = False

    def open(self) -> dict[str, dict[str, str]]:
        """Create the file (header only) or read it: case id -> row (the last row of an
        id wins). A torn last line is dropped; a file with other columns is a
        :class:`UserError` (another campaign's results)."""
        if not self.path.exists():
            self._replace([])
            return {}
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            data = data[:data.rfind(b"\n") + 1]
            self.dropped_torn_line = True
        reader = csv.reader(io.StringIO(data.decode()))
        header = next(reader, None)
        if header is None:
            self._replace([])
            return {}
        if header != self.columns:
            raise UserError(self.path, "columns", "written by a campaign with another grid "
                            "(other columns): use another --out folder")
        rows = {}
        for values in reader:
            if len(values) == len(header):
                row = dict(zip(header, values))
                rows[row["case_id"]] = row
        if self.dropped_torn_line:
            self._replace(list(rows.values()))
        return rows

    def append(self, row: dict[str, str]) -> None:
        """Append one row (missing columns empty) with one ``os.write``."""
        line = _line([row.get(c, "") for c in self.columns])
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        try:
            while line:                     # (a regular file takes it whole in practice)
                line = line[os.write(fd, line):]
        finally:
            os.close(fd)

    def rewrite(self, rows: list[dict[str, str]]) -> None:
        """Replace the whole table by ``rows`` (atomically)."""
        self._replace(rows)

    def _replace(self, rows: list[dict[str, str]]) -> None:
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "wb") as fh:
            fh.write(_line(self.columns))
            for row in rows:
                fh.write(_line([row.get(c, "") for c in self.columns]))
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)


def read_rows(path: str | Path) -> list[dict[str, str]]:
    """All whole rows of a results file, in file order (a torn last line left out)."""
    data = Path(path).read_bytes()
    if data and not data.endswith(b"\n"):
        data = data[:data.rfind(b"\n") + 1]
    return list(csv.DictReader(io.StringIO(data.decode())))
