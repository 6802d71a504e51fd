"""The figures of a finished plan: tracking error in metres, worst use of every limit, timing."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from .costs.tracking import Tracking
from .model import Model
from .simulate import Simulation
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


def _uses(model: Model, sim: Simulation) -> dict[str, tuple[Array, float, str]]:
    """Per evaluation (full name): the value per row, its bound and its unit.

    Steering rate rows are per wheel (``steering_rate[<wheel>]``, row 0 is 0); constraint terms
    see the executed plan with u_0 = 0, as ``swmr check`` does.
    """
    out: dict[str, tuple[Array, float, str]] = {}
    for n, name in enumerate(model.wheel_names):
        out[f"steering_rate[{name}]"] = (np.abs(sim.rates[:, n]), model.steer_rate, "rad/s")
    u = np.diff(sim.nu, axis=0, prepend=sim.nu[:1])
    traj = Trajectory(sim.nu, u, sim.poses, model.positions, model.tau)
    for index in range(len(model.constraints)):
        for ev in model.evaluate(index, traj):
            out[ev.name] = (np.asarray(ev.used, dtype=float), float(ev.limit), ev.unit)
    return out


def _fraction(value: float, limit: float) -> float:
    """Use of a bound: value / limit, or the value itself for a bound that is not positive."""
    return value / limit if limit > 0 else value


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
    best: LimitUse | None = None
    best_use = -math.inf
    for name, (used, limit, unit) in _uses(model, sim).items():
        part = used[lo : k + 1]
        i = int(np.argmax(part))
        use = _fraction(float(part[i]), limit)
        if use > best_use:
            best_use = use
            best = LimitUse(name.split("[")[0], float(part[i]), limit, unit, name, lo + i)
    assert best is not None  # steering_rate is always there
    return best


def plan_summary(model: Model, sim: Simulation) -> dict[str, Any]:
    """The figures of a plan as numbers (the ``summary`` of a JSON plan's header).

    Keys: ``steps``; ``metric_21`` (None without a tracking cost); ``position_error`` and
    ``heading_error``, each ``{"max", "rms", "final", "max_k", "max_t", "unit"}`` over rows
    0..T [m] / [rad] (heading error wrapped into [-pi, pi)); ``limits``: per limit group the
    worst row (see :class:`LimitUse`); ``solve_ms``: ``{"median", "p90", "max"}`` over the
    planned steps (None for a plan with no step); ``iterations_mean``; ``status``: counts of
    rows 1..T by the status's first part (``status.split(":")[0]``) and by its outcome (the
    second part, or the first when there is only one).
    """
    steps = sim.t.size - 1
    metric: float | None = None
    for cost in model.costs:
        if isinstance(cost, Tracking):
            metric = sim.metric(np.array(cost.options.q), np.array(cost.options.r))
            break
    d = sim.poses - sim.reference
    pos = np.hypot(d[:, 0], d[:, 1])
    head = np.abs(np.mod(d[:, 2] + math.pi, 2 * math.pi) - math.pi)

    def error(e: Array, unit: str) -> dict[str, Any]:
        i = int(np.argmax(e))
        return {
            "max": float(e[i]),
            "rms": float(np.sqrt(np.mean(e * e))),
            "final": float(e[-1]),
            "max_k": i,
            "max_t": float(sim.t[i]),
            "unit": unit,
        }

    limits: dict[str, LimitUse] = {}
    for name, (used, limit, unit) in _uses(model, sim).items():
        group = name.split("[")[0]
        i = int(np.argmax(used))
        cand = LimitUse(group, float(used[i]), limit, unit, name, i)
        old = limits.get(group)
        if old is None or _fraction(cand.worst, limit) > _fraction(old.worst, old.limit):
            limits[group] = cand
    ms = sim.solve_ms[1:]
    timing = (
        {
            "median": float(np.median(ms)),
            "p90": float(np.percentile(ms, 90)),
            "max": float(np.max(ms)),
        }
        if ms.size
        else None
    )
    parts = [s.split(":") for s in sim.status[1:]]
    return {
        "steps": steps,
        "metric_21": metric,
        "position_error": error(pos, "m"),
        "heading_error": error(head, "rad"),
        "limits": {name: use.to_dict() for name, use in limits.items()},
        "solve_ms": timing,
        "iterations_mean": float(sim.iterations[1:].mean()) if steps else None,
        "status": {
            "first": dict(sorted(Counter(p[0] for p in parts).items())),
            "outcome": dict(sorted(Counter(p[1] if len(p) > 1 else p[0] for p in parts).items())),
        },
    }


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
    for name, use in summary["limits"].items():
        if use["use"] is not None:
            rows.append((f"worst {name}", f"{percent(use['use'])} of limit"))
        else:
            rows.append((f"worst {name}", f"margin {use['margin']:.6g} {use['unit']}".rstrip()))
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
