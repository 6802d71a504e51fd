"""MkDocs hook: the command reference of docs/commands.md, rendered from the typer app.

Also the built-in plugins' options where a page holds ``<!-- plugin-reference -->`` (from
``swmr plugins --json``, run through the same app).

Where ``docs/commands.md`` holds ``<!-- cli-reference -->`` this writes the top-level usage
and one line per command; where it holds ``<!-- cli-reference NAME -->`` it writes command
NAME's usage, arguments and options (name, type, default, help), read from the click command
tree of ``swmr_cli.cli.app``. The build fails when a marker names a command the app does not
have, or when a command of the app has no marker on the page, so the reference cannot drift
from the code or leave a command out.

It reads only what click's ``Command`` and ``Parameter`` have (``params``, ``opts``,
``secondary_opts``, ``help``, ``default``, ``required``, ``get_help_record``), so it works with
typer built on click and with the typer that carries its own copy of click.
"""

from __future__ import annotations

import enum
import html
import inspect
import json
import re
from pathlib import PurePath
from typing import Any

from mkdocs.exceptions import PluginError

MARKER = re.compile(r"<!--\s*cli-reference(?:\s+([\w-]+))?\s*-->")
PLUGINS = "<!-- plugin-reference -->"
PROGRAM = "swmr"
#: Characters that Markdown would read as markup in help text.
MARKUP = re.compile(r"([\\`*_{}\[\]|#])")


def _app() -> Any:
    """The typer app's click command tree, imported only when a page needs it."""
    try:
        import typer.main

        from swmr_cli.cli import app
    except ImportError as err:
        raise PluginError(
            f"cli_reference hook: cannot import swmr_cli.cli.app ({err}); install the package "
            'into the environment that runs mkdocs: pip install -e ".[docs]"'
        ) from err
    return typer.main.get_command(app)


def _text(help_text: str | None) -> str:
    """Help text as Markdown: typer's escaped rich markup undone, Markdown's escaped."""
    text = (help_text or "").replace("\\[", "[")
    return MARKUP.sub(r"\\\1", html.escape(text, quote=False))


def _paragraphs(help_text: str | None) -> list[str]:
    """A command's docstring as paragraphs, each joined into one line."""
    doc = inspect.cleandoc(help_text or "")
    return [" ".join(p.split()) for p in re.split(r"\n\s*\n", doc) if p.strip()]


def _context(command: Any, name: str, parent: Any = None) -> Any:
    return command.make_context(name, [], parent=parent, resilient_parsing=True)


def _is_option(param: Any) -> bool:
    return any(o.startswith("-") for o in param.opts)


def _metavar(param: Any, ctx: Any) -> str:
    """What the parameter takes, as click's help shows it after the names (``<path>``,
    ``PATH``, ``[rest|reference]``), in plain words; ``flag`` for a flag."""
    if getattr(param, "is_flag", False):
        return "flag"
    record = param.get_help_record(ctx)
    shown = (record[0] if record else "").strip()
    names = [*param.opts, *param.secondary_opts, param.metavar or "", param.name or ""]
    names = sorted({n for n in names if n}, key=len, reverse=True)
    cut = True
    while cut:  # the names come first, then what the parameter takes
        cut = False
        for name in names:
            head = shown[: len(name)]
            if head.lower() == name.lower() and shown[len(name) : len(name) + 1] in ("", " ", ","):
                shown, cut = shown[len(name) :].lstrip(" ,"), True
    shown = shown.strip("<>[] ").lower()
    if not shown:  # click shows no type for an argument: ask the type itself
        shown = str(getattr(getattr(param, "type", None), "name", "") or "text").lower()
    if "|" in shown:
        return "one of " + ", ".join(f"`{c}`" for c in shown.split("|"))
    words = {
        "str": "text",
        "string": "text",
        "int": "integer",
        "int range": "integer",
        "integer range": "integer",
        "float range": "float",
    }
    return words.get(shown, shown)


def _bounds(param: Any) -> str:
    """A number range of the option (``>= 1``, ``2 to 500``), or ''."""
    holder = param if hasattr(param, "min") else getattr(param, "type", None)
    lo, hi = getattr(holder, "min", None), getattr(holder, "max", None)
    if lo is not None and hi is not None:
        return f"{lo} to {hi}"
    if lo is not None:
        return f">= {lo}"
    if hi is not None:
        return f"<= {hi}"
    return ""


def _default(param: Any) -> str:
    if param.required:
        return "required"
    value = param.default
    if callable(value):
        return ""
    if getattr(param, "is_flag", False):
        return "off" if not value else "on"
    if value is None:
        return ""
    if isinstance(value, enum.Enum):
        value = value.value
    if isinstance(value, PurePath):
        value = str(value)
    return f"`{value}`"


def _cell(text: str) -> str:
    return text.replace("\n", " ")


def _usage(name: str, command: Any) -> str:
    arguments = [
        (p.metavar or p.name.upper()) if p.required else f"[{p.metavar or p.name.upper()}]"
        for p in command.params
        if not _is_option(p)
    ]
    return " ".join([PROGRAM, name, "[OPTIONS]", *arguments])


