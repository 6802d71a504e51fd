"""Plugin discovery: find entry points from metadata (sorted), then import, naming the culprit."""

from __future__ import annotations

from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from .errors import PluginError

GROUPS = ("swmr.constraints", "swmr.costs", "swmr.layouts")


@dataclass(frozen=True)
class Found:
    """An entry point found in installed metadata, not yet imported.

    Attributes:
        group: Entry-point group, e.g. ``swmr.constraints``.
        name: The ``type`` a TOML file uses.
        value: ``module:attr`` target.
        distribution: Name of the distribution that declares it.
        version: That distribution's version.
    """

    group: str
    name: str
    value: str
    distribution: str
    version: str
    entry_point: EntryPoint


def find(group: str) -> list[Found]:
    """Phase 1: every entry point of ``group``, sorted by name then distribution."""
    out = []
    for ep in entry_points(group=group):
        dist = ep.dist
        out.append(
            Found(
                group,
                ep.name,
                ep.value,
                dist.metadata["Name"] if dist is not None else "?",
                dist.version if dist is not None else "?",
                ep,
            )
        )
    return sorted(out, key=lambda f: (f.name, f.distribution))


def load(found: Found) -> Any:
    """Phase 2: import one entry point.

    Raises:
        PluginError: naming the distribution, its version and the original error.
    """
    try:
        return found.entry_point.load()
    except Exception as err:  # a plugin may fail in any way; report it, do not crash
        raise PluginError(
            f"plugin {found.name!r} from {found.distribution} {found.version} failed to import: "
            f"{type(err).__name__}: {err}; reinstall or fix that package",
            field=found.group,
        ) from None


def resolve(group: str, name: str) -> tuple[Found, Any]:
    """Find and import the plugin ``name`` of ``group``.

    Raises:
        PluginError: if no such plugin is installed, or it fails to import.
    """
    found = [f for f in find(group) if f.name == name]
    if not found:
        known = ", ".join(sorted({f.name for f in find(group)})) or "none"
        raise PluginError(
            f"no {group} plugin named {name!r} is installed (known: {known}); "
            "fix the type or pip install the plugin"
        )
    return found[0], load(found[0])
