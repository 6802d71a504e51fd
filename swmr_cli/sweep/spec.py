"""The sweep file (pydantic, as a layout): a base layout, references, and the parameters to vary
with their values; :func:`load_sweep` reads it into a checked :class:`Sweep`.

A sweep file::

    layout = "../layouts/imoro.toml"        # relative to the sweep file
    references = ["paper_bezier.csv", { generator = "line", length = 1.0 }]
    start = "reference"                      # as plan --start (default rest)
    mode = "grid"                            # or paired: the i-th values together
    [vary]
    "limits.steer_rate" = [5.0, 10.0, 15.707963267948966]
    "constraints[0].max" = { from = 3.0, to = 5.0, num = 3 }     # also log = true
    "cost.q[0]" = { from = 10.0, to = 50.0, draws = 4, seed = 1 }  # uniform random draws
    scale = [0.9, 1.0, 1.1]                  # every [[robot.wheels]] position times this
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictBool, ValidationError, model_validator

from ..errors import ConfigError, SwmrError
from ..model.build import Model, build_model
from ..model.config import format_validation_error, parse_config, read_toml
from ..motion import PLANTS
from .paths import PathError, Segment, layout_tree, resolve
from .refs import Reference, load_reference

#: The parameter that scales every ``[[robot.wheels]]`` position (not a layout field).
SCALE = "scale"

#: The most points a sweep may have (a typo such as num = 1e6 is refused, not run).
MAX_POINTS = 100_000

Finite = Annotated[float, Field(allow_inf_nan=False)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


class _Span(_Strict):
    """What a range and draws share: the interval and whether it is taken in the logarithm."""

    start: Finite = Field(alias="from")
    to: Finite
    log: StrictBool = False

    @model_validator(mode="after")
    def _order(self) -> _Span:
        if not self.start < self.to:
            raise ValueError(f"from = {self.start:g} must be below to = {self.to:g}; swap them")
        if self.log and self.start <= 0:
            raise ValueError("log = true needs from > 0; raise from or drop log")
        return self


class Range(_Span):
    """``{ from, to, num, log }``: ``num`` values from ``from`` to ``to``, evenly spaced (in
    the logarithm with ``log = true``), both ends included."""

    num: Annotated[int, Field(ge=2, le=MAX_POINTS)]

    def values(self) -> list[float]:
        """The values, ascending."""
        if self.log:
            return [float(v) for v in np.geomspace(self.start, self.to, self.num)]
        return [float(v) for v in np.linspace(self.start, self.to, self.num)]


class Draws(_Span):
    """``{ from, to, draws, seed, log }``: ``draws`` values drawn uniformly between ``from``
    and ``to`` (uniform in the logarithm with ``log = true``), the same for the same seed."""

    draws: Annotated[int, Field(ge=1, le=MAX_POINTS)]
    seed: Annotated[int, Field(ge=0)] = 0

    def values(self) -> list[float]:
        """The draws, in the order drawn."""
        rng = np.random.default_rng(self.seed)
        if self.log:
            lo, hi = math.log(self.start), math.log(self.to)
            return [float(v) for v in np.exp(rng.uniform(lo, hi, self.draws))]
        return [float(v) for v in rng.uniform(self.start, self.to, self.draws)]


class SweepFile(_Strict):
    """The sweep file's keys (``vary`` and ``references`` entries are checked one by one)."""

    layout: str
    references: Annotated[list[Any], Field(min_length=1)]
    start: Literal["rest", "reference"] = "rest"
    plant: str = "exact"
    mode: Literal["grid", "paired"] = "grid"
    vary: Annotated[dict[str, Any], Field(min_length=1)]


@dataclass(frozen=True)
class Parameter:
    """One varied parameter.

    Attributes:
        name: As the sweep file writes it (its column in the results).
        path: The canonical layout path it sets, or None for ``scale``.
        values: Its values, in the file's order (rounded for an integer field).
        integer: An integer field (``planner.horizon``).
    """

    name: str
    path: tuple[Segment, ...] | None
    values: tuple[float | int, ...]
    integer: bool = False


@dataclass(frozen=True)
class Sweep:
    """A checked sweep file.

    Attributes:
        source: The sweep file.
        document: The sweep file as read (embedded in JSON results).
        layout_path: The base layout file.
        layout: The base layout as read (a TOML dict); every point is a copy with its values.
        tree: The base layout validated, defaults filled in (see :func:`.paths.layout_tree`).
        model: The base layout built (its warnings are the CLI's to print).
        references: The references, in order.
        parameters: The varied parameters, in order.
        start, plant, mode: As the file gives them.
        notes: One line each on what reading the references did (an unwrapped heading).
    """

    source: Path
    document: dict[str, Any]
    layout_path: Path
    layout: dict[str, Any]
    tree: dict[str, Any]
    model: Model
    references: tuple[Reference, ...]
    parameters: tuple[Parameter, ...]
    start: str
    plant: str
    mode: str
    notes: tuple[str, ...]

    @property
    def depends_on_timing(self) -> bool:
        """Some rows plan on a time budget (the base layout's, or a swept one): they depend on
        the speed of the machine that plans them."""
        swept = any(p.path == ("planner", "time_budget_ms") for p in self.parameters)
        return swept or self.tree["planner"].get("time_budget_ms") is not None


