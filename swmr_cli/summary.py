"""The figures of a finished plan: tracking error in metres, worst use of every limit, timing."""

from __future__ import annotations

import math
from array import array
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from .costs.tracking import Tracking
from .model import Model
from .simulate import Rows, Simulation
from .terms import Array, Trajectory

#: Default of ``swmr plan --max-error``: the worst position error that passes silently [m].
DEFAULT_MAX_ERROR = 0.25
#: A limit counts as binding at a step when its use is at least this fraction of it.
BINDING_USE = 0.99


@dataclass(frozen=True)
class LimitUse:
    """One limit over the whole plan (a group such as ``wheel_speed`` over every wheel).

    Attributes:
        name: The limit, e.g. ``steering_rate``, ``wheel_speed``, ``velocity_direction``.
        worst: The largest checked value over every row (and wheel), in ``unit``.
        limit: Its bound, in ``unit``.
        unit: Unit of ``worst`` and ``limit``.
        where: The evaluation's full name at the worst row, e.g. ``wheel_speed[fl]``.
        k: The step of the worst row.
    """

    name: str
    worst: float
    limit: float
    unit: str
    where: str
    k: int

    @property
    def use(self) -> float | None:
        """worst / limit (1.0 = on the limit); None for a bound that is not positive."""
        return self.worst / self.limit if self.limit > 0 else None

    @property
    def margin(self) -> float:
        """limit - worst (negative when broken), in ``unit``."""
        return self.limit - self.worst

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return {
            "worst": self.worst,
            "limit": self.limit,
            "use": self.use,
            "margin": self.margin,
            "unit": self.unit,
            "at": self.where,
            "k": self.k,
        }


def _uses(
    model: Model, rows: Rows, meta: dict[str, Origin] | None = None
) -> dict[str, tuple[Array, float, str]]:
    """Per evaluation (full name): the value per row of a block, its bound and its unit.

    Steering rate rows are per wheel (``steering_rate[<wheel>]``, row 0 is 0); constraint terms
    see the executed plan with u_0 = 0, as ``swmr check`` does. Terms evaluate row by row (the
    contract of :meth:`ConstraintTerm.evaluate`, with u given), so a block gives the same
    values as the whole plan.

    Args:
        meta: If given, receives per evaluation where it comes from (see :class:`Origin`).
    """
    out: dict[str, tuple[Array, float, str]] = {}
    for n, name in enumerate(model.wheel_names):
        out[f"steering_rate[{name}]"] = (np.abs(rows.rates[:, n]), model.steer_rate, "rad/s")
        if meta is not None:
            meta[f"steering_rate[{name}]"] = Origin(STEERING, None, name, name)
    traj = Trajectory(rows.nu, rows.increments(), rows.poses, model.positions, model.tau)
    for index in range(len(model.constraints)):
        for ev in model.evaluate(index, traj):
            out[ev.name] = (np.asarray(ev.used, dtype=float), float(ev.limit), ev.unit)
            if meta is not None and ev.name not in meta:
                meta[ev.name] = _origin(meta, index, ev.name, ev.wheel)
    return out


#: The core's steering-rate limit, as the explanation of binding limits names it.
STEERING = "steering_rate"
#: A row of a limit whose bound is not positive (a half-plane such as ``velocity_direction``,
#: where a relative tolerance means nothing) is active when its margin is at most this, in the
#: evaluation's unit.
ACTIVE_MARGIN = 1e-3


@dataclass(frozen=True)
class Origin:
    """Where an evaluation comes from, for the table of binding limits.

    Attributes:
        term: The limit's name: ``steering_rate`` or the constraint term's (its evaluations'
            names up to ``[`` or ``.``; with an index appended when two terms share it).
        constraint: Index of the term in the layout's ``[[constraints]]``; None for the
            steering rate (the core's limit).
        wheel: The wheel the evaluation is about (:attr:`Evaluation.wheel`), or None.
        label: The wheel, else what the evaluation's name adds to the term's (e.g. ``0`` of
            ``keepout[0]``, ``linear`` of ``chassis_velocity.linear``), or None.
    """

    term: str
    constraint: int | None
    wheel: str | None
    label: str | None


