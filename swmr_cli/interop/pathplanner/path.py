"""PathPlanner ``.path`` files: checked field by field before PathPlannerLib reads them, their
angles in radians."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...errors import ReferenceFileError, SwmrError
from .files import PATH_VERSION, Fields, read_json


@dataclass(frozen=True)
class Constraints:
    """A path's (or a zone's) constraints in SI units.

    Attributes:
        max_velocity: [m/s].
        max_acceleration: [m/s^2].
        max_angular_velocity: [rad/s] (PathPlanner writes deg/s).
        max_angular_acceleration: [rad/s^2] (PathPlanner writes deg/s^2).
        nominal_voltage: [V].
        unlimited: PathPlanner's "unlimited" switch.
    """

    max_velocity: float
    max_acceleration: float
    max_angular_velocity: float
    max_angular_acceleration: float
    nominal_voltage: float
    unlimited: bool


@dataclass(frozen=True)
class PathFile:
    """A PathPlanner path as read and checked, angles in radians.

    Attributes:
        name: The file's stem (PathPlanner's path name).
        version: The file's ``version``.
        constraints: ``globalConstraints``.
        start_rotation: ``idealStartingState.rotation`` [rad].
        start_velocity: ``idealStartingState.velocity`` [m/s].
        goal_rotation: ``goalEndState.rotation`` [rad].
        goal_velocity: ``goalEndState.velocity`` [m/s].
        rotation_targets: ``rotationTargets`` as (waypoint-relative position, rotation [rad]).
        waypoints: The anchors (x, y) [m].
        doc: The JSON document, for PathPlannerLib.
        source: The file.
    """

    name: str
    version: str
    constraints: Constraints
    start_rotation: float
    start_velocity: float
    goal_rotation: float
    goal_velocity: float
    rotation_targets: tuple[tuple[float, float], ...]
    waypoints: tuple[tuple[float, float], ...]
    doc: dict[str, Any]
    source: str


def _constraints(f: Fields) -> Constraints:
    return Constraints(
        max_velocity=f.number("maxVelocity", positive=True),
        max_acceleration=f.number("maxAcceleration", positive=True),
        max_angular_velocity=math.radians(f.number("maxAngularVelocity", positive=True)),
        max_angular_acceleration=math.radians(f.number("maxAngularAcceleration", positive=True)),
        nominal_voltage=f.number("nominalVoltage", positive=True),
        unlimited=f.boolean("unlimited"),
    )


def _waypoints(f: Fields) -> tuple[tuple[float, float], ...]:
    points = f.items("waypoints")
    if len(points) < 2:
        raise f.fail("waypoints", f"{len(points)} waypoint(s); a path needs at least 2")
    anchors = []
    for w in points:
        anchors.append(w.point("anchor"))
        for control in ("prevControl", "nextControl"):  # null at the path's ends
            if w.node.get(control) is not None:
                w.point(control)
    return tuple(anchors)


def _zones(f: Fields) -> None:
    """The zones and markers PathPlannerLib reads (positions along the path, their numbers)."""
    for z in f.items("constraintZones"):
        z.number("minWaypointRelativePos")
        z.number("maxWaypointRelativePos")
        _constraints(z.child("constraints"))
    for z in f.items("pointTowardsZones", optional=True):
        z.text("name")
        z.point("fieldPosition")
        z.number("rotationOffset")
        z.number("minWaypointRelativePos")
        z.number("maxWaypointRelativePos")
    for m in f.items("eventMarkers"):
        m.text("name")
        m.number("waypointRelativePos")
        if m.node.get("endWaypointRelativePos") is not None:
            m.number("endWaypointRelativePos")


def read_path(path: str | Path, error: type[SwmrError] = ReferenceFileError) -> PathFile:
    """Read and check a PathPlanner ``.path`` file (version 2025.x, as PathPlannerLib reads).

    Every field PathPlannerLib's ``fromPathFile`` reads is checked here, so that a malformed
    file is one line naming the field rather than the library's exception; event markers'
    commands are robot code and are not read.

    Raises:
        SwmrError: of class ``error``: unreadable or malformed file, another version, fewer
            than two waypoints, no ideal starting state, a missing or non-finite number.
    """
    p = Path(path)
    src = str(p)
    doc = read_json(p, error)
    f = Fields(doc, "", src, error)
    version = str(doc.get("version"))
    if version.split(".")[0] != PATH_VERSION:
        raise f.fail(
            "version",
            f"{doc.get('version')!r}; PathPlannerLib reads version {PATH_VERSION}.x paths: open "
            "and save the path in a current PathPlanner",
        )
    waypoints = _waypoints(f)
    constraints = _constraints(f.child("globalConstraints"))
    goal = f.child("goalEndState")
    if f.node.get("idealStartingState") is None:
        raise f.fail(
            "idealStartingState",
            "missing; PathPlannerLib times a path from its ideal starting state: set the "
            "starting state in PathPlanner",
        )
    start = f.child("idealStartingState")
    targets = tuple(
        (r.number("waypointRelativePos"), r.degrees("rotationDegrees"))
        for r in f.items("rotationTargets")
    )
    _zones(f)
    f.boolean("reversed")
    return PathFile(
        name=p.stem,
        version=version,
        constraints=constraints,
        start_rotation=start.degrees("rotation"),
        start_velocity=start.number("velocity", nonnegative=True),
        goal_rotation=goal.degrees("rotation"),
        goal_velocity=goal.number("velocity", nonnegative=True),
        rotation_targets=targets,
        waypoints=waypoints,
        doc=doc,
        source=src,
    )


def settings_for(path: Path, given: Path | None, error: type[SwmrError]) -> Path:
    """The ``settings.json`` of a path: ``given``, else the project's own one, which
    PathPlanner keeps next to the ``paths`` folder (``deploy/pathplanner/settings.json`` for
    ``deploy/pathplanner/paths/X.path``).

    Raises:
        SwmrError: of class ``error`` naming ``--pathplanner-settings`` when neither is given.
    """
    if given is not None:
        return given
    own = path.parent.parent / "settings.json"
    if path.parent.name == "paths" and own.is_file():
        return own
    raise error(
        f"no settings.json beside the paths folder of {path}; give the robot's config with "
        "--pathplanner-settings PATH/settings.json",
        field="--pathplanner-settings",
    )
