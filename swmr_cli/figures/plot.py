"""`swmr plot`: a plan's, a bench run's or a sweep's figure, written atomically (matplotlib,
the plot extra)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ..audit.checks import audit
from ..audit.layout_match import check_layout
from ..audit.planfile import load_plan
from ..errors import ConfigError, OutputError
from ..model.build import Model
from ..outputs import replacing
from ..sweepformat import read_results
from .bench_figure import bench_figure, read_bench
from .canvas import DPI, FORMATS, _pyplot
from .plan_figure import model_from_header, plan_figure
from .sweep_figure import sweep_figure

if TYPE_CHECKING:  # matplotlib is optional (the ``plot`` extra) and imported on first use
    from matplotlib.figure import Figure


def _save(fig: Figure, output: Path, replace_read_only: bool = False) -> None:
    """Write the figure atomically (planio's temporary file beside it, then its place)."""
    plt = _pyplot()
    fmt = FORMATS[output.suffix.lower()]
    try:
        with replacing(output, replace_read_only) as fh:
            fig.savefig(fh, format=fmt, dpi=DPI)
    finally:
        plt.close(fig)


def plot(path: Path, output: Path, layout: Model | None, replace_read_only: bool = False) -> str:
    """Draw a plan, bench or sweep file into ``output`` (.png, .svg or .pdf).

    Args:
        path: A plan (CSV, JSON or a Choreo ``.traj``), a ``swmr bench`` JSON file or
            ``swmr sweep`` results (CSV or JSON).
        output: The figure file to write.
        layout: The plan's layout; required for CSV and .traj plans, else taken from a JSON
            plan's header (when given for a JSON plan, it must match the header's wheels).

    Returns:
        What was drawn, for the command's one-line report.

    Raises:
        SwmrError: matplotlib missing, unusable input, wrong extension or folder.
    """
    if output.suffix.lower() not in FORMATS:
        raise ConfigError(
            "unknown figure extension; use .png, .svg or .pdf", source=str(output), field="-o"
        )
    if not output.parent.exists():
        raise ConfigError(
            "folder does not exist; create it or choose another -o",
            source=str(output.parent),
            field="-o",
        )
    if output.is_dir():
        raise OutputError("is a folder; give a file name", source=str(output))
    _pyplot()
    bench = read_bench(path)
    if bench is not None:
        n = len(bench["results"])
        _save(bench_figure(bench, f"swmr bench: {path.name}"), output, replace_read_only)
        return f"{n} results, 2 panels"
    sweep = read_results(path) if path.suffix.lower() in (".csv", ".json") else None
    if sweep is not None:
        _save(sweep_figure(sweep, f"swmr sweep: {path.name}"), output, replace_read_only)
        kind = "a heatmap" if len(sweep.parameters) == 2 else "a line per reference"
        return f"{len(sweep.rows)} rows, {kind}"
    if path.suffix.lower() == ".traj":  # a Choreo trajectory, sampled as swmr check reads it
        if layout is None:
            raise ConfigError(
                "a .traj carries no steering limits; pass --layout LAYOUT.toml",
                source=str(path),
                field="--layout",
            )
        from ..interop.choreo.traj_plan import load_traj_plan

        plan = load_traj_plan(path, layout)
    else:
        plan = load_plan(path)
    if layout is None:
        if not plan.header:
            raise ConfigError(
                "a CSV plan carries no wheel positions or limits; pass --layout LAYOUT.toml",
                source=str(path),
                field="--layout",
            )
        model = model_from_header(plan.header, str(path))
    else:
        model = layout
        check_layout(model, plan)
    report = audit(model, plan)
    _save(plan_figure(model, plan, report, f"{model.name}: {path.name}"), output, replace_read_only)
    return f"{plan.n_rows} rows, 6 panels, {len(report.flagged_k())} flagged steps"
