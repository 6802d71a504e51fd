"""Plan files as `swmr check` reads them: CSV or JSON, validated for auditing."""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import PlanError
from ..planformat import PLAN_VERSION, POSE, REQUIRED, VERSION_KEY, WHEEL_SUFFIXES
from ..terms import Array


def _is_audited(name: str) -> bool:
    """Whether a column feeds a check, so bad values in it make the plan unusable."""
    return name in REQUIRED or name in POSE or name.endswith(WHEEL_SUFFIXES)


@dataclass(frozen=True)
class PlanData:
    """A plan file's columns, validated for auditing.

    Attributes:
        path: The file it was read from (used as the source of errors and reports).
        columns: Numeric columns by name, each a float array of one value per row. Always holds
            ``k, t, vx, vy, omega``; ``k`` counts up by 1 and ``t`` increases strictly [s].
        text: Columns that are not all numbers (e.g. ``status``), by name, as strings.
        header: The JSON file's ``header`` object (empty for CSV).
        notes: Lines a reader of another tool's format adds to the report (e.g. ``.traj``).
        pose_check: False when the poses come from another tool's motion model, so the Euler
            pose check does not apply (the terms still see the poses).
        samples: Another tool's own samples, for the force test at them (a Choreo ``.traj``):
            ``k`` (sample index), ``t`` [s], ``ax``, ``ay`` (chassis frame, the field-frame
            acceleration rotated by the heading) [m/s^2], ``alpha`` [rad/s^2]; with ``fx``,
            ``fy`` (per wheel in layout order, shape (S, N), chassis frame [N]) when the file
            has forces. None for swmr's own plans.
    """

    path: str
    columns: dict[str, Array]
    text: dict[str, tuple[str, ...]] = field(default_factory=dict)
    header: dict[str, object] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    pose_check: bool = True
    samples: dict[str, Array] | None = None

    @property
    def n_rows(self) -> int:
        """Number of rows."""
        return int(self.columns["k"].size)


Cell = str | float | int | bool | None


def _number(value: Cell) -> float | None:
    """A cell as a finite-or-not float, or None if it is not a number at all."""
    if isinstance(value, bool) or value is None:
        return None
    if isinstance(value, int | float):
        try:
            return float(value)
        except OverflowError:  # a JSON integer beyond float range
            return math.inf
    try:
        return float(value.strip())
    except ValueError:
        return None


def _columns_from_cells(
    names: list[str], cells: list[list[Cell]], where: list[str], src: str
) -> tuple[dict[str, Array], dict[str, tuple[str, ...]]]:
    """Convert a table of cells into numeric and text columns.

    Columns that feed a check must hold finite numbers in every row; other columns are numeric
    when every cell is a finite number and text otherwise.

    Raises:
        PlanError: a non-numeric or non-finite value in a checked column, naming the row.
    """
    numeric: dict[str, Array] = {}
    text: dict[str, tuple[str, ...]] = {}
    for j, name in enumerate(names):
        values = [_number(row[j]) for row in cells]
        good = [v is not None and math.isfinite(v) for v in values]
        if all(good):
            numeric[name] = np.array(values, dtype=float)
            continue
        if not _is_audited(name):
            text[name] = tuple("" if row[j] is None else str(row[j]) for row in cells)
            continue
        i = good.index(False)
        raw = "null" if cells[i][j] is None else str(cells[i][j])
        raw = raw if len(raw) <= 40 else raw[:37] + "..."
        if values[i] is None:
            msg = f"not a number ({raw!r}); column {name} needs a number in every row"
        else:
            msg = f"{raw!r} is not finite; replace NaN/inf in column {name} with a value"
        raise PlanError(msg, source=src, field=f"{where[i]}, column {name}")
    return numeric, text


def _check_header(names: list[str], src: str, where: str) -> None:
    """Reject empty or duplicate column names and missing required columns."""
    for j, name in enumerate(names):
        if not name:
            raise PlanError(
                f"column {j + 1} has no name; name it or remove it", source=src, field=where
            )
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise PlanError(
            f"duplicate column(s) {', '.join(dupes)}; keep one of each", source=src, field=where
        )
    missing = [c for c in REQUIRED if c not in names]
    if missing:
        raise PlanError(
            f"missing required column(s) {', '.join(missing)}; a plan needs at least "
            f"{','.join(REQUIRED)}",
            source=src,
            field=where,
        )


