"""Plugin discovery: find entry points from metadata (sorted), then import, naming the culprit."""

from __future__ import annotations

import inspect
import os
import re
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from types import UnionType
from typing import Annotated, Any, Union, get_args, get_origin

from ..errors import PluginError, plugin_call

GROUPS = ("swmr.constraints", "swmr.costs", "swmr.layouts")


#: The environment variable naming the third-party distributions whose plugins load.
ALLOW_ENV = "SWMR_PLUGINS"


#: The distribution of the built-in terms, which always load.
BUILTIN = "swmr"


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


def canonical_name(name: str) -> str:
    """A distribution name as packaging compares them (``Swmr_Keepout`` -> ``swmr-keepout``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def allowed_distributions() -> frozenset[str] | None:
    """The distributions ``SWMR_PLUGINS`` names (canonical), or None when it is not set.

    Set but empty means built-ins only.
    """
    raw = os.environ.get(ALLOW_ENV)
    if raw is None:
        return None
    return frozenset(canonical_name(n.strip()) for n in raw.split(",") if n.strip())


def is_allowed(found: Found) -> bool:
    """Whether ``found`` may load: a built-in, or SWMR_PLUGINS unset or naming its distribution."""
    allow = allowed_distributions()
    dist = canonical_name(found.distribution)
    return allow is None or dist == BUILTIN or dist in allow


def find(group: str) -> list[Found]:
    """Phase 1: every entry point of ``group`` that may load (see :func:`is_allowed`), sorted
    by name then distribution."""
    return [f for f in find_all(group) if is_allowed(f)]


def skipped(group: str) -> list[Found]:
    """The entry points of ``group`` that ``SWMR_PLUGINS`` leaves out (never imported)."""
    return [f for f in find_all(group) if not is_allowed(f)]


def _skip_reason(found: Found) -> str:
    return (
        f"{ALLOW_ENV}={os.environ.get(ALLOW_ENV, '')!r} does not name {found.distribution}; add "
        f"it (comma-separated) or unset {ALLOW_ENV}"
    )


def find_all(group: str) -> list[Found]:
    """Every entry point of ``group`` in installed metadata, whatever ``SWMR_PLUGINS`` says,
    sorted by name then distribution."""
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
    origin = f"plugin {found.name!r} from {found.distribution} {found.version}"

    def blame(problem: str) -> PluginError:
        return PluginError(f"{origin} {problem}; reinstall or fix that package", field=found.group)

    return plugin_call(found.entry_point.load, blame, "import")


def resolve(group: str, name: str) -> tuple[Found, Any]:
    """Find and import the plugin ``name`` of ``group``.

    Raises:
        PluginError: if no such plugin is installed, or it fails to import.
    """
    found = [f for f in find(group) if f.name == name]
    left_out = [f for f in skipped(group) if f.name == name]
    if not found and left_out:
        raise PluginError(
            f"{group} plugin {name!r} is installed by {left_out[0].distribution}, but "
            f"{_skip_reason(left_out[0])}"
        )
    if not found:
        known = ", ".join(sorted({f.name for f in find(group)})) or "none"
        raise PluginError(
            f"no {group} plugin named {name!r} is installed (known: {known}); "
            "fix the type or pip install the plugin"
        )
    dists = sorted({f.distribution for f in found})
    if len(dists) > 1:
        raise PluginError(
            f"{group} plugin {name!r} is provided by {' and '.join(dists)}; uninstall all but "
            "one of them (which one to use is not a guess swmr makes)"
        )
    return found[0], load(found[0])


@dataclass(frozen=True)
class OptionInfo:
    """One option of a plugin's options model.

    Attributes:
        name: The TOML key.
        type: A short name of its type, e.g. ``float | None``.
        default: The default as Python source (``required`` when there is none).
        value: The default itself (None when required), for JSON.
        required: Whether the option must be given.
        description: Its line in the options model's docstring (``Attributes:``), plain text.
        unit: The unit the field declares (``Annotated[float, Unit("m/s")]``), or None.
    """

    name: str
    type: str
    default: str
    value: object = None
    required: bool = False
    description: str = ""
    unit: str | None = None


@dataclass(frozen=True)
class PluginInfo:
    """What ``swmr plugins`` shows of one entry point.

    Attributes:
        found: The metadata entry.
        doc: First line of the plugin class's docstring.
        options: Its options (empty when it failed to load).
        error: Why it cannot be used, or None.
        skipped: Why it was not loaded (``SWMR_PLUGINS`` leaves its distribution out), or
            None.
    """

    found: Found
    doc: str
    options: tuple[OptionInfo, ...]
    error: str | None
    skipped: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """What ``swmr plugins --json`` prints of it."""
        f = self.found
        return {
            "group": f.group,
            "name": f.name,
            "distribution": f.distribution,
            "version": f.version,
            "description": self.doc,
            "error": self.error,
            "skipped": self.skipped,
            "options": [
                {
                    "name": o.name,
                    "type": o.type,
                    "required": o.required,
                    "default": o.value,
                    "unit": o.unit,
                    "description": o.description,
                }
                for o in self.options
            ],
        }


def _type_name(annotation: object) -> str:
    """A short human name for a type annotation (``float | None``, ``tuple[float, ...]``)."""
    origin, args = get_origin(annotation), get_args(annotation)
    if origin is Annotated:
        return _type_name(args[0])
    if origin in (Union, UnionType):
        return " | ".join(_type_name(a) for a in args)
    if origin is not None:
        base = getattr(origin, "__name__", str(origin))
        return f"{base}[{', '.join(_type_name(a) for a in args)}]"
    if annotation is type(None):
        return "None"
    return getattr(annotation, "__name__", str(annotation))


def plain_text(doc: str) -> str:
    """A docstring fragment without reStructuredText markup (``x`` -> x, :func:`f` -> f)."""
    text = re.sub(r":\w+:`~?([^`]*)`", r"\1", doc)
    return " ".join(text.replace("``", "").split())


def attribute_docs(cls: object) -> dict[str, str]:
    """The ``Attributes:`` section of a class's Google-style docstring: name -> description."""
    doc = inspect.getdoc(cls) or ""
    out: dict[str, str] = {}
    lines = doc.splitlines()
    try:
        start = next(i for i, ln in enumerate(lines) if ln.strip() == "Attributes:")
    except StopIteration:
        return out
    indent: int | None = None
    name: str | None = None
    for ln in lines[start + 1 :]:
        if not ln.strip():
            continue
        depth = len(ln) - len(ln.lstrip())
        if depth == 0:
            break
        indent = depth if indent is None else indent
        m = re.match(r"(\w+)(?: \([^)]*\))?:\s*(.*)", ln.strip())
        if depth == indent and m:
            name = m.group(1)
            out[name] = m.group(2)
        elif name is not None and depth > indent:
            out[name] += " " + ln.strip()
        else:
            break
    return {k: plain_text(v) for k, v in out.items()}


