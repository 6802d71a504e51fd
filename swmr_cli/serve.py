"""``swmr serve``: the planner as a process, JSON lines in and out around one Planner."""

from __future__ import annotations

import gc
import json
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

import numpy as np

from .bounds import MAX_COORDINATE, MAX_HEADING, MAX_SPEED
from .errors import SwmrError, quoted
from .model.build import Model
from .planner.budget import BudgetWarning
from .planner.results import Measured
from .planner.stateful import Planner
from .references.samples import window
from .terms import Array

#: The fields a request may have.
FIELDS = ("t", "pose", "velocity", "angles", "reference", "reset")


@dataclass(frozen=True)
class Request:
    """One validated planning request.

    Attributes:
        t: Time of the request [s] (picks the window with ``--ref``; echoed in the answer).
        pose: World pose (x, y, psi) [m, m, rad]; psi may be wrapped.
        velocity: Measured chassis velocity (vx, vy, omega), chassis frame, or None.
        angles: Measured steering angles per wheel [rad], or None.
        reference: Reference poses at t_0..t_K, shape (K+1, 3), or None (``--ref``).
    """

    t: float
    pose: Array
    velocity: Array | None
    angles: Array | None
    reference: Array | None


@dataclass(frozen=True)
class Reset:
    """``{"reset": true}``: forget the planner's state (a new start)."""


Parsed = Request | Reset | dict[str, str]


class _MalformedError(Exception):
    """A field of a request is unusable; the message names it."""


def _error(message: str) -> dict[str, str]:
    return {"error": message}


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    seen: dict[str, Any] = {}
    for key, value in pairs:
        if key in seen:
            raise _MalformedError(f"{_key(key)}: given twice; send each field once")
        seen[key] = value
    return seen


