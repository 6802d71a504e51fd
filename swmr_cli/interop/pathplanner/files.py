"""PathPlanner's JSON files: their fields as numbers with a field path, and PathPlannerLib.

PathPlanner writes angles in degrees (rotations, angular velocities and accelerations); every
reader here returns radians. PathPlannerLib (``robotpy-pathplannerlib``) is imported only
here, and only when a PathPlanner file is used.
"""

from __future__ import annotations

import importlib
import math
from types import ModuleType
from typing import Any

from ...errors import SwmrError
from ..choreo.files import _read_json

#: How to get PathPlannerLib (and the WPILib stack it imports).
INSTALL = "pip install 'swmr[interop]'"

#: Standard gravity as PathPlannerLib's ``RobotConfig`` takes it (its wheel friction force
#: cof * m * g / N) [m/s^2].
G = 9.8

#: The ``.path`` major version PathPlannerLib reads (its ``fromPathFile`` refuses others).
PATH_VERSION = "2025"

read_json = _read_json


def library(error: type[SwmrError], source: str) -> ModuleType:
    """PathPlannerLib, imported (``pathplannerlib.path`` and ``pathplannerlib.config``).

    Raises:
        SwmrError: of class ``error`` about ``source`` when it is not installed (or does not
            import), naming the install command.
    """
    try:
        lib = importlib.import_module("pathplannerlib")
        for module in ("pathplannerlib.config", "pathplannerlib.path"):
            importlib.import_module(module)
    except ImportError as e:
        missing = f" ({e.name})" if e.name else ""
        raise error(
            f"PathPlanner files are read by PathPlannerLib, which is not installed{missing}: "
            f"{INSTALL}",
            source=source,
        ) from None
    return lib


class Fields:
    """Typed access to a JSON object's fields, each error naming the file and the field path.

    Args:
        node: The object (a dict when well formed).
        where: Its field path in the file (``""`` for the top level).
        source: The file.
        error: The error class to raise.
    """

    def __init__(self, node: object, where: str, source: str, error: type[SwmrError]) -> None:
        self.where, self.source, self.error = where, source, error
        if not isinstance(node, dict):
            raise error("must be a JSON object", source=source, field=where or None)
        self.node: dict[str, Any] = node

    def path(self, key: str | int) -> str:
        """The field path of ``key`` under this object."""
        if isinstance(key, int):
            return f"{self.where}[{key}]"
        return f"{self.where}.{key}" if self.where else key

    def fail(self, key: str, problem: str) -> SwmrError:
        """The error for field ``key``."""
        return self.error(problem, source=self.source, field=self.path(key))

    def shown(self, key: str) -> str:
        """The value at ``key`` as a message quotes it (``missing`` when absent)."""
        if key not in self.node:
            return "missing"
        text = repr(self.node[key])
        return text if len(text) <= 40 else text[:37] + "..."

    def number(self, key: str, *, positive: bool = False, nonnegative: bool = False) -> float:
        """A finite JSON number (not a string, not a boolean)."""
        v = self.node.get(key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.fail(key, f"{self.shown(key)}; must be a finite number")
        if positive and not v > 0:
            raise self.fail(key, f"{v!r}; must be positive")
        if nonnegative and not v >= 0:
            raise self.fail(key, f"{v!r}; must not be negative")
        return float(v)

    def boolean(self, key: str) -> bool:
        """A JSON true or false."""
        v = self.node.get(key)
        if not isinstance(v, bool):
            raise self.fail(key, f"{self.shown(key)}; must be true or false")
        return v

    def text(self, key: str) -> str:
        """A JSON string."""
        v = self.node.get(key)
        if not isinstance(v, str):
            raise self.fail(key, f"{self.shown(key)}; must be a string")
        return v

    def child(self, key: str) -> Fields:
        """The object at ``key``."""
        v = self.node.get(key)
        if not isinstance(v, dict):
            raise self.fail(key, f"{self.shown(key)}; must be a JSON object")
        return Fields(v, self.path(key), self.source, self.error)

    def items(self, key: str, *, optional: bool = False) -> list[Fields]:
        """The objects of the list at ``key`` (empty when ``optional`` and it is absent)."""
        v = self.node.get(key)
        if v is None and optional and key not in self.node:
            return []
        if not isinstance(v, list):
            raise self.fail(key, f"{self.shown(key)}; must be a list")
        where = self.path(key)
        return [Fields(x, f"{where}[{i}]", self.source, self.error) for i, x in enumerate(v)]

    def point(self, key: str) -> tuple[float, float]:
        """An ``{x, y}`` object [m]."""
        node = self.child(key)
        return node.number("x"), node.number("y")

    def degrees(self, key: str) -> float:
        """A finite number of degrees, in radians."""
        return math.radians(self.number(key))
