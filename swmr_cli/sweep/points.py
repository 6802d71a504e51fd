"""A sweep's points (the grid of its parameters' values, or their pairing), each point's
layout (the base layout's TOML dict with the point's values set), and the rows' resume keys."""

from __future__ import annotations

import copy
import hashlib
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from .paths import scale_wheels, set_value
from .refs import Reference
from .spec import Parameter, Sweep
from .task import Task


@dataclass(frozen=True)
class Point:
    """One combination of parameter values.

    Attributes:
        index: Its place in the grid (the last parameter varying fastest) or the pairing.
        values: Its value of every parameter, by name, in the sweep file's order.
    """

    index: int
    values: dict[str, float | int]


def sizes(sweep: Sweep) -> list[int]:
    """How many values each parameter has."""
    return [len(p.values) for p in sweep.parameters]


def count(sweep: Sweep) -> int:
    """How many points the sweep has."""
    return math.prod(sizes(sweep)) if sweep.mode == "grid" else sizes(sweep)[0]


def point_at(sweep: Sweep, choice: tuple[int, ...]) -> Point:
    """The grid point taking value ``choice[j]`` of parameter j (in paired mode every entry
    of ``choice`` is the pair's index)."""
    params = sweep.parameters
    values = {p.name: p.values[i] for p, i in zip(params, choice, strict=True)}
    if sweep.mode == "paired":
        return Point(choice[0], values)
    index = 0
    for n, i in zip(sizes(sweep), choice, strict=True):
        index = index * n + i
    return Point(index, values)


def points(sweep: Sweep) -> Iterator[Point]:
    """Every point, in index order."""
    shape = sizes(sweep)
    if sweep.mode == "paired":
        for i in range(shape[0]):
            yield point_at(sweep, tuple(i for _ in shape))
        return
    for index in range(math.prod(shape)):
        choice, rest = [], index
        for n in reversed(shape):
            rest, i = divmod(rest, n)
            choice.append(i)
        yield point_at(sweep, tuple(reversed(choice)))


def point_layout(sweep: Sweep, point: Point) -> dict[str, Any]:
    """The point's layout: a copy of the base layout's TOML dict with every value set (the
    ``scale`` of the wheel positions last, so that it scales positions set by the point too).
    """
    layout = copy.deepcopy(sweep.layout)
    scale: Parameter | None = None
    for p in sweep.parameters:
        if p.path is None:
            scale = p
            continue
        set_value(layout, sweep.tree, list(p.path), point.values[p.name])
    if scale is not None:
        scale_wheels(layout, float(point.values[scale.name]))
    return layout


def row_key(layout: dict[str, Any], reference: Reference, start: str, plant: str) -> str:
    """The resume key of a row: a hash of everything its plan depends on (the point's whole
    layout, the reference's content, the start and the plant), not of the parameters' names
    or the point's index, so that a sweep grown by new values plans only the new points."""
    text = json.dumps(
        {"layout": layout, "reference": reference.digest, "start": start, "plant": plant},
        sort_keys=True,
        separators=(",", ":"),
        default=str,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def tasks_of(sweep: Sweep, point: Point) -> list[Task]:
    """The point's rows to plan, one per reference."""
    layout = point_layout(sweep, point)
    source = f"{sweep.layout_path} (point {point.index})"
    return [
        Task(
            key=row_key(layout, ref, sweep.start, sweep.plant),
            point=point.index,
            values=dict(point.values),
            reference=ref,
            layout=layout,
            source=source,
            start=sweep.start,
            plant=sweep.plant,
        )
        for ref in sweep.references
    ]
