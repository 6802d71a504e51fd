"""``--target "max_position_error <= 0.02"``: which rows meet it, and for each combination of
the other parameters the least value of one parameter that meets it on every reference; with
``--refine`` that value is found by bisection along the parameter's sorted values (assumed
monotone: every value above the least meets the target too), planning 1 + ceil(log2 n) of
its n values per combination instead of all of them.
"""

from __future__ import annotations

import itertools
import math
import operator
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError
from ..sweepformat import NUMERIC
from .points import Point, count, point_at, points, tasks_of
from .spec import Parameter, Sweep
from .task import Task

_OPS: dict[str, Callable[[float, float], bool]] = {
    "<=": operator.le,
    "<": operator.lt,
    ">=": operator.ge,
    ">": operator.gt,
}
_TARGET = re.compile(r"\s*([a-z_0-9]+)\s*(<=|>=|<|>)\s*([-+0-9.eE]+)\s*")


@dataclass(frozen=True)
class Target:
    """A condition on a result column of a row, e.g. ``max_position_error <= 0.02``.

    Attributes:
        metric: The column (one of :data:`swmr_cli.sweepformat.NUMERIC`).
        op: ``<=``, ``<``, ``>=`` or ``>``.
        value: The bound, in the column's unit.
    """

    metric: str
    op: str
    value: float

    @property
    def text(self) -> str:
        """As written in the results: ``max_position_error <= 0.02``."""
        return f"{self.metric} {self.op} {self.value:g}"

    def meets(self, row: dict[str, Any]) -> bool:
        """The row was planned, broke no limit, and its metric meets the bound."""
        value = row.get(self.metric)
        if row.get("status") != "ok" or row.get("violating_steps") != 0 or value is None:
            return False
        return bool(_OPS[self.op](float(value), self.value))


def parse_target(text: str) -> Target:
    """``METRIC OP NUMBER``.

    Raises:
        ConfigError: naming ``--target`` and the columns it may name.
    """
    m = _TARGET.fullmatch(text)
    try:
        value = float(m.group(3)) if m else math.nan
    except ValueError:
        value = math.nan
    if m is None or not math.isfinite(value):
        raise ConfigError(
            f'{text!r} is not METRIC OP NUMBER, e.g. "max_position_error <= 0.02"',
            field="--target",
        )
    if m.group(1) not in NUMERIC:
        raise ConfigError(
            f"{m.group(1)!r} is not a result column; use one of {', '.join(NUMERIC)}",
            field="--target",
        )
    return Target(m.group(1), m.group(2), value)


def find_parameter(name: str, parameters: tuple[Parameter, ...], option: str) -> Parameter:
    """The parameter a command line names: its path as the sweep file writes it, or the
    path's last field where only one parameter ends so (``steer_rate``).

    Raises:
        ConfigError: no such parameter, or more than one ends so.
    """
    exact = [p for p in parameters if p.name == name]
    if exact:
        return exact[0]
    tail = [
        p
        for p in parameters
        if re.split(r"[.\[]", p.name)[-1] == name or p.name.endswith("." + name)
    ]
    if len(tail) == 1:
        return tail[0]
    names = ", ".join(p.name for p in parameters)
    if tail:
        raise ConfigError(f"{name!r} could be {names}; give the whole path", field=option)
    raise ConfigError(f"{name!r} is not a swept parameter; the sweep varies {names}", field=option)


@dataclass(frozen=True)
class Answer:
    """The least value of the parameter that meets the target, for one combination.

    Attributes:
        combination: The other parameters' values.
        least: The least value meeting the target on every reference, or None.
        planned: How many of the parameter's values were planned for this combination.
        above: The least value above ``least`` that fails again (the parameter is not
            monotone there), or None.
    """

    combination: dict[str, float | int]
    least: float | int | None
    planned: int
    above: float | int | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return {
            "combination": self.combination,
            "least": self.least,
            "planned": self.planned,
            "fails_above": self.above,
        }


