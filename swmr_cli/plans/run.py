"""The closed loop into a plan file: what ``swmr plan`` runs once its inputs are checked.

CSV and JSON plans are streamed block by block (memory does not grow with the plan); a
``.traj`` or ROS document is built from the whole run.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..closed_loop import PlanRow, blocks, closed_loop, collect
from ..errors import SwmrError
from ..figures.summary import PlanFigures, Stops
from ..model.build import Model
from ..model.config import Config
from ..outputs import atomic_write_all
from ..planformat import PlanFormat
from .forces import force_columns
from .formats import interop_text
from .header import plan_header
from .writer import PlanWriter, predictions_csv, predictions_path

#: Rows that ``swmr plan`` writes and summarises at a time (its memory does not grow with T).
PLAN_BLOCK = 256

#: Fills a plan's binding table with what relaxing each limit buys (``--explain``), given the
#: figures and a way to re-plan the same loop with another model.
Explainer = Callable[[dict[str, Any], Callable[[Model], Iterator[PlanRow]]], None]


@dataclass(frozen=True)
class PlanRun:
    """What planning a file produced.

    Attributes:
        figures: The plan's summary (``PlanFigures.result()``).
        accumulated: The accumulator, for the limit most used before the worst error.
        stops: The periods by what their statuses say.
    """

    figures: dict[str, Any]
    accumulated: PlanFigures
    stops: Stops


def plan_rows(
    model: Model,
    samples: np.ndarray,
    start: str,
    sources: tuple[str, str],
    progress: Callable[[int, int], None] | None = None,
    make_planner: Any = None,
    notice: Callable[[str], None] | None = None,
) -> Iterator[PlanRow]:
    """The closed loop's rows; an error names the file it is about: (layout, reference).

    Args:
        notice: Told the warm-up's warning, if any (see :func:`.closed_loop.closed_loop`).
    """
    try:
        rows = closed_loop(
            model, samples, start, progress, make_planner=make_planner, notice=notice
        )
    except SwmrError as e:
        e.source = e.source or (sources[1] if e.field == "--start" else sources[0])
        raise
    return _naming(rows, sources[0])


def _naming(rows: Iterator[PlanRow], layout: str) -> Iterator[PlanRow]:
    """The rows; an error while planning them names the layout."""
    try:
        yield from rows
    except SwmrError as e:
        e.source = e.source or layout
        raise


def write_plan(
    config: Config,
    model: Model,
    samples: np.ndarray,
    start: str,
    sources: tuple[Path, Path],
    output: Path,
    kind: PlanFormat,
    *,
    predictions: bool = False,
    method: str = "proposed",
    interop: dict[str, Any] | None = None,
    progress: Callable[[int, int], None] | None = None,
    make_planner: Any = None,
    explain: Explainer | None = None,
    replace_read_only: bool = False,
    notice: Callable[[str], None] | None = None,
) -> PlanRun:
    """Plan the closed loop along ``samples`` and write it to ``output`` in ``kind``.

    Args:
        sources: (layout, reference) files, for errors and the header.
        interop: A ``.traj`` plan's config block (see :func:`.formats.interop_inputs`).
        explain: Run after the summary and before the header is written (``--explain``).
        notice: Told a warning of the planner's warm-up (a time budget below this
            machine's floor), once, before the first row.

    Raises:
        SwmrError: naming the file it is about; no output file is written then.
    """
    layout, ref = sources
    names = (str(layout), str(ref))
    acc, stops = PlanFigures(model), Stops()

    def again(relaxed: Model) -> Iterator[PlanRow]:
        return plan_rows(relaxed, samples, start, names, make_planner=make_planner)

    rows = plan_rows(model, samples, start, names, progress, make_planner, notice)
    if kind in (PlanFormat.csv, PlanFormat.json):
        json_format = kind is PlanFormat.json
        forces = force_columns(model)
        with PlanWriter(
            output, model.wheel_names, json_format, predictions, replace_read_only, forces
        ) as w:
            for block in blocks(rows, PLAN_BLOCK, model.K):
                w.write(block)
                acc.add(block)
                stops.add(block)
            figures = acc.result()
            if explain is not None:
                explain(figures, again)
            w.commit(plan_header(config, model, start, ref, figures, method))
        return PlanRun(figures, acc, stops)
    sim = collect(rows, model.K)
    acc.add(sim.rows())
    stops.add(sim.rows())
    figures = acc.result()
    if explain is not None:
        explain(figures, again)
    files = [(output, interop_text(kind, config, model, sim, output, interop))]
    if predictions:
        files.append((predictions_path(output), predictions_csv(sim)))
    atomic_write_all(files, replace_read_only)
    return PlanRun(figures, acc, stops)
