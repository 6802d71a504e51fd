"""The audit's results: one CheckResult per check and wheel, and the Report that summarises them."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..terms import Array

#: Header of :meth:`CheckResult.compact_row`: the terminal table (check and wheel, rows over
#: the bound, worst value, bound, use, k of the worst row; ``*``: on derived angles).
COMPACT_COLUMNS: tuple[str, ...] = ("check", "bad", "worst", "bound", "use", "at k")

#: Header of :meth:`Report.rows`.
#: Checks of the plan's columns against each other (not of a limit): an absolute error.
CONSISTENCY: frozenset[str] = frozenset({"alignment", "rate_column", "pose"})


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
            if not full and self.worst is not None and self.limit is not None:
                w, lim = apart(self.worst, self.limit)  # a violation never reads as equal
                worst, bound = f"{w}{unit}", f"{lim}{unit}"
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

    def compact_row(self) -> tuple[str, ...]:
        """Cells under :data:`COMPACT_COLUMNS`: the terminal table, which fits 80 columns
        (the kind of bound is the check's: a tolerance for the consistency checks, a limit
        for the others; every column is in :meth:`row`'s plain table)."""
        unit = f" {self.unit}" if self.unit else ""
        name = f"{self.check} {self.wheel}" if self.wheel else self.check
        if self.derived:
            name += " *"
        if self.worst is None or self.limit is None:
            worst = bound = "-"
        else:
            w, lim = apart(self.worst, self.limit)
            worst, bound = f"{w}{unit}", f"{lim}{unit}"
        if self.kind == "margin" and self.margin is not None:
            use = f"margin {_number_text(self.margin, False)}"
        elif self.kind == "consistency" or self.worst_percent is None:
            use = "-"
        else:
            use = _percent_text(self.worst_percent, False)
        k = "-" if self.worst_k is None else str(self.worst_k)
        return (name, str(self.violations), worst, bound, use, k)

    def describe(self) -> str:
        """One phrase for the summary line, e.g. ``steering_rate worst 23.1 rad/s (limit 15.7)
        at wheel fl, k = 35``."""
        unit = f" {self.unit}" if self.unit else ""
        where = f"wheel {self.wheel}, " if self.wheel else ""
        if self.worst is None or self.limit is None:
            k = self.first_violation
            return f"{self.check} not finite at {where}k = {k}"
        w, lim = apart(self.worst, self.limit)
        if self.kind == "consistency":
            what = f"error {w}{unit} (tolerance {lim})"
        elif self.kind == "margin":
            m = self.margin
            assert m is not None
            what = f"margin {_number_text(m, False)}{unit}"
        else:
            what = f"worst {w}{unit} (limit {lim})"
        return f"{self.check} {what} at {where}k = {self.worst_k}"


def apart(a: float, b: float, digits: int = 6) -> tuple[str, str]:
    """Two numbers with enough significant digits (at least ``digits``) that they read
    differently when they differ (at 6 digits a steering rate of 15.7079633 rad/s against a
    limit of 15.7079632 reads ``15.708 (limit 15.708)``, hiding the violation); their shortest
    round-trip forms as the last resort."""
    for n in range(digits, 18):
        x, y = f"{a:.{n}g}", f"{b:.{n}g}"
        if x != y or a == b:
            return x, y
    return repr(float(a)), repr(float(b))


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