def render_command(name: str, command: Any, parent: Any) -> str:
    """One command: its help, usage, arguments and options, as Markdown."""
    ctx = _context(command, name, parent)
    paragraphs = _paragraphs(command.help)
    lines = ["```text", _usage(name, command), "```", ""]
    lines += [_text(p) + "\n" for p in paragraphs]
    arguments = [p for p in command.params if not _is_option(p)]
    options = [p for p in command.params if _is_option(p)]
    if arguments:
        lines += ["| argument | type | help |", "|---|---|---|"]
        for p in arguments:
            shown = p.metavar or p.name.upper()
            need = "" if p.required else " (optional)"
            lines.append(
                f"| `{shown}`{need} | {_metavar(p, ctx)} | {_cell(_text(getattr(p, 'help', '')))} |"
            )
        lines.append("")
    lines += ["| option | type | default | help |", "|---|---|---|---|"]
    for p in options:
        names = ", ".join(f"`{o}`" for o in sorted(p.opts + p.secondary_opts, key=len))
        kind = _metavar(p, ctx)
        bounds = _bounds(p)
        if bounds:
            kind = f"{kind} ({html.escape(bounds)})"
        lines.append(f"| {names} | {kind} | {_default(p)} | {_cell(_text(p.help))} |")
    lines.append("| `--help` | flag | | Show the command's help and exit. |")
    return "\n".join(lines) + "\n"


def render_overview(group: Any, ctx: Any) -> str:
    """The program's usage and one line per command."""
    lines = ["```text", f"{PROGRAM} COMMAND [OPTIONS] [ARGUMENTS]", "```", ""]
    lines += [_text(p) + "\n" for p in _paragraphs(group.help)]
    lines += ["| command | what it does |", "|---|---|"]
    for name in group.list_commands(ctx):
        command = group.get_command(ctx, name)
        first = (_paragraphs(command.help) or [""])[0]
        lines.append(f"| [`{PROGRAM} {name}`](#{PROGRAM}-{name}) | {_cell(_text(first))} |")
    return "\n".join(lines) + "\n"


def render_page(markdown: str, source: str) -> str:
    """The page with every marker replaced; a PluginError for a marker naming no command or a
    command without a marker."""
    group = _app()
    ctx = _context(group, PROGRAM)
    names = list(group.list_commands(ctx))
    seen: list[str] = []

    def replace(match: re.Match[str]) -> str:
        name = match.group(1)
        if name is None:
            return render_overview(group, ctx)
        command = group.get_command(ctx, name)
        if command is None:
            raise PluginError(
                f"cli_reference hook: {source} has a marker for 'swmr {name}', which the app "
                f"does not have (its commands: {', '.join(names)})"
            )
        seen.append(name)
        return render_command(name, command, ctx)

    out = MARKER.sub(replace, markdown)
    missing = [n for n in names if n not in seen]
    if missing:
        raise PluginError(
            f"cli_reference hook: {source} documents no 'swmr {missing[0]}'; add "
            f"<!-- cli-reference {missing[0]} --> under its heading"
        )
    return out


def _builtin_plugins() -> list[dict[str, Any]]:
    """``swmr plugins --json`` with only the built-ins loaded (``SWMR_PLUGINS`` set and
    empty), run through the typer app in this process."""
    from typer.testing import CliRunner

    from swmr_cli.cli import app

    result = CliRunner().invoke(app, ["plugins", "--json"], env={"SWMR_PLUGINS": ""})
    if result.exit_code != 0:
        raise PluginError(f"cli_reference hook: swmr plugins --json failed: {result.output}")
    found = json.loads(result.stdout)
    return [p for p in found if p["distribution"] == "swmr" and not p["error"]]


def render_plugins() -> str:
    """The built-in costs, constraints and layouts with their options, as Markdown."""
    _app()  # the same clear message when the package is missing
    lines: list[str] = []
    groups = {"swmr.layouts": "Layouts", "swmr.costs": "Costs", "swmr.constraints": "Constraints"}
    plugins = _builtin_plugins()
    for group, title in groups.items():
        lines += [f"### {title}", ""]
        for plugin in (p for p in plugins if p["group"] == group):
            lines += [f"#### `{plugin['name']}`", "", _text(plugin["description"]), ""]
            if not plugin["options"]:
                lines += ["No options.", ""]
                continue
            lines += ["| option | type | default | meaning |", "|---|---|---|---|"]
            for o in plugin["options"]:
                default = "required" if o["required"] else f"`{json.dumps(o['default'])}`"
                lines.append(
                    f"| `{o['name']}` | `{o['type']}` | {default} | "
                    f"{_cell(_text(o['description']))} |"
                )
            lines.append("")
    return "\n".join(lines)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any, **_: Any) -> str:
    """MkDocs event: render the markers of a page that has any."""
    if PLUGINS in markdown:
        markdown = markdown.replace(PLUGINS, render_plugins())
    if not MARKER.search(markdown):
        return markdown
    return render_page(markdown, page.file.src_uri)
