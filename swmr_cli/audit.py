"""``swmr check``: audit a finished plan against its layout, sharing no formula with the planner."""

from __future__ import annotations

import csv
import io
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import PlanError, PluginError, quoted
from .terms import Array, Trajectory

if TYPE_CHECKING:  # the audit needs only the model's attributes, not the planner's code
    from .model import Model

#: Columns every plan must have.
REQUIRED: tuple[str, ...] = ("k", "t", "vx", "vy", "omega")
#: Pose columns; the pose check runs when all three are present.
POSE: tuple[str, ...] = ("x", "y", "psi")
#: Per-wheel column suffixes, after ``<wheel name>``.
WHEEL_SUFFIXES: tuple[str, ...] = ("_angle", "_speed", "_rate")

#: A wheel at or below this ground speed is stopped and holds its angle [m/s].
STOP_SPEED = 1e-9
#: Alignment tolerance: absolute part [m/s] and relative part (times |z_n|).
ALIGN_ATOL = 1e-9
ALIGN_RTOL = 1e-9
#: Rate-column tolerance, relative to the steering-rate limit (times steer_rate [rad/s]).
RATE_RTOL = 1e-9
#: Pose tolerance per Euler step [m] for x, y and [rad] for psi.
POSE_ATOL = 1e-9

#: Checks of the plan's columns against each other (not of a limit): an absolute error.
CONSISTENCY: frozenset[str] = frozenset({"alignment", "rate_column", "pose"})

#: Header of :meth:`Report.rows`.
TABLE_COLUMNS: tuple[str, ...] = (
    "check",
    "wheel",
    "rows",
    "violations",
    "worst",
    "bound",
    "use / margin",
    "worst at k",
    "first violation (k)",
)


