"""``explicit``: wheels listed one by one (what ``[[robot.wheels]]`` tables mean)."""

from __future__ import annotations

from typing import Annotated

from ..model.config import Wheel
from ..terms import LayoutTerm, TermOptions, Unit


class ExplicitOptions(TermOptions):
    """Options of ``explicit``.

    Attributes:
        wheels: One entry per wheel with ``name`` and ``position`` [m].
    """

    wheels: Annotated[list[Wheel], Unit("m")]


class Explicit(LayoutTerm):
    """Wheels exactly where the file puts them."""

    Options = ExplicitOptions
    options: ExplicitOptions

    def wheels(self) -> list[tuple[str, tuple[float, float]]]:
        return [(w.name, w.position) for w in self.options.wheels]
