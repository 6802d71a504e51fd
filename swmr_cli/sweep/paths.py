"""Paths into a layout TOML, as the layout's own error messages spell fields:
``limits.steer_rate``, ``constraints[0].max``, ``robot.layout.length``, ``cost.q[0]``,
``robot.wheels[1].position[0]``; by-type aliases (``constraints.wheel_speed.max``) where that
type occurs once. Parsed, resolved against the validated layout (so that a field left at its
default can be varied too), and set into a copy of the layout's TOML dict.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass
from typing import Any

from ..model.build import Model
from ..model.config import Config
from ..model.loading import layout_options

#: One step of a path: a table key or a list index.
Segment = str | int

_PATH = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*(\[\d+\])*(\.[A-Za-z_][A-Za-z0-9_-]*(\[\d+\])*)*")
_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_-]*)|\[(\d+)\]")


class PathError(ValueError):
    """A path that names no numeric field of the layout (the message says why and the fix)."""


def parse_path(text: str) -> list[Segment]:
    """``constraints[0].max`` as ``["constraints", 0, "max"]``.

    Raises:
        PathError: not of the form ``name[i].name...``.
    """
    if not _PATH.fullmatch(text):
        raise PathError(
            "is not a field path; write it as the layout's errors do, e.g. limits.steer_rate, "
            "constraints[0].max or cost.q[0]"
        )
    return [name if name else int(index) for name, index in _TOKEN.findall(text)]


def show(path: list[Segment]) -> str:
    """``["constraints", 0, "max"]`` as ``constraints[0].max``."""
    out = ""
    for seg in path:
        out += f"[{seg}]" if isinstance(seg, int) else (f".{seg}" if out else seg)
    return out


def _term(spec: Any, options: dict[str, Any]) -> dict[str, Any]:
    return {"type": spec.type, **options}


def layout_tree(config: Config, model: Model, source: str) -> dict[str, Any]:
    """The whole layout as plain data, every default filled in, plugin options as their
    plugins validate them (so numbers carry their field's type: ``horizon`` an int, a
    ``max = 5`` written as an integer a float).

    Raises:
        ConfigError, PluginError: as :func:`~swmr_cli.model.build.build_model`.
    """
    tree: dict[str, Any] = config.model_dump()
    tree["constraints"] = [
        _term(spec, term.options.model_dump())
        for spec, term in zip(config.constraints, model.constraints, strict=True)
    ]
    specs = config.cost if isinstance(config.cost, list) else [config.cost]
    costs = [_term(s, t.options.model_dump()) for s, t in zip(specs, model.costs, strict=True)]
    tree["cost"] = costs if isinstance(config.cost, list) else costs[0]
    options = layout_options(config, source)
    if options is not None and config.robot.layout is not None:
        tree["robot"]["layout"] = _term(config.robot.layout, options)
    return tree


@dataclass(frozen=True)
class Resolved:
    """A path resolved against a layout.

    Attributes:
        path: The canonical path (aliases replaced by indices, type names dropped).
        value: The field's value in the layout (its default when not written), or None.
        integer: The field holds an integer (``planner.horizon``): swept values are rounded.
    """

    path: list[Segment]
    value: float | int | None
    integer: bool


def _fields(node: dict[str, Any]) -> str:
    return ", ".join(k for k in node if k != "type") or "none"


def _by_type(node: list[Any], name: str, where: str) -> int:
    """The index of the one table of type ``name`` in a list of term tables."""
    hits = [i for i, item in enumerate(node) if isinstance(item, dict) and item.get("type") == name]
    if len(hits) == 1:
        return hits[0]
    if not hits:
        types = ", ".join(str(i.get("type")) for i in node if isinstance(i, dict)) or "none"
        raise PathError(
            f"{where} has no table of type {name!r} (types: {types}); check the spelling"
        )
    options = " or ".join(f"{where}[{i}]" for i in hits)
    raise PathError(f"{where} has {len(hits)} tables of type {name!r}; name one: {options}")


def _step(node: Any, seg: Segment, path: list[Segment]) -> tuple[Any, Segment | None]:
    """One step down the tree: (the child, the canonical segment or None for a type name)."""
    where = show(path) or "the layout"
    if isinstance(node, dict):
        if isinstance(seg, int):
            raise PathError(f"{where} is a table, not a list; drop [{seg}]")
        if seg in node:
            return node[seg], seg
        if node.get("type") == seg:  # the by-type alias of a single term table
            return node, None
        raise PathError(
            f"{where} has no field {seg!r} (fields: {_fields(node)}); check the spelling"
        )
    if isinstance(node, list | tuple):
        if isinstance(seg, str):
            if all(isinstance(i, dict) and "type" in i for i in node):
                index = _by_type(list(node), seg, where)
                return node[index], index
            raise PathError(f"{where} is a list; index it, e.g. {where}[0]")
        if seg >= len(node):
            raise PathError(f"{where} has {len(node)} entries; index it 0 to {len(node) - 1}")
        return node[seg], seg
    raise PathError(f"{where} is a {type(node).__name__}, not a table; stop the path there")


def resolve(text: str, tree: dict[str, Any]) -> Resolved:
    """A path of the sweep file against the layout's tree (:func:`layout_tree`).

    Raises:
        PathError: not a path, no such field, or not a number (naming the fix).
    """
    node: Any = tree
    path: list[Segment] = []
    for seg in parse_path(text):
        node, canonical = _step(node, seg, path)
        if canonical is not None:
            path.append(canonical)
    if isinstance(node, bool) or not (node is None or isinstance(node, int | float)):
        kind = "a table" if isinstance(node, dict) else f"{type(node).__name__} {node!r}"
        raise PathError(f"{show(path)} is {kind}, not a number; vary a numeric field")
    return Resolved(path, node, isinstance(node, int) and not isinstance(node, bool))


def _plain(value: Any) -> Any:
    """Tuples as lists, the rest deep-copied (a TOML dict holds lists)."""
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return copy.deepcopy(value)


def _missing(full: Any) -> Any:
    """What a layout that leaves out a table or list gets before one field of it is set: a
    list whole (from the tree), a table empty but for its ``type``."""
    if not isinstance(full, dict):
        return _plain(full)
    return {"type": full["type"]} if "type" in full else {}


def set_value(
    layout: dict[str, Any], tree: dict[str, Any], path: list[Segment], value: object
) -> None:
    """Set the field at a canonical ``path`` in ``layout`` (a TOML dict, changed in place); a
    table or list the file leaves out is taken from ``tree`` (see :func:`_missing`), so that
    the rest of the layout stays as written."""
    node: Any = layout
    full: Any = tree
    for seg in path[:-1]:
        full = full[seg]
        if isinstance(node, dict) and seg not in node:
            node[seg] = _missing(full)
        node = node[seg]
    node[path[-1]] = value


def scale_wheels(layout: dict[str, Any], factor: float) -> None:
    """Scale every ``[[robot.wheels]]`` position of ``layout`` by ``factor`` (in place).

    Raises:
        PathError: the layout has no ``[[robot.wheels]]`` (a layout plugin's options are its
            size: vary those).
    """
    wheels = layout.get("robot", {}).get("wheels")
    if not isinstance(wheels, list):
        raise PathError(
            "scale needs [[robot.wheels]] tables; this layout's wheels come from "
            "[robot.layout]: vary its options instead, e.g. robot.layout.length"
        )
    for wheel in wheels:
        wheel["position"] = [factor * float(c) for c in wheel["position"]]
