"""``swmr plugins``: every discovered plugin, with its distribution and options."""

from __future__ import annotations

import json
import sys
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from .app import app, out


@app.command()
def plugins(
    as_json: Annotated[
        bool, typer.Option("--json", help="Print every plugin as JSON, with its options.")
    ] = False,
    plain: Annotated[
        bool, typer.Option("--plain", help="Plain text, one plugin per line (also when piped).")
    ] = False,
) -> None:
    """List every discovered plugin: group, name, distribution, version, doc, options.

    With SWMR_PLUGINS set (comma-separated distribution names), only those distributions'
    plugins and the built-ins load; the others are listed as skipped.
    """
    from ..model.registry import describe_all

    infos = describe_all()
    if as_json:
        doc = [info.to_dict() for info in infos]
        sys.stdout.write(json.dumps(doc, indent=1) + "\n")
        return
    if plain or not sys.stdout.isatty():
        # One line per plugin (never wrapped, so grep finds it), its options indented below.
        for info in infos:
            f = info.found
            about = f"broken: {info.error}" if info.error else info.doc
            about = f"skipped: {info.skipped}" if info.skipped else about
            group = f.group.removeprefix("swmr.")
            sys.stdout.write(f"{group}\t{f.name}\t{f.distribution} {f.version}\t{about}\n")
            for o in info.options:
                unit = f" [{o.unit}]" if o.unit else ""
                sys.stdout.write(f"\t{o.name}: {o.type} = {o.default}{unit}\n")
        return
    table = Table(title="swmr plugins", show_lines=True)
    widest = max((len(i.found.name) for i in infos), default=4)
    table.add_column("group", no_wrap=True)
    table.add_column("name", no_wrap=True, min_width=widest)
    table.add_column("from", overflow="fold")
    table.add_column("description", overflow="fold")
    table.add_column("options", overflow="fold")
    for info in infos:
        f = info.found
        source = f"{f.distribution} {f.version}"
        group = f.group.removeprefix("swmr.")
        if info.error:
            table.add_row(group, f.name, source, f"[red]broken: {escape(info.error)}[/]", "")
            continue
        if info.skipped:
            table.add_row(group, f.name, source, f"[yellow]skipped: {escape(info.skipped)}[/]", "")
            continue
        opts = "\n".join(
            f"{o.name}: {o.type} = {o.default}" + (f" [{o.unit}]" if o.unit else "")
            for o in info.options
        )
        table.add_row(group, f.name, source, escape(info.doc), escape(opts))
    out.print(table)