def _read_csv(text: str, src: str) -> tuple[list[str], list[list[Cell]], list[str]]:
    """Header, cells and row locations (``line N``) of a plan CSV."""
    reader = csv.reader(io.StringIO(text))
    names: list[str] | None = None
    cells: list[list[Cell]] = []
    where: list[str] = []
    try:
        for row in reader:
            if not any(c.strip() for c in row):
                continue
            if names is None:
                names = [c.strip() for c in row]
                _check_header(names, src, "header")
                continue
            if len(row) != len(names):
                raise PlanError(
                    f"{len(row)} fields but the header has {len(names)}; "
                    "give every row one value per column",
                    source=src,
                    field=f"line {reader.line_num}",
                )
            cells.append(list(row))
            where.append(f"line {reader.line_num}")
    except csv.Error as err:
        line = f"line {reader.line_num}"
        raise PlanError(f"malformed CSV: {err}", source=src, field=line) from None
    if names is None:
        raise PlanError("empty file; write a header and rows", source=src)
    return names, cells, where


def _read_json(
    text: str, src: str
) -> tuple[list[str], list[list[Cell]], list[str], dict[str, object]]:
    """Header object, column names, cells and row locations (``rows[i]``) of a plan JSON."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        line = f"line {err.lineno}"
        raise PlanError(f"malformed JSON: {err.msg}", source=src, field=line) from None
    except (RecursionError, ValueError) as err:  # absurd nesting, 5000-digit integers, ...
        raise PlanError(f"unusable JSON: {err}", source=src) from None
    if not isinstance(doc, dict):
        raise PlanError("the top level must be an object with swmr_plan, columns, rows", source=src)
    version = doc.get(VERSION_KEY)
    if version != PLAN_VERSION or isinstance(version, bool):
        raise PlanError(
            f"{VERSION_KEY} is {version!r}; this audit reads version {PLAN_VERSION} plan files",
            source=src,
            field=VERSION_KEY,
        )
    header = doc.get("header", {})
    if not isinstance(header, dict):
        raise PlanError("header must be an object", source=src, field="header")
    names = doc.get("columns")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise PlanError("columns must be a list of column names", source=src, field="columns")
    names = [n.strip() for n in names]
    _check_header(names, src, "columns")
    rows = doc.get("rows")
    if not isinstance(rows, list):
        raise PlanError("rows must be a list of rows", source=src, field="rows")
    cells: list[list[Cell]] = []
    where: list[str] = []
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != len(names):
            size = len(row) if isinstance(row, list) else type(row).__name__
            raise PlanError(
                f"got {size} values but there are {len(names)} columns; "
                "give every row one value per column",
                source=src,
                field=f"rows[{i}]",
            )
        for j, v in enumerate(row):
            if not (v is None or isinstance(v, str | int | float)):
                raise PlanError(
                    f"{type(v).__name__} value; cells must be numbers or strings",
                    source=src,
                    field=f"rows[{i}], column {names[j]}",
                )
        cells.append(list(row))
        where.append(f"rows[{i}]")
    return names, cells, where, {str(k): v for k, v in header.items()}


def load_plan(path: str | Path) -> PlanData:
    """Read and validate a plan file (CSV with a header row, or the JSON plan format).

    JSON is recognised by a ``.json`` suffix or a leading ``{``. Columns are matched by name,
    in any order; extra columns are kept.

    Args:
        path: The plan file.

    Returns:
        The plan's columns.

    Raises:
        PlanError: missing or unreadable file, malformed CSV/JSON, missing required column,
            non-numeric or non-finite value in a checked column, ``k`` not counting up by 1,
            ``t`` not strictly increasing, or no rows; naming the file and the line/column.
    """
    p = Path(path)
    src = str(p)
    try:
        raw = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise PlanError("file not found; check the path", source=src) from None
    except (OSError, UnicodeDecodeError) as err:
        raise PlanError(f"cannot read: {err}", source=src) from None
    header: dict[str, object] = {}
    if p.suffix.lower() == ".json" or raw.lstrip().startswith("{"):
        names, cells, where, header = _read_json(raw, src)
    else:
        names, cells, where = _read_csv(raw, src)
    if not cells:
        raise PlanError("no rows; a plan needs at least one row after the header", source=src)
    numeric, text = _columns_from_cells(names, cells, where, src)
    k, t = numeric["k"], numeric["t"]
    for i in range(k.size):
        if k[i] != round(k[i]):
            raise PlanError(
                f"k = {float(k[i])!r} is not an integer", source=src, field=f"{where[i]}, column k"
            )
        if i and k[i] != k[i - 1] + 1:
            raise PlanError(
                f"k = {k[i]:g} follows k = {k[i - 1]:g}; k must count up by 1 from row to row",
                source=src,
                field=f"{where[i]}, column k",
            )
        if i and not t[i] > t[i - 1]:
            raise PlanError(
                f"t = {float(t[i])!r} follows t = {float(t[i - 1])!r}; t must increase strictly",
                source=src,
                field=f"{where[i]}, column t",
            )
    return PlanData(path=src, columns=numeric, text=text, header=header)
