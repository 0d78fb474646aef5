"""CSV tables of a job folder as the report reads them: text cells, numeric columns, file lines.

Comment lines start with ``#``; a cell that is not a number where one is expected, a missing
column or a row of the wrong width is an :class:`~trajgen.errors.InputError` naming the file,
the line and the column.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError


@dataclass
class Table:
    """A CSV table: header, text cells by column, and the file line of each row."""

    file: Path
    header: list[str]
    rows: list[list[str]]
    lines: list[int]
    _cache: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def __len__(self) -> int:
        return len(self.rows)

    def has(self, name: str) -> bool:
        return name in self.header

    def text(self, name: str) -> list[str]:
        k = self._col(name)
        return [r[k] for r in self.rows]

    def num(self, name: str) -> np.ndarray:
        """Column as floats; empty cells are NaN. A cell that is not a number is an InputError."""
        if name not in self._cache:
            k = self._col(name)
            out = np.empty(len(self.rows))
            for i, r in enumerate(self.rows):
                c = r[k]
                try:
                    out[i] = float(c) if c != "" else math.nan
                except ValueError:
                    raise InputError(
                        f"column '{name}': expected a number, got {c!r}", self.file, line=self.lines[i]
                    ) from None
            self._cache[name] = out
        return self._cache[name]

    def _col(self, name: str) -> int:
        try:
            return self.header.index(name)
        except ValueError:
            raise InputError(
                f"missing column '{name}' (header: {','.join(self.header)})", self.file, line=1
            ) from None


def read_table(file: Path) -> Table:
    """Read a comma-separated table whose comment lines start with ``#``."""
    header: list[str] | None = None
    rows: list[list[str]] = []
    lines: list[int] = []
    try:
        fh = open(file, encoding="utf-8", newline="")
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror})", file) from None
    with fh:
        for no, raw in enumerate(csv.reader(ln for ln in fh), start=1):
            if not raw or (len(raw) == 1 and not raw[0].strip()) or raw[0].startswith("#"):
                continue
            cells = [c.strip() for c in raw]
            if header is None:
                header = cells
                continue
            if len(cells) != len(header):
                raise InputError(f"expected {len(header)} columns ({','.join(header)}), got {len(cells)}",
                                 file, line=no)
            rows.append(cells)
            lines.append(no)
    if header is None:
        raise InputError("expected a header line, found none", file, line=1)
    return Table(Path(file), header, rows, lines)
