"""The figures of a finished plan: tracking error in metres, worst use of every limit, timing."""

from __future__ import annotations

import math
from array import array
from collections import Counter
from typing import Any

import numpy as np

from ..closed_loop import Rows, Simulation
from ..costs.tracking import Tracking
from ..model.build import Model
from ..status import First, Status
from ..terms import Array
from .binding import BINDING_USE, BindingTable, LimitUse, Origin, _fraction, _most_used, _uses


class _Error:
    """Max (first row of it), sum of squares and last value of a per-row error."""

    def __init__(self, unit: str):
        self.unit = unit
        self.max = -math.inf
        self.max_k = 0
        self.max_t = 0.0
        self.squares = 0.0
        self.final = 0.0
        self.count = 0

    def add(self, e: Array, rows: Rows) -> int | None:
        """Take a block's values; the row of a new maximum, if the block holds one."""
        self.squares += float(np.sum(e * e))
        self.count += e.size
        self.final = float(e[-1])
        i = int(np.argmax(e))
        if not e[i] > self.max:
            return None
        self.max, self.max_k, self.max_t = float(e[i]), rows.k0 + i, float(rows.t[i])
        return self.max_k

    def result(self) -> dict[str, Any]:
        return {
            "max": self.max,
            "rms": math.sqrt(self.squares / self.count),
            "final": self.final,
            "max_k": self.max_k,
            "max_t": self.max_t,
            "unit": self.unit,
        }


class PlanFigures:
    """The summary of a plan, accumulated block by block as the closed loop produces rows.

    Memory does not grow with the plan except for the solve times (8 bytes per step, kept
    for exact percentiles): terms are evaluated on each block, and only running maxima, sums
    and counts are kept. :func:`plan_summary` is this over a whole :class:`Simulation`.

    Args:
        model: The plan's model.
    """

    def __init__(self, model: Model):
        self.model = model
        self._q_r: tuple[Array, Array] | None = None
        for cost in model.costs:
            if isinstance(cost, Tracking):
                self._q_r = (np.array(cost.options.q), np.array(cost.options.r))
                break
        self.rows = 0
        self._metric_e = 0.0
        self._metric_u = 0.0
        self._position = _Error("m")
        self._heading = _Error("rad")
        self._worst: dict[str, LimitUse] = {}  # per evaluation (full name)
        self._solve_ms = array("d")
        self._iterations = 0
        self._over = 0  # steps over the time budget
        self._unsolved = 0  # periods the budget kept from a solve (Status.unsolved)
        self._first: Counter[str] = Counter()
        self._outcome: Counter[str] = Counter()
        # the last K rows' uses, for the limit binding before the worst position error
        self._tail: tuple[int, dict[str, tuple[Array, float, str]]] | None = None
        self._binding: LimitUse | None = None
        self._table = BindingTable(model)
        self._origins: dict[str, Origin] = {}
        # per limit group: rows over the limit, the first such k (rows of row 0 included)
        self._broken: dict[str, list[int]] = {}

    def add(self, rows: Rows) -> None:
        """Take the next block of rows (blocks in order, starting with row 0)."""
        if rows.n == 0:
            return
        m = self.model
        assert rows.k0 == self.rows, "blocks must come in order"
        self.rows += rows.n
        d = rows.poses - rows.reference
        if self._q_r is not None:
            q, r = self._q_r
            planned = slice(1 if rows.k0 == 0 else 0, None)  # metric (21) sums k = 1..T
            e, u = d[planned], rows.increments()[planned]
            self._metric_e += float(np.sum(e * e * q))
            self._metric_u += float(np.sum(u * u * r))
        uses = _uses(m, rows, self._origins)
        self._table.add(rows, uses, self._origins)
        for name, (used, limit, unit) in uses.items():
            i = int(np.argmax(used))
            group = name.split("[")[0]
            old = self._worst.get(name)
            if old is None or used[i] > old.worst:
                self._worst[name] = LimitUse(group, float(used[i]), limit, unit, name, rows.k0 + i)
            over = np.flatnonzero(used > limit)  # an executed row over a limit: a violation
            if over.size:
                seen = self._broken.setdefault(group, [0, rows.k0 + int(over[0])])
                seen[0] += int(over.size)
        k0, recent = self._with_tail(rows, uses)
        k = self._position.add(np.hypot(d[:, 0], d[:, 1]), rows)
        if k is not None:
            self._binding = _most_used(recent, max(0, k - m.K), k + 1, k0)
        self._heading.add(np.abs(np.mod(d[:, 2] + math.pi, 2 * math.pi) - math.pi), rows)
        start = 1 if rows.k0 == 0 else 0
        self._solve_ms.extend(rows.solve_ms[start:].tolist())
        self._iterations += int(np.sum(rows.iterations[start:]))
        self._over += int(np.count_nonzero(rows.over_budget[start:]))
        for s in rows.status[start:]:
            p = s.split(":")
            self._first[p[0]] += 1
            self._outcome[p[1] if len(p) > 1 else p[0]] += 1
            self._unsolved += _unsolved(s)
        keep = min(self.rows - k0, m.K)
        end = self.rows - k0
        self._tail = (
            self.rows - keep,
            {name: (used[end - keep :], lim, unit) for name, (used, lim, unit) in recent.items()},
        )

    def _with_tail(
        self, rows: Rows, uses: dict[str, tuple[Array, float, str]]
    ) -> tuple[int, dict[str, tuple[Array, float, str]]]:
        """This block's uses preceded by the last K rows before it: (first row, uses)."""
        if self._tail is None:
            return rows.k0, uses
        k0, tail = self._tail
        gap = np.full(rows.k0 - k0, -math.inf)  # an evaluation the tail does not have
        joined = {
            name: (np.concatenate([tail[name][0] if name in tail else gap, used]), lim, unit)
            for name, (used, lim, unit) in uses.items()
        }
        return k0, joined

    def binding(self) -> LimitUse:
        """The limit most used over the K steps up to the worst position error (as
        :func:`binding_at` there)."""
        assert self._binding is not None, "no rows yet"
        return self._binding

    def result(self) -> dict[str, Any]:
        """The figures as numbers (see :func:`plan_summary` for the keys)."""
        steps = self.rows - 1
        limits: dict[str, LimitUse] = {}
        for cand in self._worst.values():
            old = limits.get(cand.name)
            if old is None or _fraction(cand.worst, cand.limit) > _fraction(old.worst, old.limit):
                limits[cand.name] = cand
        ms = np.frombuffer(self._solve_ms, dtype=float) if steps else np.zeros(0)
        timing = (
            {
                "median": float(np.median(ms)),
                "p90": float(np.percentile(ms, 90)),
                "max": float(np.max(ms)),
            }
            if ms.size
            else None
        )
        metric = None if self._q_r is None else self._metric_e + self._metric_u
        return {
            "steps": steps,
            "metric_21": metric,
            "position_error": self._position.result(),
            "heading_error": self._heading.result(),
            "limits": {name: use.to_dict() for name, use in limits.items()},
            "solve_ms": timing,
            "time_budget": {
                "budget_ms": self.model.time_budget_ms,
                "over_budget": self._over,
                "unsolved": self._unsolved,
            },
            "iterations_mean": self._iterations / steps if steps else None,
            "status": {
                "first": dict(sorted(self._first.items())),
                "outcome": dict(sorted(self._outcome.items())),
            },
            "binding": self._table.result(),
            "violations": {
                name: {"rows": count, "first_k": first, **limits[name].to_dict()}
                for name, (count, first) in sorted(self._broken.items())
            },
        }


