"""What ``swmr plan`` says of a finished plan, beyond its figures: the warnings, in the order
printed, and the exit code (0 good, 1 when a limit was broken, a period had no feasible
command, most periods failed or had no solve within the time budget, or with ``--strict``
the robot got too far off)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import quoted
from .binding import LimitUse
from .summary import Stops, tracking_warning, violation_lines


@dataclass(frozen=True)
class Verdict:
    """The warnings of a plan and its exit code.

    Attributes:
        lines: (text, severe) per warning, in order; severe ones are violations or failures.
        code: The exit code of ``swmr plan``.
    """

    lines: tuple[tuple[str, bool], ...]
    code: int


def plan_verdict(
    figures: dict[str, Any],
    stops: Stops,
    binding: LimitUse,
    max_error: float,
    strict: bool,
    files: tuple[Path, Path],
) -> Verdict:
    """The verdict on a plan.

    Args:
        figures: The plan's summary.
        stops: Its periods by status.
        binding: The limit most used before the worst position error.
        max_error: ``--max-error`` [m].
        strict: ``--strict``: the tracking warning exits 1 too.
        files: (layout, plan), for the ``swmr check`` command the warnings suggest.
    """
    check = f"run swmr check {quoted(files[0])} {quoted(files[1])}"
    lines: list[tuple[str, bool]] = []
    # a robot that mostly waited for want of time is off the reference for that reason,
    # which the budget's own line says (not "slow the reference or raise the limit")
    off = None if stops.mostly_unsolved else tracking_warning(figures, binding, max_error)
    if off:
        lines.append((off, False))
    broken = violation_lines(figures)
    if broken and not stops.count:
        # every row the planner commands passes its exact check: a broken limit is a bug, or
        # a baseline's (--method elmpc plans may break limits by design)
        lines.append(
            (f"the plan breaks {len(broken)} limit(s): {'; '.join(broken)}; {check}", True)
        )
        return Verdict(tuple(lines), 1)
    if stops.count:
        why = f"; made infeasible by {stops.named()}" if stops.limits else ""
        lines.append(
            (
                f"{stops.count} step(s) had no feasible command (first: k = {stops.first}{why}); "
                f"the planner commanded a stop there and the plan breaks a limit: {check}",
                True,
            )
        )
        return Verdict(tuple(lines), 1)
    if stops.mostly_failed:
        lines.append(
            (
                f"the solver failed in {stops.failed} of {stops.periods} periods (status "
                "solver_failed); every command is feasible, but the plan is not the planner's: "
                "check the layout's limits and the reference",
                True,
            )
        )
        return Verdict(tuple(lines), 1)
    if stops.mostly_unsolved:
        budget = figures["time_budget"]["budget_ms"]
        lines.append(
            (
                f"{stops.unsolved} of {stops.periods} periods had no solve within "
                f"[planner] time_budget_ms = {budget:g} (statuses time_budget:no_solve, "
                "time_budget:floor, budget_brake); every command is feasible, but the robot "
                "mostly braked or waited instead of following the reference: raise "
                "time_budget_ms or plan on a faster or less busy computer",
                True,
            )
        )
        return Verdict(tuple(lines), 1)
    return Verdict(tuple(lines), 1 if off and strict else 0)
