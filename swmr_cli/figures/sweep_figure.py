"""The sweep figure (``swmr plot RESULTS.csv``): for one swept parameter, the tracking error (or
the target's metric) against it, a line per reference; for two, a heatmap of its worst value
over the references, with the target's boundary drawn (the least value of the parameter along
x that meets the target on every reference, per value of the other)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..errors import PlanError
from ..sweepformat import SweepResults
from .canvas import DPI, SWEEP_SIZE, _pyplot

if TYPE_CHECKING:  # matplotlib is optional (the ``plot`` extra) and imported on first use
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Units of the columns a sweep figure may show.
UNITS = {"position_error": "m", "heading_error": "rad", "step_ms": "ms"}

#: Cells annotated with their value when the heatmap has at most this many, in at most this
#: many columns (the value must fit its cell).
ANNOTATED = 150
ANNOTATED_COLUMNS = 12


def _unit(metric: str) -> str:
    unit = next((u for key, u in UNITS.items() if key in metric), "")
    return f" [{unit}]" if unit else ""


def _target(results: SweepResults) -> tuple[str, str, float] | None:
    """(metric, op, bound) of the results' target, or None."""
    if results.target is None:
        return None
    metric, op, bound = results.target.split()
    return metric, op, float(bound)


def _worst(values: list[float], op: str | None) -> float:
    """The worst of the references' values: the largest under an upper bound (or with no
    target), the smallest under a lower one."""
    return min(values) if op in (">=", ">") else max(values)


def _cells(
    results: SweepResults, x: str, y: str | None, metric: str, op: str | None
) -> dict[tuple[Any, Any], tuple[float | None, bool, bool]]:
    """Per (x, y) value pair: the worst metric over the planned references (None when none
    was planned), whether every reference's row meets the target, whether any row of it was
    not planned (invalid, failed, lost)."""
    groups: dict[tuple[Any, Any], list[dict[str, Any]]] = {}
    for row in results.rows:
        groups.setdefault((row.get(x), row.get(y) if y else None), []).append(row)
    out = {}
    refs = {r.get("reference") for r in results.rows}
    for key, rows in groups.items():
        ok = [
            float(r[metric]) for r in rows if r.get("status") == "ok" and r.get(metric) is not None
        ]
        meets = {r.get("reference") for r in rows if r.get("meets_target")} >= refs
        bad = any(r.get("status") != "ok" for r in rows)
        out[key] = (_worst(ok, op) if ok else None, meets, bad)
    return out


def _line(ax: Axes, results: SweepResults, x: str, metric: str, goal: Any) -> None:
    """One parameter: the metric against it, a line per reference."""
    refs = list(dict.fromkeys(r.get("reference") for r in results.rows))
    for i, ref in enumerate(refs):
        pts = sorted(
            (float(r[x]), float(r[metric]))
            for r in results.rows
            if r.get("reference") == ref and r.get("status") == "ok" and r.get(metric) is not None
        )
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color=f"C{i % 10}", label=str(ref))
        bad = sorted(
            float(r[x])
            for r in results.rows
            if r.get("reference") == ref and r.get("status") != "ok"
        )
        if bad:
            ax.plot(bad, [0.0] * len(bad), "x", color=f"C{i % 10}", label=f"{ref}: not planned")
    if goal is not None:
        ax.axhline(goal[2], ls="--", color="k", lw=1, label=f"target: {results.target}")
        cells = _cells(results, x, None, metric, goal[1])
        met = sorted(float(k[0]) for k, (_, meets, _) in cells.items() if meets)
        if met:
            ax.axvline(met[0], ls=":", color="k", lw=1.5, label=f"least meeting it: {met[0]:g}")
    ax.set_xlabel(x)
    ax.set_ylabel(metric + _unit(metric))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")