def answers(
    rows: list[dict[str, Any]], sweep: Sweep, along: Parameter, target: Target
) -> list[Answer]:
    """For each combination of the other parameters among ``rows``, the least value of
    ``along`` at which every reference's row meets ``target`` (a value some reference has no
    row for does not meet it)."""
    others = [p.name for p in sweep.parameters if p is not along]
    refs = {r.name for r in sweep.references}
    groups: dict[tuple[Any, ...], dict[Any, list[dict[str, Any]]]] = {}
    for row in sorted(rows, key=lambda r: int(r["point"])):
        combo = tuple(row.get(n) for n in others)
        groups.setdefault(combo, {}).setdefault(row.get(along.name), []).append(row)
    out = []
    for combo, by_value in groups.items():
        met = {
            v: {r["reference"] for r in rs if target.meets(r)} >= refs for v, rs in by_value.items()
        }
        ordered = sorted(met)
        least = next((v for v in ordered if met[v]), None)
        above = None
        if least is not None:
            above = next((v for v in ordered if v > least and not met[v]), None)
        out.append(Answer(dict(zip(others, combo, strict=True)), least, len(met), above))
    return out


class GridSearch:
    """Every point of the sweep, handed out in index order."""

    def __init__(self, sweep: Sweep):
        self._points = points(sweep)
        self._sweep = sweep
        self._queue: list[Task] = []
        self.expected = count(sweep) * len(sweep.references)

    def ready(self, limit: int) -> list[Task]:
        """Up to ``limit`` more tasks (fewer at the end)."""
        while len(self._queue) < limit:
            point = next(self._points, None)
            if point is None:
                break
            self._queue.extend(tasks_of(self._sweep, point))
        out, self._queue = self._queue[:limit], self._queue[limit:]
        return out

    def take(self, row: dict[str, Any]) -> None:
        """A finished row (the grid plans every point whatever it holds)."""


class _Bisection:
    """The bisection of one combination: indices into the parameter's ascending values."""

    def __init__(self, n: int):
        self.lo, self.hi = 0, n - 1
        self.top_checked = False
        self.done = False
        self.probe: int | None = None
        self.rows: dict[str, dict[str, Any]] = {}

    def next_probe(self) -> int:
        return self.hi if not self.top_checked else (self.lo + self.hi) // 2

    def settle(self, passed: bool) -> None:
        assert self.probe is not None
        if not self.top_checked:
            self.top_checked = True
            self.done = not passed or self.lo == self.hi  # nothing meets it, or one value
        elif passed:
            self.hi = self.probe
        else:
            self.lo = self.probe + 1
        self.done = self.done or self.lo >= self.hi
        self.probe = None
        self.rows = {}


class RefineSearch:
    """Bisection along ``along`` for every combination of the other parameters (grid mode):
    the largest value first (nothing meets the target if it fails there), then halving the
    interval between the least value known to meet it and the largest known not to."""

    def __init__(self, sweep: Sweep, along: Parameter, target: Target):
        if sweep.mode != "grid":
            raise ConfigError("--refine bisects a grid; use mode = grid", field="--refine")
        self._sweep, self._target = sweep, target
        self._j = sweep.parameters.index(along)
        self._order = sorted(range(len(along.values)), key=lambda i: along.values[i])
        shapes = [range(len(p.values)) for p in sweep.parameters if p is not along]
        self._combos = [list(c) for c in itertools.product(*shapes)]
        self._states = [_Bisection(len(along.values)) for _ in self._combos]
        self._owner: dict[str, int] = {}
        steps = 1 + math.ceil(math.log2(len(along.values)))
        self.expected = len(self._combos) * len(sweep.references) * steps

    def _point(self, c: int, index: int) -> Point:
        choice = list(self._combos[c])
        choice.insert(self._j, self._order[index])
        return point_at(self._sweep, tuple(choice))

    def ready(self, limit: int) -> list[Task]:
        """The next probe of every combination not probing (``limit`` is not needed: there
        are at most as many probes as combinations at a time)."""
        out: list[Task] = []
        for c, state in enumerate(self._states):
            if state.done or state.probe is not None:
                continue
            state.probe = state.next_probe()
            for task in tasks_of(self._sweep, self._point(c, state.probe)):
                self._owner[task.key] = c
                out.append(task)
        return out

    def take(self, row: dict[str, Any]) -> None:
        """A finished row: once every reference of a probe is in, the probe is decided."""
        c = self._owner.get(str(row["key"]))
        if c is None:
            return
        state = self._states[c]
        state.rows[str(row["reference"])] = row
        if len(state.rows) == len(self._sweep.references):
            state.settle(all(self._target.meets(r) for r in state.rows.values()))
