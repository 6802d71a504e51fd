"""``swmr ref``: write a reference trajectory that ``swmr plan --ref`` reads."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from ..errors import ConfigError, SwmrError, quoted
from ..outputs import atomic_write, is_stdout
from .app import app, fail, notes, out
from .options import (
    ReplaceReadOnlyOption,
)


def _ref_help(text: str, option: str) -> str:
    """Help of a ``swmr ref`` option, ending with each generator's default (read from the
    generators' signatures, so the help cannot disagree with them)."""
    import inspect

    from ..references.generators import GENERATORS

    unset = {  # what a generator does with a default of None
        "heading_value": "0",
        "spin_rate": "pi/2",
        "dt": "101 samples over the duration",
        "turns": "1",
    }
    shown: list[tuple[str, str]] = []
    for gen, fn in GENERATORS.items():
        param = inspect.signature(fn).parameters.get(option)
        if param is None:
            continue
        d = param.default
        if d is None:
            value = unset.get(option, "none")
        elif isinstance(d, tuple):
            value = ";".join(",".join(f"{c:g}" for c in p) for p in d)
        elif isinstance(d, float):
            value = f"{d:g}"
        else:
            value = str(d)
        shown.append((gen, value))
    values = {v for _, v in shown}
    if len(values) == 1:
        return f"{text} Default: {values.pop()}."
    return f"{text} Default: {', '.join(f'{g} {v}' for g, v in shown)}."


@app.command("ref")
def ref_cmd(
    name: Annotated[
        str,
        typer.Argument(
            help="Generator: paper-bezier, line, circle, lemniscate, polyline, moving-icr."
        ),
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="CSV file to write.")],
    duration: Annotated[
        float | None, typer.Option(help=_ref_help("Duration \\[s].", "duration"))
    ] = None,
    dt: Annotated[float | None, typer.Option(help=_ref_help("Sample spacing \\[s].", "dt"))] = None,
    length: Annotated[
        float | None, typer.Option(help=_ref_help("line: length \\[m].", "length"))
    ] = None,
    heading_angle: Annotated[
        float | None,
        typer.Option(help=_ref_help("line: direction of travel \\[rad].", "heading_angle")),
    ] = None,
    radius: Annotated[
        float | None, typer.Option(help=_ref_help("circle: radius \\[m].", "radius"))
    ] = None,
    turns: Annotated[
        float | None, typer.Option(help=_ref_help("circle / paper-bezier: turns.", "turns"))
    ] = None,
    size: Annotated[
        float | None, typer.Option(help=_ref_help("lemniscate: half-width \\[m].", "size"))
    ] = None,
    waypoints: Annotated[
        str | None,
        typer.Option(
            help=_ref_help(
                'polyline: "x0,y0;x1,y1;..."; moving-icr: the ICR\'s start and end in the '
                "chassis frame \\[m].",
                "waypoints",
            )
        ),
    ] = None,
    speed: Annotated[
        float | None, typer.Option(help=_ref_help("polyline: speed \\[m/s].", "speed"))
    ] = None,
    heading: Annotated[
        str | None,
        typer.Option(
            help=_ref_help("Heading profile: fixed, tangent, spinning (paper).", "heading")
        ),
    ] = None,
    heading_value: Annotated[
        float | None,
        typer.Option(
            help=_ref_help("fixed: heading; spinning: start heading \\[rad].", "heading_value")
        ),
    ] = None,
    spin_rate: Annotated[
        float | None,
        typer.Option(help=_ref_help("spinning: rate; moving-icr: omega \\[rad/s].", "spin_rate")),
    ] = None,
    replace_read_only: ReplaceReadOnlyOption = False,
) -> None:
    """Write a reference trajectory CSV (t,x,y,psi) that swmr plan --ref reads.

    The defaults of line, circle, lemniscate and polyline are slow enough for every shipped
    layout to follow from rest within 0.25 m; paper-bezier is the paper's reference, at the
    speed of the paper's robot (layouts/imoro.toml).
    """
    from ..references.generators import ALIASES, generate, to_csv_text

    if name in ALIASES:  # an old name: it works for this release, with a note on stderr
        notes(
            [
                f"swmr ref {name} is now swmr ref {ALIASES[name]}; the old name goes in a later "
                "release (swmr sweep is the parameter sweep)"
            ]
        )
    given = {
        "duration": duration,
        "dt": dt,
        "length": length,
        "heading_angle": heading_angle,
        "radius": radius,
        "turns": turns,
        "size": size,
        "waypoints": waypoints,
        "speed": speed,
        "heading": heading,
        "heading_value": heading_value,
        "spin_rate": spin_rate,
    }
    options = {k: v for k, v in given.items() if v is not None}
    try:
        data = generate(name, **options)
        if not output.parent.exists():
            raise ConfigError(
                "folder does not exist; create it or choose another -o",
                source=str(output.parent),
                field="--output",
            )
        atomic_write(output, to_csv_text(data), replace_read_only)
    except SwmrError as e:
        if e.field and e.field not in ("NAME", "--output") and not e.field.startswith("--"):
            e.field = "--" + e.field.replace("_", "-")
        raise fail(e) from None
    if not is_stdout(output):  # with -o - standard output holds only the CSV
        span = float(data[-1, 0] - data[0, 0])
        out.print(
            f"wrote {escape(quoted(output))} ({name}: {data.shape[0]} samples over {span:g} s); "
            f"try: swmr plan LAYOUT.toml --ref {escape(quoted(output))}",
            highlight=False,
            soft_wrap=True,
        )
