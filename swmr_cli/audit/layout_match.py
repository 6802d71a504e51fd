"""Whether a layout is the plan's: refuse to audit the wrong wheels."""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..errors import PlanError, quoted
from ..planformat import WHEEL_SUFFIXES
from .planfile import PlanData

if TYPE_CHECKING:  # the audit needs only the model's attributes, not the planner's code
    from ..model.build import Model


def _split_name(name: str, wheels: Sequence[str]) -> tuple[str, str | None]:
    """``"wheel_speed[fl]"`` -> ``("wheel_speed", "fl")`` when ``fl`` is a wheel."""
    m = re.fullmatch(r"(.*)\[([^\[\]]*)\]", name)
    if m and m.group(2) in wheels:
        return m.group(1), m.group(2)
    return name, None


def _wheels_text(name: str, wheels: Sequence[str]) -> str:
    return f"{quoted(name)} ({len(wheels)} wheels: {', '.join(quoted(w) for w in wheels)})"


def check_layout(model: Model, plan: PlanData) -> None:
    """Refuse a layout that is not the plan's: ``swmr check`` would audit the wrong wheels.

    A JSON plan's header names its robot and wheels (names and positions); a CSV plan's wheel
    columns name its wheels. A plan with neither (only ``k,t,vx,vy,omega`` and poses) matches
    any layout.

    Raises:
        PlanError: naming both robots and their wheels, and the way out (``--force``).
    """
    names = list(model.wheel_names)
    fix = "give the plan's layout, or pass --force to audit it anyway"
    robot = plan.header.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("wheels"), list):
        wheels = [w for w in robot["wheels"] if isinstance(w, dict)]
        theirs = [str(w.get("name")) for w in wheels]
        label = str(robot.get("name") or "?")
        if theirs != names:
            raise PlanError(
                f"plan is for {_wheels_text(label, theirs)}, layout is "
                f"{_wheels_text(model.name, names)}; {fix}",
                source=plan.path,
                field="header.robot",
            )
        d = np.asarray(model.positions, dtype=float)
        for n, w in enumerate(wheels):
            pos = w.get("position")
            try:
                given = np.asarray(pos, dtype=float).reshape(2)
            except (TypeError, ValueError):
                continue
            if not np.allclose(given, d[n], rtol=0, atol=1e-9):
                raise PlanError(
                    f"plan is for {quoted(label)} with wheel {names[n]} at ({given[0]:g}, "
                    f"{given[1]:g}) m, layout {quoted(model.name)} has it at ({d[n, 0]:g}, "
                    f"{d[n, 1]:g}) m; {fix}",
                    source=plan.path,
                    field="header.robot",
                )
        return
    # Wheels named by any wheel column, and those with the full swmr triple (angle, speed,
    # rate): another tool may give some columns of some wheels, a swmr plan gives all of each.
    present = [*plan.columns, *plan.text]
    named = [c[: -len(s)] for c in present for s in WHEEL_SUFFIXES if c.endswith(s)]
    theirs = list(dict.fromkeys(named))
    full = [w for w in theirs if all(f"{w}{s}" in present for s in WHEEL_SUFFIXES)]
    strangers = [w for w in theirs if w not in names]
    if strangers or (full and set(full) != set(names)):
        raise PlanError(
            f"plan's wheel columns name {len(theirs)} wheels ({', '.join(theirs)}), layout is "
            f"{_wheels_text(model.name, names)}; {fix}",
            source=plan.path,
            field="columns",
        )
