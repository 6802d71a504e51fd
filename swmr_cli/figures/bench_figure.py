"""The bench figure: time per step per method, and metric (21) against iterations."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeGuard, cast

import numpy as np

from ..errors import PlanError
from .canvas import BENCH_SIZE, DPI, _pyplot

if TYPE_CHECKING:  # matplotlib is optional (the ``plot`` extra) and imported on first use
    from matplotlib.figure import Figure


def read_bench(path: Path) -> dict[str, Any] | None:
    """The document of a ``swmr bench`` JSON file, or None for any other file.

    Raises:
        PlanError: a bench file whose ``results`` are not a list of method results.
    """
    if path.suffix.lower() != ".json":
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8-sig"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None  # load_plan reports the problem with its own message
    if not isinstance(doc, dict) or "swmr_bench" not in doc:
        return None
    src = str(path)
    results = doc.get("results")
    if not isinstance(results, list) or not results:
        raise PlanError("results must be a non-empty list", source=src, field="results")
    for i, res in enumerate(results):
        if not isinstance(res, dict) or not isinstance(res.get("method"), str):
            raise PlanError("each result needs a method name", source=src, field=f"results[{i}]")
        for key in ("median_ms", "p90_ms", "max_ms"):
            if not _is_number(res.get(key)):
                raise PlanError(
                    f"{key} must be a number [ms]", source=src, field=f"results[{i}].{key}"
                )
        steps = res.get("step_ms")
        if steps is not None and (
            not isinstance(steps, list) or not steps or not all(_is_number(v) for v in steps)
        ):
            raise PlanError(
                "step_ms must be a non-empty list of numbers [ms]",
                source=src,
                field=f"results[{i}].step_ms",
            )
    return doc


def _is_number(v: object) -> TypeGuard[float]:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _label(res: dict[str, Any]) -> str:
    it = res.get("iterations")
    return res["method"] if it is None else f"{res['method']} ({it} it.)"


def bench_figure(doc: dict[str, Any], title: str) -> Figure:
    """The bench figure: time per step per method as box plots (quartiles and whiskers from
    ``step_ms``; median, p90 and max where a result has no per-step times) and metric (21)
    against iterations. Two axes."""
    plt = _pyplot()
    from matplotlib.cbook import boxplot_stats

    results: list[dict[str, Any]] = doc["results"]
    made = plt.subplots(1, 2, figsize=BENCH_SIZE, dpi=DPI)
    fig, (ax_t, ax_m) = cast("Figure", made[0]), made[1]
    stats = []
    partial = False
    for res in results:
        steps = res.get("step_ms")
        if steps:
            st = boxplot_stats(np.asarray(steps, dtype=float), whis=(0, 100))[0]
            st["fliers"] = np.array([])
        else:
            partial = True
            med, p90, top = (float(res[k]) for k in ("median_ms", "p90_ms", "max_ms"))
            st = {"med": med, "q1": med, "q3": p90, "whislo": med, "whishi": top, "fliers": []}
        st["label"] = _label(res)
        stats.append(st)
    ax_t.bxp(stats, showfliers=False)
    ax_t.set_yscale("log")
    ax_t.set_ylabel("planner time per step [ms]")
    how = "box: quartiles, whiskers: min-max"
    if partial:
        how += "; median-p90 box, max whisker where no step_ms"
    ax_t.set_title(f"time per step ({how})", fontsize="small")
    ax_t.tick_params(axis="x", labelrotation=30)
    ax_t.grid(True, axis="y", alpha=0.3)

    series: dict[str, list[tuple[float, float]]] = {}
    flat: list[tuple[str, float]] = []
    for res in results:
        metric = res.get("metric")
        if not _is_number(metric):
            continue
        it = res.get("iterations")
        if _is_number(it):  # elmpc (1 SQP step) and elmpc2 (2) are one method's series
            family = re.sub(r"\d+$", "", res["method"]) or res["method"]
            series.setdefault(family, []).append((float(it), float(metric)))
        else:
            flat.append((res["method"], float(metric)))
    for method, pts in series.items():
        pts.sort()
        ax_m.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=method)
    for i, (method, metric) in enumerate(flat):
        ax_m.axhline(metric, ls="--", lw=1, color=f"C{(len(series) + i) % 10}", label=method)
    if series:
        ticks = sorted({p[0] for pts in series.values() for p in pts})
        ax_m.set_xticks(ticks)
    ax_m.set_xlabel("iterations")
    ax_m.set_ylabel("metric (21)")
    ax_m.set_title(
        "metric (21) against iterations (dashed: methods without iterations)", fontsize="small"
    )
    if series or flat:
        ax_m.legend(loc="best", fontsize="small")
    ax_m.grid(True, alpha=0.3)
    fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    return fig