def _unsolved(text: str) -> bool:
    """The status says the time budget kept its period from a solve (a status that is not
    the planner's grammar, e.g. a baseline's own, says nothing of the budget)."""
    try:
        return Status.parse(text).unsolved
    except ValueError:
        return False


def violation_lines(summary: dict[str, Any]) -> list[str]:
    """One phrase per broken limit of a plan's summary: ``wheel_speed in 158 rows (first k =
    31; worst 15 m/s against 5 m/s, at wheel_speed[fl], k = 40)``; empty when none is."""
    out = []
    for name, v in summary.get("violations", {}).items():
        out.append(
            f"{name} in {v['rows']} row(s) (first k = {v['first_k']}; worst "
            f"{v['worst']:.6g} {v['unit']} against {v['limit']:.6g} {v['unit']}, at "
            f"{v['at']}, k = {v['k']})".replace("  ", " ")
        )
    return out


def plan_summary(model: Model, sim: Simulation) -> dict[str, Any]:
    """The figures of a plan as numbers (the ``summary`` of a JSON plan's header).

    Keys: ``steps``; ``metric_21`` (None without a tracking cost); ``position_error`` and
    ``heading_error``, each ``{"max", "rms", "final", "max_k", "max_t", "unit"}`` over rows
    0..T [m] / [rad] (heading error wrapped into [-pi, pi)); ``limits``: per limit group the
    worst row (see :class:`LimitUse`); ``solve_ms``: ``{"median", "p90", "max"}`` over the
    planned steps (None for a plan with no step); ``time_budget``: ``{"budget_ms",
    "over_budget", "unsolved"}``, the layout's budget (None without one), the steps that took
    longer, the periods it kept from a solve (:attr:`Status.unsolved`); ``iterations_mean``;
    ``status``: counts of
    rows 1..T by the status's first part (``status.split(":")[0]``) and by its outcome (the
    second part, or the first when there is only one); ``binding``: which limits bind at the
    executed commands, per term and evaluation (see :meth:`BindingTable.result`). See
    :class:`PlanFigures` for the same over a stream of rows.
    """
    figures = PlanFigures(model)
    figures.add(sim.rows())
    return figures.result()


def percent(fraction: float) -> str:
    """A use of a limit in %, rounded down (99.99999 % never shows as 100.0000 %)."""
    return f"{math.floor(100 * fraction * 1e4) / 1e4:.4f} %"


