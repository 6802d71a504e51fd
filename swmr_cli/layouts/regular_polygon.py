"""``regular_polygon``: ``count`` wheels evenly spaced on a circle."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field, PositiveFloat

from ..terms import LayoutTerm, TermOptions, Unit


class RegularPolygonOptions(TermOptions):
    """Options of ``regular_polygon``.

    Attributes:
        count: Number of wheels (>= 2).
        radius: Distance of every wheel from the chassis centre [m].
        phase: Angle of the first wheel, counter-clockwise from +x [rad].
    """

    count: Annotated[int, Field(ge=2, le=64)]
    radius: Annotated[PositiveFloat, Unit("m")]
    phase: Annotated[float, Field(allow_inf_nan=False), Unit("rad")] = 0.0


class RegularPolygon(LayoutTerm):
    """Wheels ``w0``..``w{count-1}`` counter-clockwise from ``phase``."""

    Options = RegularPolygonOptions
    options: RegularPolygonOptions

    def wheels(self) -> list[tuple[str, tuple[float, float]]]:
        o = self.options
        out = []
        for i in range(o.count):
            a = o.phase + 2 * math.pi * i / o.count
            out.append((f"w{i}", (o.radius * math.cos(a), o.radius * math.sin(a))))
        return out
