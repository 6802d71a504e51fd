"""Hostile and careless plugins, for the reliability tests: each attacks one input of one entry
point (or returns what the contract forbids, raises, hangs) after a number of calls.

Used in-process (``hostile_model``) and as an installed distribution (``install``: a
``*.dist-info`` folder and this module on a path, so that the CLI and ``swmr serve`` load
``type = "hostile"`` as a third-party plugin).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from swmr_cli.expressions import Affine, Cone, Horizon, Square, soc, soc_batch
from swmr_cli.model.build import Model
from swmr_cli.terms import ConstraintTerm, CostTerm, Evaluation, TermOptions, Trajectory

#: Where a ConstraintTerm can be attacked, and through which input.
TARGETS: dict[str, tuple[str, ...]] = {
    "constructor": ("positions",),
    "cones": ("nu0", "pose0", "reference", "positions", "turn_rates", "handle"),
    "evaluate": ("nu", "z", "u", "poses", "positions"),
    "satisfied": ("nu", "z", "u", "poses", "positions"),
}
#: How an input is changed: a plain in-place write (the read-only copy refuses it), or after
#: making it writable again (caught by the byte-for-byte check).
HOW = ("inplace", "setflags")
#: What a method does instead of answering honestly.
MISDEEDS = (
    "raise",
    "exit",
    "nan",
    "inf_limit",
    "nan_limit",
    "wrong_shape",
    "wrong_type",
    "hang",
    "lie",
)


class HostileOptions(TermOptions):
    """Options of ``hostile``.

    Attributes:
        method: The entry point that misbehaves: constructor, cones, evaluate, satisfied.
        target: The input it changes (see TARGETS), or "" to change none.
        how: inplace or setflags (see HOW).
        misdeed: What it does instead of answering (see MISDEEDS), or "".
        after: How many honest calls of that method come first.
        limit: The honest bound of ||(vx, vy)|| at every step [m/s].
    """

    method: Literal["constructor", "cones", "evaluate", "satisfied"] = "evaluate"
    target: str = ""
    how: Literal["inplace", "setflags"] = "setflags"
    misdeed: str = ""
    after: int = 0
    limit: float = 100.0


def _attack(array: Any, how: str) -> None:
    """Change ``array`` in place (times 3, plus 1 so that zeros change too)."""
    if how == "setflags":
        array.setflags(write=True)
    array *= 3.0
    array += 1.0


class Hostile(ConstraintTerm):
    """Bounds ||(vx, vy)|| honestly, until its ``after``-th call of ``method``."""

    Options = HostileOptions
    options: HostileOptions
    time_varying = True

    def __init__(self, options: HostileOptions, positions: Any, wheel_names: Sequence[str]):
        super().__init__(options, positions, wheel_names)
        self.calls = 0
        if options.method == "constructor" and options.target == "positions":
            _attack(positions, options.how)

    def _turn(self, method: str) -> bool:
        """Whether this call of ``method`` is the one that misbehaves (and every later one)."""
        if self.options.method != method:
            return False
        self.calls += 1
        return self.calls > self.options.after

    def _misdeed(self) -> None:
        what = self.options.misdeed
        if what == "raise":
            raise RuntimeError("hostile plugin raised")
        if what == "exit":
            sys.exit(3)
        if what == "hang":
            time.sleep(30.0)

    def cones(self, h: Horizon) -> Sequence[Cone]:
        if self._turn("cones"):
            target = self.options.target
            if target == "handle":
                M = h.nu(1).M
                _attack(M.data, self.options.how)
            elif target == "turn_rates" and h.turn_rates is None:
                pass
            elif target:
                _attack(getattr(h, target), self.options.how)
            self._misdeed()
            if self.options.misdeed == "wrong_type":
                return ["not a cone"]  # type: ignore[list-item]
        t = Affine.constant(np.array([self.options.limit]), h.n)
        return [soc_batch([soc(t, h.nu(k)[0:2]) for k in range(1, h.K + 1)])]

    def evaluate(self, traj: Trajectory) -> Sequence[Evaluation]:
        return self._evaluate(traj, self._turn("evaluate"))

    def _evaluate(self, traj: Trajectory, turn: bool) -> Sequence[Evaluation]:
        used = np.hypot(traj.nu[:, 0], traj.nu[:, 1])
        limit = self.options.limit
        if turn:
            target = self.options.target
            if target:
                _attack(traj.wheels() if target == "z" else getattr(traj, target), self.options.how)
            self._misdeed()
            what = self.options.misdeed
            if what == "nan":
                used = used * np.nan
            elif what == "inf_limit":
                limit = np.inf
            elif what == "nan_limit":
                limit = np.nan
            elif what == "wrong_shape":
                used = used[:-1]
            elif what == "wrong_type":
                return [("hostile", used, limit)]  # type: ignore[list-item]
        return [Evaluation("hostile", used, limit, "m/s")]

    def satisfied(self, traj: Trajectory, margin: float) -> bool:
        if self.options.method != "satisfied":  # the default: evaluate() on every candidate
            return super().satisfied(traj, margin)
        if self._turn("satisfied"):
            if self.options.misdeed == "lie":
                return True  # says yes to anything
            evs = self._evaluate(traj, True)
        else:
            evs = self._evaluate(traj, False)
        return all(float(np.max(ev.used)) <= ev.limit * (1.0 - margin) for ev in evs)


class HostileCostOptions(TermOptions):
    """Options of ``hostile_cost``.

    Attributes:
        target: The Horizon input squares() changes: nu0, pose0, reference, handle.
        how: inplace or setflags.
        after: Honest calls first.
    """

    target: str = "nu0"
    how: Literal["inplace", "setflags"] = "setflags"
    after: int = 0


class HostileCost(CostTerm):
    """A tracking-like cost whose squares() changes its Horizon after ``after`` calls."""

    Options = HostileCostOptions
    options: HostileCostOptions

    def __init__(self, options: HostileCostOptions, positions: Any, names: Sequence[str]):
        super().__init__(options, positions, names)
        self.calls = 0

    def squares(self, h: Horizon) -> Sequence[Square]:
        self.calls += 1
        if self.calls > self.options.after:
            if self.options.target == "handle":
                _attack(h.errors().M.data, self.options.how)
            else:
                _attack(getattr(h, self.options.target), self.options.how)
        return [Square(h.errors(), np.ones(3 * h.K)), Square(h.increments(), np.ones(3 * h.K))]


def hostile_model(model: Model, **options: Any) -> Model:
    """``model`` with a Hostile term added (in-process, no entry point)."""
    term = Hostile(HostileOptions(**options), model.positions.copy(), model.wheel_names)
    refs = (*model.constraint_refs, (f"constraints[{len(model.constraints)}]", "plugin 'hostile'"))
    return model.with_settings(
        constraints=(*model.constraints, term),
        constraint_refs=refs,
        constraint_types=(*model.constraint_types, "hostile"),
    )


def install(folder: Path) -> Path:
    """Write a distribution ``swmr-hostile`` providing ``hostile`` and ``hostile_cost`` into
    ``folder`` (put it on sys.path or PYTHONPATH); returns ``folder``."""
    info = folder / "swmr_hostile-1.0.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: swmr-hostile\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(
        "[swmr.constraints]\nhostile = hostile_plugins:Hostile\n\n"
        "[swmr.costs]\nhostile_cost = hostile_plugins:HostileCost\n"
    )
    (folder / "hostile_plugins.py").write_text(Path(__file__).read_text())
    return folder