def summary_rows(summary: dict[str, Any]) -> list[tuple[str, str]]:
    """The summary as (figure, value) rows for the table ``swmr plan`` prints."""
    rows = [("steps", str(summary["steps"]))]
    if summary["metric_21"] is not None:
        rows.append(("metric (21)", f"{summary['metric_21']:.4f}"))
    p, h = summary["position_error"], summary["heading_error"]
    rows.append(
        (
            "position error max / RMS / final",
            f"{p['max']:.4f} / {p['rms']:.4f} / {p['final']:.4f} m",
        )
    )
    rows.append(("heading error max / RMS", f"{h['max']:.4f} / {h['rms']:.4f} rad"))
    broken = summary.get("violations", {})
    for name, use in summary["limits"].items():
        if use["use"] is not None:
            text = f"{percent(use['use'])} of limit"
        else:
            text = f"margin {use['margin']:.6g} {use['unit']}".rstrip()
        if name in broken:
            text = f"BROKEN in {broken[name]['rows']} row(s): {text}"
        rows.append((f"worst {name}", text))
    ms = summary["solve_ms"]
    if ms is not None:
        rows.append(
            (
                "solve ms median / p90 / max",
                f"{ms['median']:.3f} / {ms['p90']:.3f} / {ms['max']:.3f}",
            )
        )
    budget = summary["time_budget"]
    if budget["budget_ms"] is not None:
        rows.append(
            (
                f"time budget {budget['budget_ms']:g} ms",
                f"over it in {budget['over_budget']} of {summary['steps']} steps; "
                f"no solve in {budget['unsolved']}",
            )
        )
    if summary["iterations_mean"] is not None:
        rows.append(("iterations mean", f"{summary['iterations_mean']:.2f}"))
    first = summary["status"]["first"]
    outcome = summary["status"]["outcome"]
    rows.append(("status (first iterate)", ", ".join(f"{k} {v}" for k, v in first.items())))
    rows.append(("status (outcome)", ", ".join(f"{k} {v}" for k, v in outcome.items())))
    return rows


class Stops:
    """The periods of a plan by what their statuses say: how many had no feasible command (and
    the first), how many failed, and which limits made them infeasible."""

    def __init__(self) -> None:
        self.count = 0
        self.first: int | None = None
        self.periods = 0  # planned periods (row 0 is the start)
        self.failed = 0  # periods in which the solver failed or nothing was feasible
        self.unsolved = 0  # periods the time budget kept from a solve
        self.limits: dict[str, int] = {}  # per limit named by an infeasible status, periods

    def add(self, rows: Rows) -> None:
        for k, s in zip(rows.k.tolist(), rows.status, strict=True):
            parsed = Status.parse(s)
            if parsed.first is First.START:
                continue
            self.periods += 1
            self.failed += parsed.failed
            self.unsolved += parsed.unsolved
            if not parsed.feasible_command:
                self.count += 1
                self.first = k if self.first is None else self.first
                for name in parsed.limits:
                    self.limits[name] = self.limits.get(name, 0) + 1

    def named(self) -> str:
        """The limits that made periods infeasible, with their counts, most first."""
        ranked = sorted(self.limits.items(), key=lambda kv: (-kv[1], kv[0]))
        return ", ".join(f"{name} in {n}" for name, n in ranked)

    @property
    def mostly_failed(self) -> bool:
        """More than half the periods failed: the plan says little about the planner."""
        return 2 * self.failed > self.periods

    @property
    def mostly_unsolved(self) -> bool:
        """More than half the periods had no solve within the time budget."""
        return 2 * self.unsolved > self.periods


def tracking_warning(figures: dict[str, Any], bind: LimitUse, max_error: float) -> str | None:
    """The --max-error warning of ``swmr plan`` (None when the robot stayed close enough).

    Args:
        figures: The plan's summary.
        bind: The limit most used before the worst position error (``PlanFigures.binding``).
        max_error: --max-error [m].
    """
    pos = figures["position_error"]
    if not pos["max"] > max_error:
        return None
    k = int(pos["max_k"])
    use = bind.use
    if bind.margin < 0.0:  # over its limit: a violation, never "binding"
        amount = f"{percent(use)} of its limit" if use is not None else f"by {-bind.margin:.6g}"
        why = f"{bind.where} was BROKEN there ({amount} at k = {bind.k})"
    elif use is not None and use < BINDING_USE:
        why = f"no limit was binding there (most used: {bind.where} at {percent(use)})"
    elif use is not None:
        why = f"{bind.where} was binding there ({percent(use)} of its limit at k = {bind.k})"
    else:
        why = f"{bind.where} was binding there (margin {bind.margin:.6g} at k = {bind.k})"
    return (
        f"the robot was up to {pos['max']:.3f} m off the reference (more than --max-error "
        f"{max_error:g} m) at t = {pos['max_t']:.3f} s (k = {k}); {why}; ends "
        f"{pos['final']:.3f} m off. Slow the reference or raise the limit"
    )