def _heatmap(
    fig: Figure, ax: Axes, results: SweepResults, x: str, y: str, metric: str, goal: Any
) -> None:
    """Two parameters: the worst metric over the references per cell, the boundary."""
    cells = _cells(results, x, y, metric, goal[1] if goal else None)
    xs = sorted({k[0] for k in cells})
    ys = sorted({k[1] for k in cells})
    grid = np.full((len(ys), len(xs)), np.nan)
    for (vx, vy), (value, _, _) in cells.items():
        if value is not None:
            grid[ys.index(vy), xs.index(vx)] = value
    from matplotlib.colors import LogNorm, Normalize

    values = grid[np.isfinite(grid)]
    wide = values.size and values.min() > 0 and values.max() > 10 * values.min()
    norm = LogNorm() if wide else Normalize()  # a log scale where the values span decades
    mesh = ax.pcolormesh(
        np.arange(len(xs) + 1) - 0.5,
        np.arange(len(ys) + 1) - 0.5,
        np.ma.masked_invalid(grid),
        cmap="viridis",
        norm=norm,
        shading="flat",
    )
    bar = fig.colorbar(mesh, ax=ax, label=f"{metric}{_unit(metric)}, worst over the references")
    if goal is not None:
        bar.ax.axhline(goal[2], color="red", lw=2)  # the target's bound on the scale
    for (vx, vy), (value, _, bad) in cells.items():
        i, j = xs.index(vx), ys.index(vy)
        if bad:
            ax.plot(i, j, "x", color="red", ms=8, mew=2)
        elif value is not None and len(cells) <= ANNOTATED and len(xs) <= ANNOTATED_COLUMNS:
            light = float(np.asarray(mesh.norm(np.array([value])))[0]) > 0.6  # viridis: bright top
            ax.text(
                i,
                j,
                f"{value:.3g}",
                ha="center",
                va="center",
                fontsize="x-small",
                color="k" if light else "w",
            )
    if goal is not None:
        _boundary(ax, cells, xs, ys)
    ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs], rotation=45, fontsize="small")
    ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys], fontsize="small")
    ax.set_xlabel(x)
    ax.set_ylabel(y)


def _boundary(ax: Axes, cells: dict[tuple[Any, Any], Any], xs: list[Any], ys: list[Any]) -> None:
    """The target's boundary: per row, a line on the left edge of the least x that meets the
    target on every reference, the rows' edges joined (a staircase); a row where nothing meets
    it ends the line at the right edge."""
    edges = []
    for vy in ys:
        met = [i for i, vx in enumerate(xs) if cells.get((vx, vy), (None, False, False))[1]]
        edges.append((met[0] if met else len(xs)) - 0.5)
    px, py = [], []
    for j, e in enumerate(edges):
        px += [e, e]
        py += [j - 0.5, j + 0.5]
    ax.plot(px, py, color="red", lw=2.5, label="least value meeting the target")
    ax.legend(loc="upper right", fontsize="small", framealpha=0.8)


def sweep_figure(results: SweepResults, title: str) -> Figure:
    """The figure of a sweep's results (one or two swept parameters).

    Raises:
        PlanError: more than two swept parameters, or no row.
    """
    params = results.parameters
    if not results.rows:
        raise PlanError("no rows to draw; run the sweep first", source=results.path)
    if len(params) not in (1, 2):
        raise PlanError(
            f"a sweep figure takes one or two swept parameters; this sweep varies "
            f"{len(params)} ({', '.join(params)}): sweep fewer, or draw a slice of its rows",
            source=results.path,
        )
    goal = _target(results)
    metric = goal[0] if goal else "max_position_error"
    along = results.meta.get("along")
    x = along if along in params else params[0]
    plt = _pyplot()
    made = plt.subplots(1, 1, figsize=SWEEP_SIZE, dpi=DPI)
    fig, ax = cast("Figure", made[0]), made[1]
    if len(params) == 1:
        _line(ax, results, x, metric, goal)
    else:
        y = next(p for p in params if p != x)
        _heatmap(fig, ax, results, x, y, metric, goal)
    what = f"{metric}" if goal is None else f"target {results.target}"
    ax.set_title(f"{len(results.rows)} rows; {what}", fontsize="small")
    fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    return fig