def _origin(meta: dict[str, Origin], index: int, name: str, wheel: str | None) -> Origin:
    base = name.split("[")[0].split(".")[0]
    mine = [o.term for o in meta.values() if o.constraint == index]
    term = mine[0] if mine else base
    if not mine and any(o.term == base for o in meta.values()):
        term = f"{base}#{index}"  # two terms of one name: tell them apart
    rest = (name[len(base) :] if name.startswith(base) else name).strip("[].") or None
    return Origin(term, index, wheel, wheel if wheel is not None else rest)


def active_rows(used: Array, limit: float) -> np.ndarray:
    """Rows in which a limit binds at the executed command: a use of at least
    :data:`BINDING_USE` of a positive bound, or a margin of at most :data:`ACTIVE_MARGIN` for a
    bound that is not positive (``-inf``, nothing to check, is never active)."""
    if limit > 0:
        return np.asarray(used >= BINDING_USE * limit)
    return np.asarray(used >= limit - ACTIVE_MARGIN)


class _Runs:
    """Active rows of one limit: how many, and their time ranges (runs of active rows, gaps of
    at most ``bridge`` inactive rows bridged)."""

    def __init__(self, bridge: int):
        self.bridge = bridge
        self.count = 0
        self.ranges: list[list[float]] = []  # [first k, last k, t first, t last, active rows]

    def add(self, ks: np.ndarray, ts: Array) -> None:
        if ks.size == 0:
            return
        self.count += int(ks.size)
        breaks = np.flatnonzero(np.diff(ks) > self.bridge + 1) + 1
        for part_k, part_t in zip(np.split(ks, breaks), np.split(ts, breaks), strict=True):
            last = self.ranges[-1] if self.ranges else None
            if last is not None and part_k[0] - last[1] <= self.bridge + 1:
                last[1], last[3] = int(part_k[-1]), float(part_t[-1])
                last[4] += part_k.size
            else:
                k0, k1 = int(part_k[0]), int(part_k[-1])
                self.ranges.append([k0, k1, float(part_t[0]), float(part_t[-1]), part_k.size])

    def result(self, periods: int) -> dict[str, Any]:
        mostly = max(self.ranges, key=lambda r: r[4]) if self.ranges else None
        return {
            "active": self.count,
            "share": self.count / periods if periods else 0.0,
            "ranges": [
                {"from": r[2], "to": r[3], "k": [int(r[0]), int(r[1])], "active": int(r[4])}
                for r in self.ranges
            ],
            "mostly": None if mostly is None else [mostly[2], mostly[3]],
        }


