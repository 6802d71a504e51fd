"""``rectangle``: four wheels at the corners of a rectangle centred on the chassis."""

from __future__ import annotations

from typing import Annotated

from pydantic import PositiveFloat

from ..terms import LayoutTerm, TermOptions, Unit


class RectangleOptions(TermOptions):
    """Options of ``rectangle``.

    Attributes:
        length: Wheelbase along x (forward) [m].
        width: Track along y (left) [m].
    """

    length: Annotated[PositiveFloat, Unit("m")]
    width: Annotated[PositiveFloat, Unit("m")]


class Rectangle(LayoutTerm):
    """Wheels ``fl``, ``rl``, ``fr``, ``rr`` (front/rear, left/right) at the corners."""

    Options = RectangleOptions
    options: RectangleOptions

    def wheels(self) -> list[tuple[str, tuple[float, float]]]:
        hx, hy = self.options.length / 2, self.options.width / 2
        return [("fl", (hx, hy)), ("rl", (-hx, hy)), ("fr", (hx, -hy)), ("rr", (-hx, -hy))]
