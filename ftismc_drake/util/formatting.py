"""Text of numbers and errors, shared by messages, tables and CSV files."""

from __future__ import annotations

import csv
import io
import json
from typing import Iterable, Sequence

import numpy as np


def first_line(err: BaseException) -> str:
    """The first line of an exception's message, or its type's name when it has none."""
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def vector_text(values: Iterable, spec: str = ".4g", brackets: str = "[]") -> str:
    """A vector in a message, e.g. "[0.5236, 2.094]"."""
    return brackets[0] + ", ".join(format(float(v), spec) for v in values) + brackets[1]


def cell_text(value, spec: str = ".3e", none: str = "-") -> str:
    """A number in a Markdown table: `format(value, spec)`, `none` for None, yes/**NO** for booleans."""
    if value is None:
        return none
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "**NO**"
    return format(value, spec)


def csv_cell(value, float_spec: str | None = None) -> str:
    """A CSV cell: empty for None, true/false, floats as `format(value, float_spec)` (None: the
    shortest text that reads back to the same float), lists as JSON."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return repr(float(value)) if float_spec is None else format(float(value), float_spec)
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (list, tuple)):
        return json.dumps(value)
    return str(value)


def csv_text(columns: Sequence[str], rows: Iterable[dict], float_spec: str | None = ".6e") -> str:
    """Deterministic CSV: fixed column order, one `csv_cell` per value, "\\n" line ends."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([csv_cell(row.get(c), float_spec) for c in columns])
    return buffer.getvalue()
