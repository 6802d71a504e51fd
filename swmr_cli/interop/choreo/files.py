"""Choreo's JSON files: their version, their numbers, the constants of its model."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ...errors import SwmrError

if TYPE_CHECKING:  # only the model's attributes are read; no planner code is imported
    pass


#: The ``.traj`` schema version this module reads and writes.
SCHEMA_VERSION = 3


#: Choreo rounds every number it writes to this [s, m, rad, ...].
ROUNDING = 1e-5


#: ChoreoLib's ``sample_at`` returns the later of two samples closer than this [s].
CLOSE = 1e-6


#: A time this close to a sample's time is that sample's time [s].
SNAP = 1e-9


#: Numeric fields of a swerve sample, in the column order of :attr:`ChoreoTrajectory.samples`.
FIELDS: tuple[str, ...] = ("t", "x", "y", "heading", "vx", "vy", "omega", "ax", "ay", "alpha")


#: Gravity as Choreo's generator takes it (its friction cap cof * mass * g / 4) [m/s^2].
G = 9.8


def _read_json(path: Path, error: type[SwmrError]) -> dict[str, Any]:
    src = str(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise error("file not found; check the path", source=src) from None
    except (OSError, UnicodeDecodeError) as err:
        raise error(f"cannot read: {err}", source=src) from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise error(f"malformed JSON: {err.msg}", source=src, field=f"line {err.lineno}") from None
    except (RecursionError, ValueError) as err:
        raise error(f"unusable JSON: {err}", source=src) from None
    if not isinstance(doc, dict):
        raise error("the top level must be a JSON object", source=src)
    return doc


def _finite(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def _check_version(doc: dict[str, Any], src: str, error: type[SwmrError]) -> None:
    version = doc.get("version")
    if isinstance(version, bool) or version != SCHEMA_VERSION:
        raise error(
            f"version is {version!r}; swmr reads Choreo .traj schema version {SCHEMA_VERSION}: "
            "open and save the file in a current Choreo",
            source=src,
            field="version",
        )
