"""A sweep's results file: its rows in order (with the target's columns), the JSON document's
sweep file, layout and answer, and the tally the command prints."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

from ..sweepformat import STATUSES, csv_text, json_text
from .spec import Parameter, Sweep
from .target import Answer, Target

#: The results formats, by the output's extension.
FORMATS = (".csv", ".json")


def ordered(rows: dict[tuple[int, str], dict[str, Any]], sweep: Sweep) -> list[dict[str, Any]]:
    """The rows by point, then in the order of the sweep file's references."""
    order = {r.name: i for i, r in enumerate(sweep.references)}
    return sorted(rows.values(), key=lambda r: (int(r["point"]), order.get(r["reference"], 0)))


def with_target(rows: list[dict[str, Any]], target: Target | None) -> list[dict[str, Any]]:
    """The rows with ``target`` and ``meets_target`` (unchanged without a target)."""
    if target is None:
        return rows
    return [{**r, "target": target.text, "meets_target": target.meets(r)} for r in rows]


def results_text(
    output: Path,
    sweep: Sweep,
    rows: list[dict[str, Any]],
    target: Target | None,
    along: Parameter | None,
    found: list[Answer] | None,
) -> str:
    """The results file's text, CSV or JSON by ``output``'s extension; JSON embeds the sweep
    file, the base layout, the target and its answer."""
    names = [p.name for p in sweep.parameters]
    table = with_target(rows, target)
    if output.suffix.lower() != ".json":
        return csv_text(names, table, target is not None)
    meta = {
        "sweep_file": str(sweep.source),
        "sweep": sweep.document,
        "layout_file": str(sweep.layout_path),
        "layout": sweep.layout,
        "references": [r.name for r in sweep.references],
        "target": None if target is None else target.text,
        "along": None if along is None else along.name,
        "answer": None if found is None else [a.to_dict() for a in found],
    }
    return json_text(names, table, meta, target is not None)


def tally(rows: list[dict[str, Any]]) -> dict[str, int]:
    """Rows per status (every status, zeros included), and ``violating``: rows whose plan
    broke a limit by the audit (a planner fault: there should be none)."""
    counts = Counter(str(r.get("status")) for r in rows)
    out = {s: counts.get(s, 0) for s in STATUSES}
    out["violating"] = sum(1 for r in rows if (r.get("violating_steps") or 0) > 0)
    return out