def _unit(info: Any) -> str | None:
    """The unit a field declares with :class:`swmr_cli.terms.Unit` in its annotation (also
    inside an ``X | None``), or None."""
    from ..terms import Unit

    found = [m.symbol for m in getattr(info, "metadata", ()) if isinstance(m, Unit)]
    stack = [info.annotation]
    while stack and not found:
        tp = stack.pop()
        if get_origin(tp) is Annotated:
            found = [m.symbol for m in get_args(tp)[1:] if isinstance(m, Unit)]
            stack.append(get_args(tp)[0])
        elif get_origin(tp) in (Union, UnionType):
            stack.extend(get_args(tp))
    return found[0] if found else None


def _json_value(value: object) -> object:
    """A default as plain JSON (tuples as lists; anything else as its repr)."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, list | tuple):
        return [_json_value(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _json_value(v) for k, v in value.items()}
    return repr(value)


def describe(found: Found, base: type | None = None) -> PluginInfo:
    """Import one entry point and describe it; failures become ``error``, never exceptions."""
    try:
        obj = load(found)
    except PluginError as err:
        return PluginInfo(found, "", (), err.message)
    if base is not None and not (isinstance(obj, type) and issubclass(obj, base)):
        return PluginInfo(
            found, "", (), f"{found.value} is not a {base.__name__} subclass (plugin contract)"
        )
    doc = (getattr(obj, "__doc__", None) or "").strip().splitlines()
    options_model = getattr(obj, "Options", None)
    opts: list[OptionInfo] = []
    fields = getattr(options_model, "model_fields", {})
    docs = attribute_docs(options_model) if options_model is not None else {}
    for name, info in fields.items():
        required = info.is_required()
        default = "required" if required else repr(info.default)
        text = plain_text(info.description) if info.description else docs.get(name, "")
        opts.append(
            OptionInfo(
                name,
                _type_name(info.annotation),
                default,
                None if required else _json_value(info.default),
                required,
                text,
                _unit(info),
            )
        )
    return PluginInfo(found, plain_text(doc[0]) if doc else "", tuple(opts), None)


def describe_all() -> list[PluginInfo]:
    """Every plugin of every group, sorted; broken ones carry their error, and those that
    ``SWMR_PLUGINS`` leaves out their reason (they are not imported)."""
    from ..terms import ConstraintTerm, CostTerm, LayoutTerm

    bases: dict[str, type] = {
        "swmr.constraints": ConstraintTerm,
        "swmr.costs": CostTerm,
        "swmr.layouts": LayoutTerm,
    }
    return [
        describe(f, bases[g]) if is_allowed(f) else PluginInfo(f, "", (), None, _skip_reason(f))
        for g in GROUPS
        for f in find_all(g)
    ]