class BindingTable:
    """Which limits bind at the executed commands, accumulated block by block.

    A limit binds in a period k = 1..T when the exact check of the executed row k (the plan
    file's row, as ``swmr check`` evaluates it) is within :data:`BINDING_USE` of its bound (see
    :func:`active_rows`). Per term (the steering rate and every constraint term) and per
    evaluation (per wheel for wheel terms): the share of periods in which it is active and its
    time ranges (gaps shorter than the horizon bridged).

    Args:
        model: The plan's model.
    """

    def __init__(self, model: Model):
        self.model = model
        self.periods = 0
        self._evals: dict[str, _Runs] = {}
        self._terms: dict[str, _Runs] = {}
        self._meta: dict[str, Origin] = {}
        self._limits: dict[str, tuple[float, str]] = {}

    def add(
        self, rows: Rows, uses: dict[str, tuple[Array, float, str]], meta: dict[str, Origin]
    ) -> None:
        """Take a block's evaluations (from ``_uses`` with ``meta``)."""
        start = 1 if rows.k0 == 0 else 0  # row 0 is the start, not a period
        ks, ts = rows.k[start:], rows.t[start:]
        self.periods += int(ks.size)
        bridge = self.model.K - 1
        any_active: dict[str, np.ndarray] = {}
        for name, (used, limit, unit) in uses.items():
            origin = meta[name]
            self._meta.setdefault(name, origin)
            self._limits[name] = (limit, unit)
            act = active_rows(used[start:], limit)
            self._evals.setdefault(name, _Runs(bridge)).add(ks[act], ts[act])
            seen = any_active.get(origin.term)
            any_active[origin.term] = act if seen is None else seen | act
        for term, act in any_active.items():
            self._terms.setdefault(term, _Runs(bridge)).add(ks[act], ts[act])

    def result(self) -> dict[str, Any]:
        """The table: ``periods`` and ``terms``, a list (most binding first) of ``{"term",
        "constraint", "active", "share", "ranges", "mostly", "limits", "relaxed"}``, where
        ``limits`` lists the term's evaluations (``name``, ``wheel``, ``label``, ``limit``,
        ``unit`` and the same figures), ``ranges`` are ``{"from", "to" [s], "k": [first,
        last], "active"}`` and ``mostly`` is the range with the most active periods;
        ``relaxed`` is None (``swmr plan --explain`` fills it)."""
        terms: dict[str, dict[str, Any]] = {}
        for name, runs in self._evals.items():
            o = self._meta[name]
            limit, unit = self._limits[name]
            entry = {"name": name, "wheel": o.wheel, "label": o.label, "limit": limit}
            entry |= {"unit": unit} | runs.result(self.periods)
            term = terms.setdefault(
                o.term,
                {"term": o.term, "constraint": o.constraint}
                | self._terms[o.term].result(self.periods)
                | {"limits": [], "relaxed": None},
            )
            term["limits"].append(entry)
        for term in terms.values():
            term["limits"].sort(key=lambda e: -e["active"])  # stable: layout order on ties
        order = sorted(
            terms.values(), key=lambda t: (-t["limits"][0]["active"], -t["active"], t["term"])
        )
        return {"periods": self.periods, "terms": order}


def _fraction(value: float, limit: float) -> float:
    """Use of a bound: value / limit, or the value itself for a bound that is not positive."""
    return value / limit if limit > 0 else value


def _most_used(uses: dict[str, tuple[Array, float, str]], lo: int, hi: int, k0: int) -> LimitUse:
    """The evaluation with the highest use over rows lo..hi-1 of arrays that start at row k0."""
    best: LimitUse | None = None
    best_use = -math.inf
    for name, (used, limit, unit) in uses.items():
        part = used[lo - k0 : hi - k0]
        i = int(np.argmax(part))
        use = _fraction(float(part[i]), limit)
        if use > best_use:
            best_use = use
            best = LimitUse(name.split("[")[0], float(part[i]), limit, unit, name, lo + i)
    assert best is not None  # steering_rate is always there
    return best


def binding_at(model: Model, sim: Simulation, k: int, window: int | None = None) -> LimitUse:
    """The limit most used over the steps leading to row ``k`` (rows k - window .. k).

    Args:
        model: The plan's model.
        sim: The plan.
        k: The row of interest (e.g. the worst position error).
        window: How many rows before ``k`` to include; default the horizon K.

    Returns:
        The evaluation with the highest use there (see :func:`_fraction`).
    """
    lo = max(0, k - (model.K if window is None else window))
    return _most_used(_uses(model, sim.rows()), lo, k + 1, 0)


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
        for s in rows.status[start:]:
            p = s.split(":")
            self._first[p[0]] += 1
            self._outcome[p[1] if len(p) > 1 else p[0]] += 1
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
    planned steps (None for a plan with no step); ``iterations_mean``; ``status``: counts of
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
    if summary["iterations_mean"] is not None:
        rows.append(("iterations mean", f"{summary['iterations_mean']:.2f}"))
    first = summary["status"]["first"]
    outcome = summary["status"]["outcome"]
    rows.append(("status (first iterate)", ", ".join(f"{k} {v}" for k, v in first.items())))
    rows.append(("status (outcome)", ", ".join(f"{k} {v}" for k, v in outcome.items())))
    return rows