def _echo(value: Any) -> str:
    """A value as an error line quotes it: its JSON text, cut to 40 characters."""
    try:
        text = json.dumps(value)
    except (TypeError, ValueError):  # a number beyond what json writes
        text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _number(value: Any, field: str, bound: float = math.inf) -> float:
    """A finite JSON number (not a boolean) within ``bound`` in magnitude, as float."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _MalformedError(f"{field}: expected a number, got {_kind(value)}")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise _MalformedError(
            f"{field}: {_echo(value)} is not finite; send finite numbers (no NaN)"
        )
    if not abs(x) <= bound:
        raise _MalformedError(
            f"{field}: {_echo(value)} is beyond the physical bound {bound:g}; check the units"
        )
    return x


def _vector(value: Any, field: str, size: int, what: str, bounds: Sequence[float]) -> Array:
    """A list of ``size`` finite numbers, each within its bound of ``bounds``."""
    if not isinstance(value, list):
        raise _MalformedError(f"{field}: expected a list {what}, got {_kind(value)}")
    if len(value) != size:
        raise _MalformedError(f"{field}: expected {size} numbers {what}, got {len(value)}")
    return np.array([_number(v, f"{field}[{i}]", bounds[i]) for i, v in enumerate(value)])


#: Bounds of a pose (x, y, psi) and of a velocity (vx, vy, omega) (see :mod:`swmr_cli.bounds`).
POSE_BOUNDS = (MAX_COORDINATE, MAX_COORDINATE, MAX_HEADING)
VELOCITY_BOUNDS = (MAX_SPEED, MAX_SPEED, MAX_SPEED)


def _key(key: str) -> str:
    """A field name as an error names it: as sent when it is a plain name, else quoted as
    JSON (so that a name holding a newline or control characters keeps the error one line)."""
    return key if key.isidentifier() and key.isascii() else json.dumps(key)


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    return {bool: "a boolean", str: "a string", list: "a list", dict: "an object"}.get(
        type(value), "a number"
    )


def parse_request(line: str, wheels: int, horizon: int, with_reference: bool) -> Parsed:
    """Validate one request line.

    Args:
        line: One JSON object (without the newline).
        wheels: Number of wheels N (length of ``angles``).
        horizon: K (``reference`` has K+1 poses).
        with_reference: The server follows a reference file (``--ref``): ``t`` picks the
            window and ``reference`` must not be given.

    Returns:
        The request, a :class:`Reset`, or ``{"error": "<field>: <what is wrong>; <fix>"}``.
        NaN, Infinity and numbers beyond float range are malformed.
    """
    try:
        doc = json.loads(line, object_pairs_hook=_no_duplicates)
    except _MalformedError as err:
        return _error(str(err))
    except json.JSONDecodeError as err:
        return _error(
            f"request: malformed JSON ({err.msg} at column {err.colno}); send one "
            "JSON object per line"
        )
    except (RecursionError, ValueError) as err:
        return _error(f"request: unusable JSON ({err}); send one JSON object per line")
    try:
        return _validate(doc, wheels, horizon, with_reference)
    except _MalformedError as err:
        return _error(str(err))


def _validate(doc: Any, wheels: int, horizon: int, with_reference: bool) -> Request | Reset:
    if not isinstance(doc, dict):
        raise _MalformedError(f"request: expected a JSON object, got {_kind(doc)}")
    for key in doc:
        if key not in FIELDS:
            raise _MalformedError(f"{_key(key)}: unknown field; use {', '.join(FIELDS)}")
    if "reset" in doc:
        if doc["reset"] is not True:
            raise _MalformedError('reset: only true is allowed; send {"reset": true}')
        if len(doc) > 1:
            raise _MalformedError('reset: a reset has no other fields; send {"reset": true} alone')
        return Reset()
    if "t" not in doc:
        raise _MalformedError("t: missing; every request needs t [s] and pose")
    t = _number(doc["t"], "t")
    if "pose" not in doc:
        raise _MalformedError("pose: missing; every request needs t and pose [x, y, psi]")
    pose = _vector(doc["pose"], "pose", 3, "[x, y, psi]", POSE_BOUNDS)
    velocity = doc.get("velocity")
    v = (
        None
        if velocity is None
        else _vector(velocity, "velocity", 3, "[vx, vy, omega]", VELOCITY_BOUNDS)
    )
    angles = doc.get("angles")
    a = (
        None
        if angles is None
        else _vector(angles, "angles", wheels, "(one per wheel)", (MAX_HEADING,) * wheels)
    )
    ref: Array | None = None
    if with_reference:
        if "reference" in doc:
            raise _MalformedError("reference: the server follows --ref; leave reference out")
    else:
        if "reference" not in doc:
            raise _MalformedError(
                f"reference: missing; send the {horizon + 1} reference poses at t_0..t_K "
                "(or start the server with --ref REF.csv)"
            )
        rows = doc["reference"]
        if not isinstance(rows, list) or len(rows) != horizon + 1:
            got = f"{len(rows)} poses" if isinstance(rows, list) else _kind(rows)
            raise _MalformedError(
                f"reference: expected a list of {horizon + 1} poses [x, y, psi], got {got}"
            )
        ref = np.array(
            [
                _vector(r, f"reference[{i}]", 3, "[x, y, psi]", POSE_BOUNDS)
                for i, r in enumerate(rows)
            ]
        )
    return Request(t=t, pose=pose, velocity=v, angles=a, reference=ref)


def continued(reference: Array, heading: float | None) -> Array:
    """A request's reference window with its yaw made continuous (a client may send it wrapped
    to (-pi, pi], as odometry does): unwrapped along the window, then shifted by a multiple of
    2 pi to the nearest of the planner's last heading (of its own first pose, at the start).
    A window that already continues the run is returned unchanged, bit for bit."""
    psi = reference[:, 2]
    jumps = bool(np.any(np.abs(np.diff(psi)) > math.pi))
    anchor = float(psi[0]) if heading is None else heading
    turns = round((anchor - float(psi[0])) / (2.0 * math.pi))
    if not jumps and turns == 0:
        return reference
    out = reference.copy()
    out[:, 2] = (np.unwrap(psi) if jumps else psi) + 2.0 * math.pi * turns
    return out


def window_index(t: float, t0: float, tau: float, last: int) -> int:
    """Step k = round((t - t0) / tau) of a reference starting at t0, clamped to 0..last."""
    x = (t - t0) / tau + 0.5  # may overflow to +-inf for a finite but huge t
    if not x < last:
        return last
    return max(math.floor(x), 0) if x > 0 else 0


#: ``swmr serve``'s time budget when the layout sets none: this fraction of tau, so that a
#: reply leaves the rest of the control period to the robot's own loop.
SERVE_BUDGET_FRACTION = 0.5


def default_budget_ms(model: Model) -> float:
    """The budget ``swmr serve`` plans on when the layout has no ``time_budget_ms`` [ms]."""
    return SERVE_BUDGET_FRACTION * model.tau * 1e3


class Server:
    """One planner answering requests (the state between requests is the planner's).

    Args:
        model: The planner model; without a ``time_budget_ms`` it plans on
            :func:`default_budget_ms` (half of tau), and the watchdog stops a plugin that
            hangs (see :class:`~swmr_cli.planner.Planner`).
        samples: The reference on the planner's grid (rows t, x, y, psi), or None when every
            request brings its own reference window.
        budget: False plans without a budget when the layout has none (and so without the
            watchdog).
    """

    def __init__(self, model: Model, samples: Array | None = None, budget: bool = True):
        if budget and model.time_budget_ms is None:  # a process serving a robot: on a budget
            model = model.with_settings(time_budget_ms=default_budget_ms(model))
        self.model = model
        self.samples = samples
        self.planner = Planner(model)  # the layout's [initial] state
        # before the first request, so that it costs about what later ones do; measures the
        # floor (a budget below it is warned of by the caller, see serve())
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BudgetWarning)
            self.warmed = self.planner.warm_up()
        # what start-up made stays: the collector's later passes scan only what the loop
        # makes (shorter pauses; the step itself makes no reference cycles)
        gc.collect()
        gc.freeze()

    def ready_line(self) -> str:
        """What the server says once warmed up: the robot, the horizon, the budget."""
        m = self.model
        budget = "none" if m.time_budget_ms is None else f"{m.time_budget_ms:g} ms"
        follows = "requests' windows" if self.samples is None else "the reference file"
        floor = self.warmed.floor_ms
        return (
            f"ready: {quoted(m.name)} ({m.N} wheels), K = {m.K}, tau = {m.tau:g} s, budget "
            f"{budget} (floor {floor:.2g} ms here), following {follows}; one JSON request "
            "per line"
        )

    def answer(self, line: str) -> dict[str, Any] | None:
        """The answer to one request line (None for a blank line, which is no request)."""
        if not line.strip(" \t\r\n"):  # JSON's whitespace only: any other line is a request
            return None
        m = self.model
        parsed = parse_request(line, m.N, m.K, self.samples is not None)
        if isinstance(parsed, dict):
            return parsed
        if isinstance(parsed, Reset):
            self.planner.reset()
            return {"reset": True}
        return self.plan(parsed)

    def plan(self, req: Request) -> dict[str, Any]:
        """Run one planner step for a validated request."""
        m = self.model
        if req.reference is not None:
            ref = continued(req.reference, self.planner.heading)
        else:
            assert self.samples is not None
            s = self.samples
            ref = window(s, window_index(req.t, float(s[0, 0]), m.tau, s.shape[0] - 1), m.K)
        measured = None
        if req.velocity is not None or req.angles is not None:
            measured = Measured(velocity=req.velocity, angles=req.angles)
        try:
            res = self.planner.step(req.pose, ref, measured)
        except SwmrError as err:
            return _error(err.one_line())
        return {
            "t": req.t,
            "command": [float(v) for v in res.command],
            "wheels": [
                {
                    "name": w.name,
                    "angle": float(w.angle),
                    "speed": float(w.speed),
                    "rate": float(w.rate),
                }
                for w in res.modules
            ],
            "status": res.status,
            "solve_ms": float(res.solve_ms),
            "iterations": int(res.iterations),
            "over_budget": bool(res.over_budget),
        }


def serve(
    model: Model,
    samples: Array | None,
    stdin: TextIO,
    stdout: TextIO,
    budget: bool = True,
    ready: Callable[[str], None] | None = None,
    notice: Callable[[str], None] | None = None,
) -> None:
    """Answer request lines from ``stdin`` on ``stdout``, one line each, flushed at once,
    until end of input.

    Args:
        model: The planner model.
        samples: The reference on the planner's grid, or None (requests bring windows).
        stdin: Request lines.
        stdout: Answer lines.
        budget: See :class:`Server`.
        ready: Told one line once the planner is warmed up, before the first request is read.
        notice: Told the warm-up's warning (a budget below this machine's floor), if any,
            before the ready line.
    """
    server = Server(model, samples, budget)
    if notice is not None and server.warmed.warning is not None:
        notice(server.warmed.warning)
    if ready is not None:
        ready(server.ready_line())
    for line in iter(stdin.readline, ""):
        ans = server.answer(line)
        if ans is None:
            continue
        stdout.write(json.dumps(ans, allow_nan=False) + "\n")
        stdout.flush()


__all__: Sequence[str] = ["Request", "Reset", "Server", "parse_request", "serve", "window_index"]
