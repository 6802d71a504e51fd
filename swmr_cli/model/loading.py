"""Loading a layout's plugin terms for the model: each class found by its entry point and
checked, its options validated, its constructor guarded (errors name the field and the fix)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from ..errors import ConfigError, Inputs, PluginError, plugin_call
from ..terms import (
    Array,
    LayoutTerm,
)
from .config import Config, TermSpec, Wheel, format_validation_error, wheel_problem
from .registry import Found, resolve


def _checked_class(
    group: str, name: str, base: type, source: str, field: str, at: str | None = None
) -> tuple[Found, Any, Callable[[str], PluginError]]:
    """The plugin class ``name`` of ``group``, checked to subclass ``base`` (else an error on
    ``field``), with the blame that names it on ``at`` (default ``field``) of ``source``."""
    found, cls_obj = resolve(group, name)
    origin = f"plugin {name!r} from {found.distribution} {found.version}"

    def blame(problem: str) -> PluginError:
        return PluginError(
            f"{origin} {problem}; fix or reinstall that package", source=source, field=at or field
        )

    if not (isinstance(cls_obj, type) and issubclass(cls_obj, base)):
        raise PluginError(
            f"{origin} is not a {base.__name__} subclass; fix the entry point",
            source=source,
            field=field,
        )
    return found, cls_obj, blame


def _options(
    cls: Any, spec: TermSpec, source: str, field: str, blame: Callable[[str], PluginError]
) -> Any:
    """The plugin's options validated by its own model (whose validators are plugin code)."""

    def validate() -> Any:
        try:
            return cls.Options.model_validate(spec.options)
        except ValidationError as err:
            return err

    options = plugin_call(validate, blame, "its Options model")
    if isinstance(options, ValidationError):
        loc, msg = format_validation_error(options)
        raise ConfigError(msg, source=source, field=f"{field}.{loc}" if loc else field)
    return options


def load_term(
    spec: TermSpec,
    group: str,
    base: type,
    field: str,
    source: str,
    positions: Array,
    names: tuple[str, ...],
) -> object:
    _, cls, blame = _checked_class(group, spec.type, base, source, field)
    options = _options(cls, spec, source, field, blame)
    inputs = Inputs()
    mine = inputs.give("positions", positions)

    def start() -> object:
        try:
            return cls(options, mine, tuple(names))
        except ValueError as err:  # the plugin's own word on options that do not fit this robot
            if "read-only" in str(err):  # numpy refusing a write to a read-only input
                raise
            return _Refused(str(err))

    term = plugin_call(start, blame, "its constructor", inputs)
    if isinstance(term, _Refused):
        raise ConfigError(term.message, source=source, field=field)
    return term


@dataclass(frozen=True)
class _Refused:
    """A plugin's constructor refused its options (a ValueError): the user's to fix."""

    message: str


def _layout_plugin(spec: TermSpec, source: str) -> tuple[Any, Any, Callable[[str], PluginError]]:
    """The ``[robot.layout]`` table's plugin class, its validated options and its blame."""
    try:
        _, cls, blame = _checked_class(
            "swmr.layouts", spec.type, LayoutTerm, source, "robot.layout.type", "robot.layout"
        )
    except PluginError as err:
        raise PluginError(err.message, source=source, field="robot.layout.type") from None
    return cls, _options(cls, spec, source, "robot.layout", blame), blame


def layout_options(config: Config, source: str = "<config>") -> dict[str, Any] | None:
    """The ``[robot.layout]`` table's options as its plugin validates them (defaults filled
    in), or None for a layout of ``[[robot.wheels]]``.

    Raises:
        ConfigError, PluginError: as :func:`build_model` for that table.
    """
    if config.robot.layout is None:
        return None
    options = _layout_plugin(config.robot.layout, source)[1]
    return dict(options.model_dump())


def layout_wheels(config: Config, source: str) -> list[Wheel]:
    robot = config.robot
    if robot.wheels is not None:
        return list(robot.wheels)
    assert robot.layout is not None
    cls, options, blame = _layout_plugin(robot.layout, source)

    def wheels() -> list[Wheel] | ValidationError:
        try:
            return [Wheel(name=n, position=p) for n, p in cls(options).wheels()]
        except ValidationError as err:
            return err

    made = plugin_call(wheels, blame, "wheels()")
    if isinstance(made, ValidationError):
        loc, msg = format_validation_error(made)
        raise blame(f"returned a bad wheel ({loc}: {msg})")
    problem = wheel_problem(made)
    if problem:
        raise ConfigError(problem, source=source, field="robot.layout")
    return made