def _is_audited(name: str) -> bool:
    """Whether a column feeds a check, so bad values in it make the plan unusable."""
    return name in REQUIRED or name in POSE or name.endswith(WHEEL_SUFFIXES)


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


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
    """

    path: str
    columns: dict[str, Array]
    text: dict[str, tuple[str, ...]] = field(default_factory=dict)
    header: dict[str, object] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    pose_check: bool = True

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
    version = doc.get("swmr_plan")
    if version != 1 or isinstance(version, bool):
        raise PlanError(
            f"swmr_plan is {version!r}; this audit reads version 1 plan files",
            source=src,
            field="swmr_plan",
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


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CheckResult:
    """One check on one wheel (or on the whole plan).

    Attributes:
        check: What is checked: ``alignment``, ``rate_column``, ``steering_rate``, ``pose`` or
            the name of a constraint term's evaluation (e.g. ``wheel_speed``).
        wheel: The wheel's name, or None for whole-plan checks.
        rows: Number of rows (or row-to-row steps) checked.
        violations: How many of them are over the limit (tolerance included).
        worst_percent: Largest value as a percentage of its limit (tolerance not included, so
            a value over 100 may still pass with ``--tolerance``); None when nothing was
            checked or the limit is not positive.
        first_violation: The plan's ``k`` of the first violating row, or None.
        worst: The largest value, in ``unit``; None when nothing was checked.
        limit: The limit at the worst row, in ``unit`` (tolerance not included); for a
            consistency check (see :attr:`kind`) the tolerance of the comparison.
        unit: Unit of ``worst`` and ``limit``.
        derived: True when wheel angles or speeds the check needs were not columns of the plan
            and were derived from the chassis velocity instead.
        worst_k: The plan's ``k`` of the worst row, or None.
        violating_k: The plan's ``k`` of every violating row.
    """

    check: str
    wheel: str | None
    rows: int
    violations: int
    worst_percent: float | None
    first_violation: int | None
    worst: float | None = None
    limit: float | None = None
    unit: str = ""
    derived: bool = False
    worst_k: int | None = None
    violating_k: tuple[int, ...] = ()

    @property
    def ok(self) -> bool:
        """No violation."""
        return self.violations == 0

    @property
    def kind(self) -> str:
        """``consistency`` (columns agreeing with each other: ``worst`` is an absolute error),
        ``margin`` (a bound that is not positive, such as a half-plane's 0: reported as
        ``limit - worst``) or ``limit`` (a positive bound: reported as a use in %)."""
        if self.check in CONSISTENCY:
            return "consistency"
        if self.limit is not None and self.limit <= 0:
            return "margin"
        return "limit"

    @property
    def margin(self) -> float | None:
        """limit - worst, in ``unit`` (negative when broken); None when nothing was checked."""
        if self.worst is None or self.limit is None:
            return None
        return self.limit - self.worst

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON form (str, int, float, bool, None only)."""
        return {
            "check": self.check,
            "wheel": self.wheel,
            "ok": self.ok,
            "kind": self.kind,
            "rows": self.rows,
            "violations": self.violations,
            "worst_percent": self.worst_percent,
            "first_violation": self.first_violation,
            "worst": self.worst,
            "limit": self.limit,
            "margin": self.margin,
            "unit": self.unit,
            "derived": self.derived,
            "worst_k": self.worst_k,
            "violating_k": list(self.violating_k),
        }

    def row(self, full: bool = False) -> tuple[str, ...]:
        """Table cells in the order of :data:`TABLE_COLUMNS`.

        Args:
            full: Every number at full float64 precision (shortest round-trip form) instead of
                6 significant digits.
        """
        unit = f" {self.unit}" if self.unit else ""

        def num(x: float | None) -> str:
            return "-" if x is None else f"{_number_text(x, full)}{unit}"

        if self.kind == "consistency":
            worst, bound, use = f"error {num(self.worst)}", f"tolerance {num(self.limit)}", "-"
        elif self.kind == "margin":
            worst, bound, use = num(self.worst), num(self.limit), f"margin {num(self.margin)}"
        else:
            worst, bound = num(self.worst), num(self.limit)
            use = "-" if self.worst_percent is None else _percent_text(self.worst_percent, full)
        if self.worst is None:
            worst = "-"
        return (
            f"{self.check} (derived)" if self.derived else self.check,
            self.wheel or "-",
            str(self.rows),
            str(self.violations),
            worst,
            bound,
            use,
            "-" if self.worst_k is None else str(self.worst_k),
            "-" if self.first_violation is None else str(self.first_violation),
        )

    def describe(self) -> str:
        """One phrase for the summary line, e.g. ``steering_rate worst 23.1 rad/s (limit 15.7)
        at wheel fl, k = 35``."""
        unit = f" {self.unit}" if self.unit else ""
        where = f"wheel {self.wheel}, " if self.wheel else ""
        if self.worst is None or self.limit is None:
            k = self.first_violation
            return f"{self.check} not finite at {where}k = {k}"
        w, lim = _number_text(self.worst, False), _number_text(self.limit, False)
        if self.kind == "consistency":
            what = f"error {w}{unit} (tolerance {lim})"
        elif self.kind == "margin":
            m = self.margin
            assert m is not None
            what = f"margin {_number_text(m, False)}{unit}"
        else:
            what = f"worst {w}{unit} (limit {lim})"
        return f"{self.check} {what} at {where}k = {self.worst_k}"


def _number_text(x: float, full: bool) -> str:
    """A number for a report: shortest round-trip form when ``full``, else 6 digits."""
    return repr(float(x)) if full else f"{x:.6g}"


def _percent_text(p: float, full: bool) -> str:
    """A use in %, rounded down (99.99999 % never shows as 100.0000 %) unless ``full``."""
    return f"{p!r} %" if full else f"{math.floor(p * 1e4) / 1e4:.4f} %"


