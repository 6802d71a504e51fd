"""What limits a plan: the binding limits in words, and what relaxing each buys (`--explain`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import Any

from ..closed_loop import PlanRow, blocks
from ..errors import plugin_call
from ..model.build import Model
from ..terms import ConstraintTerm
from .summary import PlanFigures

#: ``swmr plan --explain`` relaxes each binding limit by this factor (10 %).
RELAX_FACTOR = 1.1


#: Binding limits named in ``swmr plan``'s summary.
TOP = 3


#: Rows re-planned and summarised at a time by a sensitivity run.
_BLOCK = 256


def relaxed_model(model: Model, term: dict[str, Any], factor: float = RELAX_FACTOR) -> Model | str:
    """The model with one binding limit ``factor`` times as loose, or why it cannot be.

    Args:
        model: The plan's model.
        term: The term's entry of the binding table (``term`` and ``constraint``).
        factor: How much looser (> 1).

    Returns:
        The relaxed model, or a reason (a plugin without :meth:`ConstraintTerm.relaxed`, a
        half-plane without a limit to scale, a steering rate that would reach pi/2 per period).
    """
    index = term["constraint"]
    if index is None:
        rate = model.steer_rate * factor
        if not rate * model.tau < 0.5 * math.pi:
            return "steer_rate * tau would reach pi/2"
        return model.with_settings(steer_rate=rate)
    term_obj = model.constraints[index]
    relaxed = plugin_call(
        lambda: term_obj.relaxed(factor), model._blamer("constraint", index), "relaxed()"
    )
    if relaxed is not None and not isinstance(relaxed, ConstraintTerm):
        raise model.blame("constraint", index, "returned no ConstraintTerm from relaxed()")
    if relaxed is None:
        return "the term defines no relaxed() (a plugin, or a bound of 0)"
    terms = list(model.constraints)
    terms[index] = relaxed
    return model.with_settings(constraints=tuple(terms))


def sensitivity(
    model: Model,
    base: dict[str, Any],
    rows: Callable[[Model], Iterator[PlanRow]],
    factor: float = RELAX_FACTOR,
    progress: Callable[[int, int], None] | None = None,
) -> None:
    """Re-plan the same closed loop once per binding term with that limit relaxed, and record
    the change of metric (21) and of the max position error in the term's ``relaxed`` entry.

    One extra closed-loop run per binding term; nothing is written to files.

    Args:
        model: The plan's model.
        base: The plan's summary (from :meth:`PlanFigures.result`); its ``binding`` table
            is filled in place.
        rows: The closed loop's rows for a model (same reference, start and planner).
        factor: How much looser each limit is made.
        progress: Called with (runs done, runs in all) after each run.
    """
    binding = [t for t in base["binding"]["terms"] if t["active"]]
    for done, term in enumerate(binding, start=1):
        relaxed = relaxed_model(model, term, factor)
        if isinstance(relaxed, str):
            term["relaxed"] = {"factor": factor, "relaxable": False, "why": relaxed}
        else:
            figures = PlanFigures(relaxed)
            for block in blocks(rows(relaxed), _BLOCK, relaxed.K):
                figures.add(block)
            got = figures.result()
            term["relaxed"] = {"factor": factor, "relaxable": True, "why": None} | _changes(
                base, got
            )
        if progress is not None:
            progress(done, len(binding))


def _changes(base: dict[str, Any], got: dict[str, Any]) -> dict[str, Any]:
    """Metric (21) and max position error of a relaxed run against the plan's."""

    def change(new: float | None, old: float | None) -> float | None:
        if new is None or old is None or not old > 0:
            return None
        return float((new - old) / old)

    m0, m1 = base["metric_21"], got["metric_21"]
    e0, e1 = base["position_error"]["max"], got["position_error"]["max"]
    return {
        "metric_21": m1,
        "metric_21_change": change(m1, m0),
        "position_error_max": e1,
        "position_error_max_change": change(e1, e0),
    }


def _pct(share: float) -> str:
    return f"{100.0 * share:.0f} %" if share >= 0.01 else "under 1 %"


def _span(mostly: list[float] | None) -> str:
    return "" if mostly is None else f", mostly {mostly[0]:.2f}-{mostly[1]:.2f} s"


def binding_lines(summary: dict[str, Any], top: int = TOP) -> list[str]:
    """The top binding limits in words, as ``swmr plan`` prints them after its table.

    E.g. "wheel_speed binds at wheel fl in 10 % of periods, mostly 0.94-1.00 s; relaxing it
    10 % lowers metric (21) by 2.2 % and lowers the max position error by 19.7 % (0.0891 ->
    0.0716 m)" (the paper scenario; the relaxed part with ``--explain`` only).
    """
    table = summary.get("binding")
    if table is None:
        return []
    binding = [t for t in table["terms"] if t["active"]][:top]
    if not binding:
        return ["no limit binds: every executed command is more than 1 % inside every limit"]
    lines = []
    for t in binding:
        e = t["limits"][0]
        where = ""
        if e["wheel"] is not None:
            tied = [x["wheel"] for x in t["limits"] if x["active"] == e["active"]]
            where = f" at wheel {e['wheel']}" if len(tied) == 1 else f" at wheels {', '.join(tied)}"
        elif e["label"] is not None and len(t["limits"]) > 1:
            where = f" at {e['name']}"
        text = f"{t['term']} binds{where} in {_pct(e['share'])} of periods"
        if t["active"] > e["active"]:
            text += f" ({'any wheel' if e['wheel'] is not None else 'any part'}: "
            text += f"{_pct(t['share'])})"
        text += _span(e["mostly"])
        r = t["relaxed"]
        if r is not None:
            text += "; " + _relaxed_words(r, summary)
        lines.append(text)
    return lines


def _relaxed_words(r: dict[str, Any], summary: dict[str, Any]) -> str:
    pct = f"{100.0 * (r['factor'] - 1.0):.0f} %"
    if not r["relaxable"]:
        return f"it cannot be relaxed: {r['why']}"
    parts = []
    mc = r["metric_21_change"]
    if mc is not None:
        parts.append(_by(mc, "metric (21)", ""))
    ec = r["position_error_max_change"]
    e0, e1 = summary["position_error"]["max"], r["position_error_max"]
    if ec is not None:
        parts.append(_by(ec, "the max position error", f" ({e0:.4f} -> {e1:.4f} m)"))
    return f"relaxing it {pct} " + (" and ".join(parts) if parts else "changes nothing measured")


def _by(change: float, what: str, tail: str) -> str:
    if change == 0.0:
        return f"leaves {what} unchanged{tail}"
    verb = "lowers" if change < 0 else "raises"
    return f"{verb} {what} by {abs(100.0 * change):.1f} %{tail}"