def _field(name: str) -> str:
    """A ``vary`` key as a field of the sweep file: ``vary."limits.steer_rate"``."""
    return f'vary."{name}"'


def _values(name: str, entry: Any, integer: bool) -> tuple[float | int, ...]:
    """A ``vary`` entry's values: a list of numbers, a range or draws.

    Raises:
        ConfigError: naming the entry's field and the fix.
    """
    field = _field(name)
    if isinstance(entry, dict):
        model: type[Range] | type[Draws] = Draws if "draws" in entry else Range
        try:
            values: list[float | int] = list(model.model_validate(entry).values())
        except ValidationError as err:
            loc, msg = format_validation_error(err)
            raise ConfigError(msg, field=f"{field}.{loc}" if loc else field) from None
        if integer:
            values = [round(v) for v in values]
            if len(set(values)) < len(values):
                raise ConfigError(
                    "an integer field: rounded to integers these values repeat; give fewer "
                    "(num, draws) or a wider range",
                    field=field,
                )
        return tuple(values)
    if not isinstance(entry, list) or not entry:
        raise ConfigError(
            "give a list of numbers, { from, to, num } or { from, to, draws, seed }",
            field=field,
        )
    for i, v in enumerate(entry):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ConfigError(f"{v!r} is not a finite number", field=f"{field}[{i}]")
    if len(set(entry)) < len(entry):
        raise ConfigError("repeats a value; give each value once", field=field)
    return tuple(entry)


def _parameter(name: str, entry: Any, tree: dict[str, Any], layout: dict[str, Any]) -> Parameter:
    if name == SCALE:
        if not isinstance(layout.get("robot", {}).get("wheels"), list):
            raise ConfigError(
                "scale needs [[robot.wheels]] tables; this layout's wheels come from "
                "[robot.layout]: vary its options instead, e.g. robot.layout.length",
                field=_field(name),
            )
        values = _values(name, entry, False)
        if min(values) <= 0:
            raise ConfigError("a scale must be above 0", field=_field(name))
        return Parameter(name, None, values)
    try:
        found = resolve(name, tree)
    except PathError as err:
        raise ConfigError(str(err), field=_field(name)) from None
    return Parameter(name, tuple(found.path), _values(name, entry, found.integer), found.integer)


def _check_size(parameters: list[Parameter], mode: str) -> None:
    counts = [len(p.values) for p in parameters]
    if mode == "paired" and len(set(counts)) > 1:
        odd = next(p for p in parameters if len(p.values) != counts[0])
        raise ConfigError(
            f"mode = paired takes the i-th value of every parameter together: "
            f"{parameters[0].name} has {counts[0]} values, {odd.name} {len(odd.values)}; give "
            "them as many values or use mode = grid",
            field=_field(odd.name),
        )
    total = math.prod(counts) if mode == "grid" else counts[0]
    if total > MAX_POINTS:
        raise ConfigError(
            f"{total} points, more than {MAX_POINTS}; vary fewer values", field="vary"
        )
    paths = [p.path for p in parameters if p.path is not None]
    if len(set(paths)) < len(paths):
        twice = next(p for p in parameters if p.path is not None and paths.count(p.path) > 1)
        raise ConfigError("sets a field another key sets too; keep one", field=_field(twice.name))


def load_sweep(path: Path) -> Sweep:
    """Read and check a sweep file: its keys, its base layout (which must load), every
    parameter's path and values, and its references.

    Raises:
        SwmrError: naming the file (the sweep file, the layout or a reference), the field
            and the fix.
    """
    src = str(path)
    document = read_toml(path)
    try:
        spec = SweepFile.model_validate(document)
        if spec.plant not in PLANTS:
            raise ConfigError(
                f"{spec.plant!r} is not a plant; use one of {', '.join(PLANTS)}", field="plant"
            )
    except ValidationError as err:
        loc, msg = format_validation_error(err)
        raise ConfigError(msg, source=src, field=loc or None) from None
    except ConfigError as e:
        e.source = src
        raise
    folder = path.parent
    layout_path = folder / spec.layout
    layout = read_toml(layout_path)
    config = parse_config(layout, str(layout_path))
    model = build_model(config, str(layout_path))
    tree = layout_tree(config, model, str(layout_path))
    notes: list[str] = []
    try:
        parameters = [_parameter(k, v, tree, layout) for k, v in spec.vary.items()]
        _check_size(parameters, spec.mode)
        references = [load_reference(r, i, folder, notes) for i, r in enumerate(spec.references)]
        names = [r.name for r in references]
        if len(set(names)) < len(names):
            twice = next(i for i, n in enumerate(names) if n in names[:i])
            raise ConfigError(
                f'{names[twice]!r} names two references; give one a name = "..."',
                field=f"references[{twice}]",
            )
    except SwmrError as e:
        e.source = e.source or src
        raise
    return Sweep(
        source=path,
        document=document,
        layout_path=layout_path,
        layout=layout,
        tree=tree,
        model=model,
        references=tuple(references),
        parameters=tuple(parameters),
        start=spec.start,
        plant=spec.plant,
        mode=spec.mode,
        notes=tuple(notes),
    )