def _severity(c: CheckResult) -> float:
    """How badly a check is broken, to pick the worst of several (larger is worse)."""
    if c.worst is None:
        return math.inf
    if c.kind == "limit" and c.worst_percent is not None:
        return c.worst_percent
    m = c.margin
    return c.worst if m is None else -m


@dataclass(frozen=True)
class Report:
    """The audit of one plan.

    Attributes:
        plan: Path of the audited plan file.
        tolerance: Relative slack allowed on limit checks (``--tolerance``).
        checks: Every check, grouped by check then wheel in layout order.
        notes: Things the audit could not check or that look suspicious, one line each.
        integrator: Which motion the plan's poses follow: ``exact`` (the SE(2) exponential),
            ``euler`` (forward Euler, eq. 19), ``either`` (both within the pose tolerance, as
            when no row turns) or
            None (no pose columns, or poses the pose check does not apply to).
    """

    plan: str
    tolerance: float
    checks: list[CheckResult]
    notes: tuple[str, ...] = ()
    integrator: str | None = None

    @property
    def ok(self) -> bool:
        """Every check passed."""
        return all(c.ok for c in self.checks)

    @property
    def failed(self) -> list[CheckResult]:
        """The checks with violations."""
        return [c for c in self.checks if not c.ok]

    def flagged_k(self) -> list[int]:
        """Every step ``k`` at which some check is violated, sorted."""
        return sorted({k for c in self.checks for k in c.violating_k})

    def summary(self) -> str:
        """The one-line verdict ``swmr check`` prints first.

        ``FAIL: 2 of 17 checks: <worst failing row of each failing check>; ...`` or
        ``OK: 17 checks hold (worst use: wheel_speed 99.9999 %)``.
        """
        n = len(self.checks)
        if not self.ok:
            worst: dict[str, CheckResult] = {}
            for c in self.failed:
                old = worst.get(c.check)
                if old is None or _severity(c) > _severity(old):
                    worst[c.check] = c
            parts = "; ".join(c.describe() for c in worst.values())
            return f"FAIL: {len(self.failed)} of {n} checks: {parts}"
        used = [c for c in self.checks if c.kind == "limit" and c.worst_percent is not None]
        if not used:
            return f"OK: {n} checks hold"
        top = max(used, key=lambda c: c.worst_percent or 0.0)
        assert top.worst_percent is not None
        use = _percent_text(top.worst_percent, False)
        return f"OK: {n} checks hold (worst use: {top.check} {use})"

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON form for ``swmr check --json``."""
        return {
            "plan": self.plan,
            "ok": self.ok,
            "summary": self.summary(),
            "tolerance": self.tolerance,
            "checks": [c.to_dict() for c in self.checks],
            "notes": list(self.notes),
            "integrator": self.integrator,
        }

    def rows(self, full: bool = False, every: bool = True) -> list[tuple[str, ...]]:
        """Table rows (strings) under :data:`TABLE_COLUMNS`, one per check.

        Args:
            full: Numbers at full precision (see :meth:`CheckResult.row`).
            every: Every check; False for the failing ones only.
        """
        return [c.row(full) for c in self.checks if every or not c.ok]

    def plain(self, every: bool = False) -> str:
        """The report as plain text: the summary line, an aligned table with full numbers
        (failing checks only unless ``every``), then the notes."""
        lines = [self.summary()]
        rows = self.rows(full=True, every=every)
        if rows:
            table = [TABLE_COLUMNS, *rows]
            widths = [max(len(r[j]) for r in table) for j in range(len(TABLE_COLUMNS))]
            lines.append("")
            for r in table:
                lines.append("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
        lines += [f"note: {note}" for note in self.notes]
        return "\n".join(lines) + "\n"


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _summarise(
    check: str,
    wheel: str | None,
    k: Array,
    value: Array,
    limit: Array | float,
    bound: Array | float,
    unit: str,
    derived: bool = False,
) -> CheckResult:
    """Count rows where ``value > bound`` and find the worst ``value / limit``.

    Args:
        check: Check name.
        wheel: Wheel name or None.
        k: The plan's step number of each checked row.
        value: The checked quantity per row, in ``unit``.
        limit: Its nominal limit (scalar or per row), in ``unit``.
        bound: The limit with tolerance applied; a row violates where ``value > bound`` or
            ``value`` is not finite.
        unit: Unit of value and limit.
        derived: See :class:`CheckResult`.
    """
    n = int(value.size)
    lim = np.broadcast_to(np.asarray(limit, dtype=float), value.shape)
    bad = ~(value <= bound)  # NaN counts as a violation
    violations = int(np.count_nonzero(bad))
    flagged = tuple(int(v) for v in k[bad])
    first = flagged[0] if violations else None
    if n == 0:
        return CheckResult(check, wheel, 0, 0, None, None, None, None, unit, derived)
    if not np.all(np.isfinite(value)):
        return CheckResult(
            check, wheel, n, violations, None, first, None, None, unit, derived, None, flagged
        )
    if np.all(lim > 0):
        ratio = value / lim
        i = int(np.argmax(ratio))
        percent = _finite_or_none(float(100.0 * ratio[i]))
    else:
        i = int(np.argmax(value))
        percent = None
    return CheckResult(
        check,
        wheel,
        n,
        violations,
        percent,
        first,
        float(value[i]),
        float(lim[i]),
        unit,
        derived,
        int(k[i]),
        flagged,
    )


# --------------------------------------------------------------------------------------------
# Formulas (the audit's own; deliberately not shared with the planner)
# --------------------------------------------------------------------------------------------


def wrap(angle: Array, period: float) -> Array:
    """Wrap angles into [-period/2, period/2) [rad]."""
    return np.asarray(np.mod(angle + period / 2, period) - period / 2, dtype=float)


def derive_angles(zx: Array, zy: Array) -> Array:
    """Wheel headings implied by wheel velocities, by the REP-103/WPILib convention.

    A moving wheel points along its velocity modulo pi, choosing the heading nearest its
    previous angle (so it may roll backward instead of steering more than 90 degrees); a stopped
    wheel (``|z| <= STOP_SPEED``) holds its angle. Before row 0 the angle is the heading of
    row 0's velocity if the wheel moves, else 0.

    Args:
        zx: Wheel velocity x component, shape (T, N) [m/s].
        zy: Wheel velocity y component, shape (T, N) [m/s].

    Returns:
        Angles, shape (T, N) [rad], counter-clockwise from the chassis x axis.
    """
    heading = np.arctan2(zy, zx)
    moving = np.hypot(zx, zy) > STOP_SPEED
    out = np.empty_like(heading)
    if heading.shape[0] == 0:
        return out
    prev = np.where(moving[0], heading[0], 0.0)
    for i in range(heading.shape[0]):
        prev = np.where(moving[i], prev + wrap(heading[i] - prev, math.pi), prev)
        out[i] = prev
    return out


def euler_poses(nu: Array, dt: Array, start: Sequence[float] = (0.0, 0.0, 0.0)) -> Array:
    """World poses by forward Euler, each velocity held for its step.

    Args:
        nu: Chassis velocities (vx, vy, omega), shape (T, 3) [m/s, m/s, rad/s].
        dt: Step lengths t_(k+1) - t_k, shape (T-1,) [s].
        start: Pose at row 0 (x, y, psi) [m, m, rad].

    Returns:
        Poses, shape (T, 3) [m, m, rad].
    """
    poses = np.empty((nu.shape[0], 3))
    x, y, psi = (float(v) for v in start)
    for i in range(nu.shape[0]):
        poses[i] = (x, y, psi)
        if i < dt.size:
            c, s = math.cos(psi), math.sin(psi)
            vx, vy, om = (float(v) for v in nu[i])
            h = float(dt[i])
            x, y, psi = x + h * (c * vx - s * vy), y + h * (s * vx + c * vy), psi + h * om
    return poses


def _arc(t: Array) -> tuple[Array, Array]:
    """sin t / t and (1 - cos t) / t, by their series near t = 0."""
    small = np.abs(t) < 1e-4
    safe = np.where(small, 1.0, t)
    half = np.sin(0.5 * safe)
    a = np.where(small, 1.0 - t * t / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 * t - t**3 / 24.0, 2.0 * half * half / safe)
    return a, b


def step_misses(poses: Array, nu: Array, dt: Array, integrator: str) -> Array:
    """Per row k >= 1, how far pose k is from pose k-1 moved by nu^(k-1) over dt [m | rad].

    Args:
        integrator: ``euler`` (forward Euler) or ``exact`` (the SE(2) exponential: the
            chassis moves along an arc, Rot(psi) V(omega dt) (vx, vy) dt, with
            V(t) = [[sin t / t, -(1 - cos t) / t], [(1 - cos t) / t, sin t / t]]).
    """
    x, y, psi = poses[:, 0], poses[:, 1], poses[:, 2]
    vx, vy, om = nu[:-1, 0], nu[:-1, 1], nu[:-1, 2]
    if integrator == "exact":
        a, b = _arc(om * dt)
        vx, vy = a * vx - b * vy, b * vx + a * vy
    c, s = np.cos(psi[:-1]), np.sin(psi[:-1])
    ex = x[:-1] + dt * (c * vx - s * vy) - x[1:]
    ey = y[:-1] + dt * (s * vx + c * vy) - y[1:]
    epsi = wrap(psi[:-1] + dt * om - psi[1:], 2 * math.pi)
    return np.asarray(np.max(np.abs(np.column_stack([ex, ey, epsi])), axis=1))


def exact_poses(nu: Array, dt: Array, start: Sequence[float] = (0.0, 0.0, 0.0)) -> Array:
    """World poses by the SE(2) exponential, each velocity held for its step (as
    :func:`euler_poses`)."""
    poses = np.empty((nu.shape[0], 3))
    pose = np.asarray(start, dtype=float)
    for i in range(nu.shape[0]):
        poses[i] = pose
        if i < dt.size:
            h = float(dt[i])
            vx, vy, om = (float(v) for v in nu[i])
            a_, b_ = _arc(np.asarray(om * h))
            a, b = float(a_), float(b_)
            c, s = math.cos(pose[2]), math.sin(pose[2])
            bx, by = a * vx - b * vy, b * vx + a * vy
            pose = pose + np.array([h * (c * bx - s * by), h * (s * bx + c * by), h * om])
    return poses


def _split_name(name: str, wheels: Sequence[str]) -> tuple[str, str | None]:
    """``"wheel_speed[fl]"`` -> ``("wheel_speed", "fl")`` when ``fl`` is a wheel."""
    m = re.fullmatch(r"(.*)\[([^\[\]]*)\]", name)
    if m and m.group(2) in wheels:
        return m.group(1), m.group(2)
    return name, None


def _wheels_text(name: str, wheels: Sequence[str]) -> str:
    return f"{quoted(name)} ({len(wheels)} wheels: {', '.join(quoted(w) for w in wheels)})"


def check_layout(model: Model, plan: PlanData) -> None:
    """Refuse a layout that is not the plan's: ``swmr check`` would audit the wrong wheels.

    A JSON plan's header names its robot and wheels (names and positions); a CSV plan's wheel
    columns name its wheels. A plan with neither (only ``k,t,vx,vy,omega`` and poses) matches
    any layout.

    Raises:
        PlanError: naming both robots and their wheels, and the way out (``--force``).
    """
    names = list(model.wheel_names)
    fix = "give the plan's layout, or pass --force to audit it anyway"
    robot = plan.header.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("wheels"), list):
        wheels = [w for w in robot["wheels"] if isinstance(w, dict)]
        theirs = [str(w.get("name")) for w in wheels]
        label = str(robot.get("name") or "?")
        if theirs != names:
            raise PlanError(
                f"plan is for {_wheels_text(label, theirs)}, layout is "
                f"{_wheels_text(model.name, names)}; {fix}",
                source=plan.path,
                field="header.robot",
            )
        d = np.asarray(model.positions, dtype=float)
        for n, w in enumerate(wheels):
            pos = w.get("position")
            try:
                given = np.asarray(pos, dtype=float).reshape(2)
            except (TypeError, ValueError):
                continue
            if not np.allclose(given, d[n], rtol=0, atol=1e-9):
                raise PlanError(
                    f"plan is for {quoted(label)} with wheel {names[n]} at ({given[0]:g}, "
                    f"{given[1]:g}) m, layout {quoted(model.name)} has it at ({d[n, 0]:g}, "
                    f"{d[n, 1]:g}) m; {fix}",
                    source=plan.path,
                    field="header.robot",
                )
        return
    # Wheels named by any wheel column, and those with the full swmr triple (angle, speed,
    # rate): another tool may give some columns of some wheels, a swmr plan gives all of each.
    present = [*plan.columns, *plan.text]
    named = [c[: -len(s)] for c in present for s in WHEEL_SUFFIXES if c.endswith(s)]
    theirs = list(dict.fromkeys(named))
    full = [w for w in theirs if all(f"{w}{s}" in present for s in WHEEL_SUFFIXES)]
    strangers = [w for w in theirs if w not in names]
    if strangers or (full and set(full) != set(names)):
        raise PlanError(
            f"plan's wheel columns name {len(theirs)} wheels ({', '.join(theirs)}), layout is "
            f"{_wheels_text(model.name, names)}; {fix}",
            source=plan.path,
            field="columns",
        )


# --------------------------------------------------------------------------------------------
# The audit
# --------------------------------------------------------------------------------------------


def audit(model: Model, plan: PlanData, tolerance: float = 0.0) -> Report:
    """Check a plan against its layout, from the plan's own columns.

    Checks (per wheel where they are per wheel):

    - ``alignment`` (a wheel with an angle and/or a speed column): the wheel's heading and
      signed speed reproduce z_n = (vx - omega*dy, vy + omega*dx) within
      ``ALIGN_ATOL + ALIGN_RTOL*|z_n|`` [m/s]. With only an angle column the velocity's
      component across the heading is checked; with only a speed column, ``|speed| = |z_n|``.
    - ``rate_column`` (a wheel with a rate column): rows 1.. equal
      (angle_k - angle_(k-1)) / (t_k - t_(k-1)) within ``RATE_RTOL*steer_rate`` [rad/s]; the
      angle is the angle column, else derived (:func:`derive_angles`); row 0 is not checked.
    - ``steering_rate``: |angle_k - angle_(k-1)| / (t_k - t_(k-1)) <= steer_rate*(1 + tolerance)
      for rows 1.. [rad/s], from the angle column, else from derived angles.
    - every constraint term of the layout, through its ``evaluate`` on all rows, row 0
      included: used <= limit*(1 + tolerance) (for limit 0, used <= tolerance). The terms see
      nu from the columns, u_k = nu_k - nu_(k-1) with u_0 = 0 (the velocity before the plan is
      unknown), the pose columns (else poses integrated from 0 by :func:`exact_poses` when
      the JSON header records plant exact, by :func:`euler_poses` otherwise) and
      tau = the mean step of the plan's t.
    - ``pose`` (x, y and psi columns): every pose follows from the previous row within
      ``POSE_ATOL`` [m, rad] (psi compared modulo 2*pi) by the integrator that reproduces the
      poses better, forward Euler or the SE(2) exponential (``Report.integrator`` and a note
      say which); a violation is reported at the ``k`` of the pose that does not follow.

    Args:
        model: The layout's model (``wheel_names``, ``positions``, ``steer_rate``, ``tau``,
            ``constraints`` are used).
        plan: The plan, from :func:`load_plan`.
        tolerance: Relative slack on limit checks (steering rate and constraint terms), >= 0.

    Returns:
        The report; ``report.ok`` is True when no check has a violation.

    Raises:
        ValueError: a negative or non-finite tolerance.
        PlanError: ``plan`` lacks a required column or its columns differ in length.
        PluginError: a constraint term's evaluation has the wrong shape.
    """
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"tolerance must be a finite number >= 0, got {tolerance!r}")
    cols = plan.columns
    src = plan.path
    missing = [c for c in REQUIRED if c not in cols]
    if missing:
        raise PlanError(f"missing required column(s) {', '.join(missing)}", source=src)
    T = int(cols["k"].size)
    bad_len = [name for name, v in cols.items() if v.shape != (T,)]
    if bad_len:
        raise PlanError(f"column(s) {', '.join(bad_len)} differ in length from k", source=src)

    k = cols["k"]
    t = cols["t"]
    dt = np.diff(t)
    # A plan on the layout's grid with large absolute times (e.g. epoch seconds) differs from
    # tau only by the rounding of its t column: use tau, not the rounding noise.
    grid = 8 * np.finfo(float).eps * float(np.max(np.abs(t), initial=0.0)) + 1e-12
    if dt.size and np.all(np.abs(dt - model.tau) <= grid):
        dt = np.full(dt.size, float(model.tau))
    vx, vy, om = cols["vx"], cols["vy"], cols["omega"]
    nu = np.column_stack([vx, vy, om])
    d = np.asarray(model.positions, dtype=float)
    names = list(model.wheel_names)
    zx = vx[:, None] - om[:, None] * d[None, :, 1]
    zy = vy[:, None] + om[:, None] * d[None, :, 0]
    znorm = np.hypot(zx, zy)
    derived = derive_angles(zx, zy)
    limit_rate = float(model.steer_rate)
    notes: list[str] = list(plan.notes)

    align: list[CheckResult] = []
    rate_col: list[CheckResult] = []
    steer: list[CheckResult] = []
    for n, name in enumerate(names):
        a_col = cols.get(f"{name}_angle")
        s_col = cols.get(f"{name}_speed")
        r_col = cols.get(f"{name}_rate")
        angle = derived[:, n] if a_col is None else a_col
        if a_col is None:
            notes.append(f"{name}: no {name}_angle column; steering checked on derived angles")
        if a_col is not None or s_col is not None:
            if a_col is not None and s_col is not None:
                miss = np.hypot(s_col * np.cos(a_col) - zx[:, n], s_col * np.sin(a_col) - zy[:, n])
            elif a_col is not None:
                miss = np.abs(np.cos(a_col) * zy[:, n] - np.sin(a_col) * zx[:, n])
            else:
                assert s_col is not None
                miss = np.abs(np.abs(s_col) - znorm[:, n])
            lim = ALIGN_ATOL + ALIGN_RTOL * znorm[:, n]
            align.append(
                _summarise(
                    "alignment", name, k, miss, lim, lim, "m/s", a_col is None or s_col is None
                )
            )
        rate = np.diff(angle) / dt
        if r_col is not None:
            miss = np.abs(r_col[1:] - rate)
            lim_r = RATE_RTOL * limit_rate
            rate_col.append(
                _summarise("rate_column", name, k[1:], miss, lim_r, lim_r, "rad/s", a_col is None)
            )
        steer.append(
            _summarise(
                "steering_rate",
                name,
                k[1:],
                # a 2*pi wrap of an angle column (another tool's convention) is no steering
                np.abs(wrap(np.diff(angle), 2 * math.pi)) / dt,
                limit_rate,
                limit_rate * (1.0 + tolerance),
                "rad/s",
                a_col is None,
            )
        )

    wheel_cols = {c[: -len(s)] for c in cols for s in WHEEL_SUFFIXES if c.endswith(s)}
    for stranger in sorted(wheel_cols - set(names)):
        notes.append(f"columns {stranger}_* name no wheel of the layout; ignored")

    has_pose = all(c in cols for c in POSE)
    if has_pose:
        poses = np.column_stack([cols["x"], cols["y"], cols["psi"]])
    else:
        if any(c in cols for c in POSE):
            notes.append("only some of x, y, psi are columns; pose not checked")
        # integrated with the plant the header records (swmr's JSON plans), else Euler
        plant = plan.header.get("plant")
        poses = exact_poses(nu, dt) if plant == "exact" else euler_poses(nu, dt)
    tau = float(np.mean(dt)) if dt.size else float(model.tau)
    if dt.size and float(np.ptp(dt)) > 1e-6 * tau:
        notes.append(f"steps of t vary ({dt.min():.6g} to {dt.max():.6g} s); terms see mean tau")
    if dt.size and abs(tau - model.tau) > 1e-6 * model.tau:
        notes.append(f"plan step {tau:.6g} s differs from the layout's tau {model.tau:.6g} s")

    u = np.vstack([np.zeros((1, 3)), np.diff(nu, axis=0)])
    traj = Trajectory(nu=nu, u=u, poses=poses, positions=d, tau=tau)
    terms: list[CheckResult] = []
    for index in range(len(model.constraints)):
        for ev in model.evaluate(index, traj):
            used = np.asarray(ev.used, dtype=float)
            if used.shape != (T,):
                raise PluginError(
                    f"{ev.name}: evaluate returned shape {used.shape} for {T} rows; "
                    "fix the constraint term",
                    source=src,
                )
            limit = float(ev.limit)
            bound = tolerance if limit == 0 else limit + tolerance * abs(limit)
            check, wheel = _split_name(ev.name, names)
            terms.append(_summarise(check, wheel, k, used, limit, bound, ev.unit))

    pose: list[CheckResult] = []
    integrator: str | None = None
    if has_pose and plan.pose_check:
        integrator, miss = _recognise(poses, nu, dt, notes, plan.header.get("plant"))
        pose.append(_summarise("pose", None, k[1:], miss, POSE_ATOL, POSE_ATOL, "m|rad"))

    return Report(
        plan=src,
        tolerance=float(tolerance),
        checks=[*align, *rate_col, *steer, *terms, *pose],
        notes=tuple(notes),
        integrator=integrator,
    )


def _recognise(
    poses: Array, nu: Array, dt: Array, notes: list[str], recorded: object
) -> tuple[str, Array]:
    """Which integrator the poses follow (the one that reproduces them better), and the
    per-row misses of the pose check under it; says so in ``notes``."""
    by = {name: step_misses(poses, nu, dt, name) for name in ("exact", "euler")}
    worst = {name: float(np.max(m, initial=0.0)) for name, m in by.items()}
    if max(worst.values()) <= POSE_ATOL:  # e.g. no row turns: the two agree
        chosen, said = "either", "poses follow forward Euler and the SE(2) exponential alike"
        miss = np.maximum(by["euler"], by["exact"])
    else:
        name = "exact" if worst["exact"] <= worst["euler"] else "euler"
        other = "euler" if name == "exact" else "exact"
        what = (
            "the SE(2) exponential (plant exact)"
            if name == "exact"
            else ("forward Euler (plant euler, eq. 19)")
        )
        chosen, miss = name, by[name]
        said = (
            f"poses follow {what}: worst step miss {worst[name]:.3g} against "
            f"{worst[other]:.3g} with {other}"
        )
    notes.append(said)
    if recorded in ("exact", "euler") and chosen not in (recorded, "either"):
        notes.append(f"the header records plant {recorded}, but the poses follow {chosen}")
    return chosen, miss
