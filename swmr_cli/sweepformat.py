"""The sweep results file contract: columns, their kinds, the CSV and JSON texts, and reading
a results file back (for ``swmr sweep``'s resume and for ``swmr plot``).

One row per (point, reference). CSV: a header ``point,<parameters...>,reference,...,key``
(every varied parameter is a column named by its path in the sweep file, between ``point``
and ``reference``), then the rows; numbers at full precision (``repr``), so that a file read
back gives the same numbers. JSON: ``{"swmr_sweep": 1, "parameters": [...], "columns":
[...], "rows": [...], "sweep": {...}, "layout": {...}, "target": ..., "answer": ...}``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import SwmrError

#: The JSON results' version key, and the version this code writes and reads.
VERSION_KEY = "swmr_sweep"
SWEEP_VERSION = 1

#: A row's state: planned (``ok``), refused as input (``invalid``: the point's layout or start
#: state, with the reason), planning raised (``failed``), or its worker died twice (``lost``).
STATUSES: tuple[str, ...] = ("ok", "invalid", "failed", "lost")

#: The columns after the parameters, with their kinds (``int``, ``float``, ``str``, ``bool``),
#: in file order. Errors [m] and [rad] are over rows 0..T of the plan (as ``swmr plan``
#: summarises it); step times [ms] over its planned steps.
RESULT_COLUMNS: dict[str, str] = {
    "reference": "str",
    "status": "str",
    "error": "str",
    "steps": "int",
    "max_position_error": "float",
    "rms_position_error": "float",
    "final_position_error": "float",
    "max_heading_error": "float",
    "rms_heading_error": "float",
    "metric_21": "float",
    "binding": "str",
    "binding_share": "float",
    "binding_limits": "str",
    "violating_steps": "int",
    "failed_checks": "str",
    "step_ms_median": "float",
    "step_ms_p99": "float",
    "iterations_mean": "float",
    "infeasible_periods": "int",
    "failed_periods": "int",
    "outcomes": "str",
    "depends_on_timing": "bool",
}
#: With ``--target``: the expression (the same in every row) and whether the row meets it.
TARGET_COLUMNS: dict[str, str] = {"target": "str", "meets_target": "bool"}
#: The last column: the hash of the point's layout and reference that resume keys on.
KEY = "key"

#: Result columns a target may name: the numbers of a planned row.
NUMERIC: tuple[str, ...] = tuple(
    name for name, kind in RESULT_COLUMNS.items() if kind in ("int", "float")
)


def columns(parameters: list[str], target: bool) -> list[str]:
    """Every column of a results file, in order."""
    cols = ["point", *parameters, *RESULT_COLUMNS]
    if target:
        cols += list(TARGET_COLUMNS)
    return [*cols, KEY]


def _kind(name: str) -> str:
    if name in RESULT_COLUMNS:
        return RESULT_COLUMNS[name]
    if name in TARGET_COLUMNS:
        return TARGET_COLUMNS[name]
    return "str" if name == KEY else "number"


def _cell(value: object) -> str:
    """A value as a CSV cell: empty for None, ``true``/``false``, numbers at full precision."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def csv_text(parameters: list[str], rows: list[dict[str, Any]], target: bool) -> str:
    """The results as CSV text (header and one line per row)."""
    cols = columns(parameters, target)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(cols)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in cols])
    return buf.getvalue()


def json_text(
    parameters: list[str], rows: list[dict[str, Any]], meta: dict[str, Any], target: bool
) -> str:
    """The results as a JSON document: ``meta`` (the sweep file, its layout, the target and
    its answer) with the parameters, the columns and the rows."""
    cols = columns(parameters, target)
    doc = {
        VERSION_KEY: SWEEP_VERSION,
        "parameters": parameters,
        "columns": cols,
        **meta,
        "rows": [{c: row.get(c) for c in cols} for row in rows],
    }
    return json.dumps(doc, indent=1, allow_nan=False) + "\n"


@dataclass
class SweepResults:
    """A results file read back.

    Attributes:
        path: The file.
        parameters: The varied parameters' columns, in order.
        rows: One dict per row, values typed as written (numbers, bools, None for empty).
        target: The target expression, or None.
        meta: The JSON document's other keys (empty for CSV).
    """

    path: str
    parameters: list[str]
    rows: list[dict[str, Any]]
    target: str | None = None
    meta: dict[str, Any] = field(default_factory=dict)


def _parse(name: str, text: str, src: str, line: int) -> object:
    """A CSV cell back into its value."""
    if text == "":
        return None
    kind = _kind(name)
    if kind == "str":
        return text
    if kind == "bool":
        if text not in ("true", "false"):
            raise SwmrError(
                f"{name} is {text!r}; expected true or false", source=src, field=f"line {line}"
            )
        return text == "true"
    integer = kind == "int" or (kind == "number" and _integral(text))
    try:
        value: float = int(text) if integer else float(text)
    except ValueError:
        raise SwmrError(
            f"{name} is {text!r}, not a number", source=src, field=f"line {line}"
        ) from None
    if isinstance(value, float) and not math.isfinite(value):
        raise SwmrError(
            f"{name} is {text!r}; expected a finite number", source=src, field=f"line {line}"
        )
    return value


def _integral(text: str) -> bool:
    """A parameter cell written as an integer (``6``, ``-2``): read back as an int."""
    return text.lstrip("-").isdigit()


def is_results_header(cols: list[str]) -> bool:
    """Whether a CSV header is a sweep results file's."""
    return bool(cols) and cols[0] == "point" and cols[-1] == KEY and "reference" in cols


def _from_csv(text: str, src: str) -> SweepResults | None:
    reader = csv.reader(io.StringIO(text))
    header = next(reader, [])
    if not is_results_header(header):
        return None
    parameters = header[1 : header.index("reference")]
    rows = []
    for line, cells in enumerate(reader, start=2):
        if not cells:
            continue
        if len(cells) != len(header):
            raise SwmrError(
                f"{len(cells)} cells for {len(header)} columns", source=src, field=f"line {line}"
            )
        rows.append({c: _parse(c, v, src, line) for c, v in zip(header, cells, strict=True)})
    target = next((str(r["target"]) for r in rows if r.get("target")), None)
    return SweepResults(src, parameters, rows, target)


def _from_json(text: str, src: str) -> SweepResults | None:
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError):
        return None
    if not isinstance(doc, dict) or VERSION_KEY not in doc:
        return None
    if doc[VERSION_KEY] != SWEEP_VERSION:
        raise SwmrError(
            f"sweep results version {doc[VERSION_KEY]!r}; this swmr reads {SWEEP_VERSION}",
            source=src,
            field=VERSION_KEY,
        )
    parameters, rows = doc.get("parameters"), doc.get("rows")
    if not isinstance(parameters, list) or not all(isinstance(p, str) for p in parameters):
        raise SwmrError("must be a list of names", source=src, field="parameters")
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise SwmrError("must be a list of objects", source=src, field="rows")
    meta = {k: v for k, v in doc.items() if k not in (VERSION_KEY, "parameters", "rows")}
    target = meta.get("target")
    return SweepResults(src, parameters, rows, target if isinstance(target, str) else None, meta)


def read_results(path: Path) -> SweepResults | None:
    """A sweep results file (CSV or JSON), or None for any other file (or none at all).

    Raises:
        SwmrError: a results file that cannot be read back (naming the line or the key).
    """
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError):
        return None
    src = str(path)
    if path.suffix.lower() == ".json":
        return _from_json(text, src)
    return _from_csv(text, src)
