"""Which limits bind at the executed commands, where and how often (the table of binding limits)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..closed_loop import Rows, Simulation
from ..model.build import Model
from ..terms import Array, Trajectory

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


class _ActiveRuns:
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
        self._evals: dict[str, _ActiveRuns] = {}
        self._terms: dict[str, _ActiveRuns] = {}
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
            self._evals.setdefault(name, _ActiveRuns(bridge)).add(ks[act], ts[act])
            seen = any_active.get(origin.term)
            any_active[origin.term] = act if seen is None else seen | act
        for term, act in any_active.items():
            self._terms.setdefault(term, _ActiveRuns(bridge)).add(ks[act], ts[act])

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
