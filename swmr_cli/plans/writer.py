"""Plan files: the CSV and JSON writers, streamed to a temporary file renamed at the end."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import shutil
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, TextIO, cast

import numpy as np

from ..closed_loop import Rows, Simulation
from ..errors import OutputError
from ..outputs import STDOUT, _rename_all, _Temp, _write_error, atomic_write, is_stdout
from ..planformat import PLAN_VERSION, PREDICTION_COLUMNS, VERSION_KEY, plan_columns

#: The module forces of a block of rows, shape (n, N, 2) [N] (see :func:`.forces.force_columns`).
Forces = Callable[[Rows], np.ndarray]


def _numbers(rows: Rows, forces: Forces | None = None) -> list[list[float]]:
    """The float columns t .. ref_psi of every row, as Python floats."""
    wheels = np.stack([rows.angles, rows.speeds, rows.rates], axis=2).reshape(rows.n, -1)
    parts = [rows.t, rows.poses, rows.nu, wheels]
    if forces is not None:
        parts.append(forces(rows).reshape(rows.n, -1))
    out: list[list[float]] = np.column_stack([*parts, rows.reference]).tolist()
    return out


def plan_rows(rows: Rows | Simulation, forces: Forces | None = None) -> list[list[object]]:
    """Rows of the plan CSV (floats kept at full precision, so an audit sees what was planned)."""
    b = rows.rows() if isinstance(rows, Simulation) else rows
    out: list[list[object]] = []
    for i, numbers in enumerate(_numbers(b, forces)):
        row: list[object] = [b.k0 + i, *map(repr, numbers)]
        row += [int(b.iterations[i]), repr(float(b.solve_ms[i])), int(b.over_budget[i])]
        row.append(repr(float(b.cost[i])))
        row.append(b.status[i])
        out.append(row)
    return out


def _json_rows(b: Rows, forces: Forces | None = None) -> list[list[object]]:
    """Rows of the JSON plan (numbers as JSON numbers)."""
    return [
        [
            b.k0 + i,
            *numbers,
            int(b.iterations[i]),
            float(b.solve_ms[i]),
            int(b.over_budget[i]),
            float(b.cost[i]),
            b.status[i],
        ]
        for i, numbers in enumerate(_numbers(b, forces))
    ]


class _PlanStream:
    """The plan document written to text handles as blocks of rows arrive.

    CSV: the plan to ``main``, the predictions (``k,j,t,vx,vy,omega``) to ``side``. JSON:
    ``{"swmr_plan": 1, "columns": [...], "rows": [...], "predictions": [...], "header": {...}}``
    with the rows to ``main`` and the predictions to ``side`` (a spool copied after the rows),
    so that the header, whose summary is known only at the end, comes last.
    """

    def __init__(
        self,
        main: TextIO,
        side: TextIO | None,
        json_format: bool,
        wheel_names: Sequence[str],
        forces: Forces | None = None,
    ):
        self.main = main
        self.forces = forces
        self.side = side
        self.json = json_format
        self.rows_written = 0
        self.steps_written = 0
        self._t_prev = np.nan  # t of the previous row (predictions are planned at t_(k-1))
        self._dt = np.nan  # t_1 - t_0: the predictions' spacing
        cols = plan_columns(wheel_names, forces is not None)
        if self.json:
            head = f'{{"{VERSION_KEY}": {PLAN_VERSION},\n "columns": '
            main.write(head + json.dumps(cols) + ',\n "rows": [\n')
        else:
            self._csv = csv.writer(main, lineterminator="\n")
            self._csv.writerow(cols)
            if side is not None:
                self._side_csv = csv.writer(side, lineterminator="\n")
                self._side_csv.writerow(PREDICTION_COLUMNS)

    def write(self, b: Rows) -> None:
        """Append a block of rows (and, with a side handle, their predictions)."""
        if b.n == 0:
            return
        if self.json:
            lines = [json.dumps(r, allow_nan=False) for r in _json_rows(b, self.forces)]
            lead = ",\n" if self.rows_written else ""
            self.main.write(lead + ",\n".join(lines))
        else:
            self._csv.writerows(plan_rows(b, self.forces))
        self.rows_written += b.n
        if self.side is not None:
            self._predictions(b)

    def _predictions(self, b: Rows) -> None:
        assert self.side is not None
        t = np.concatenate([[self._t_prev], b.t])  # t[i] is the t of row b.k0 + i - 1
        for i in range(b.n):
            if b.k0 + i == 0:
                continue
            if b.k0 + i == 1:
                self._dt = float(b.t[i] - t[i])
            step = b.k0 + i - 1  # the step at t_(k-1) planned this row's nu^k ... nu^(k+K-1)
            pred = b.predictions[i]
            if self.json:
                lead = ",\n" if self.steps_written else ""
                self.side.write(lead + json.dumps(pred.tolist(), allow_nan=False))
            else:
                for j in range(pred.shape[0]):
                    at = t[i] + (j + 1) * self._dt
                    self._side_csv.writerow(
                        [step, j + 1, repr(float(at)), *(repr(float(v)) for v in pred[j])]
                    )
            self.steps_written += 1
        self._t_prev = float(b.t[-1])

    def finish(self, header: dict[str, Any] | None) -> None:
        """Close the JSON document: predictions (if any) and the header."""
        if not self.json:
            return
        self.main.write("\n ]")
        if self.side is not None:
            self.main.write(',\n "predictions": [\n')
            self.side.seek(0)
            shutil.copyfileobj(self.side, self.main)
            self.main.write("\n ]")
        text = json.dumps({} if header is None else header, indent=1, allow_nan=False)
        self.main.write(',\n "header": ' + text.replace("\n", "\n ") + "\n}\n")


class PlanWriter:
    """Streams a plan to a temporary file next to its target, renamed into place on
    :meth:`commit`; on an error (or without a commit) no target is touched.

    Use as a context manager::

        with PlanWriter(path, names, json_format=False, predictions=True) as w:
            for block in blocks(closed_loop(...), 512, K):
                w.write(block)
            w.commit()

    Args:
        path: The plan file.
        wheel_names: Wheel names in column order.
        json_format: Write the JSON plan format instead of CSV.
        predictions: Also write every step's planned horizon (JSON: in the document; CSV:
            to :func:`predictions_path`).
        replace_read_only: Replace a target whose mode has no write bit (else refused).
        forces: The module force columns of each block of rows (layouts with
            ``module_force``, :func:`.forces.force_columns`), or None (no such columns).
    """

    def __init__(
        self,
        path: str | Path,
        wheel_names: Sequence[str],
        json_format: bool = False,
        predictions: bool = False,
        replace_read_only: bool = False,
        forces: Forces | None = None,
    ):
        self.path = Path(path)
        self.forces = forces
        self.wheel_names = list(wheel_names)
        self.json_format = json_format
        self.predictions = predictions
        self.replace_read_only = replace_read_only
        self._temps: list[_Temp] = []
        self._handles: list[TextIO] = []
        self._stream: _PlanStream | None = None

    def __enter__(self) -> PlanWriter:
        if is_stdout(self.path) and self.predictions and not self.json_format:
            raise OutputError(
                "standard output holds one file; a CSV plan's predictions need -o PLAN.csv",
                source=STDOUT,
                field="--predictions",
            )
        try:
            main = self._open(self.path)
            side: TextIO | None = None
            if self.predictions and self.json_format:
                side = self._spool()
            elif self.predictions:
                side = self._open(predictions_path(self.path))
            self._stream = _PlanStream(main, side, self.json_format, self.wheel_names, self.forces)
        except OSError as err:  # writing the header (a full disk); __exit__ would not run
            self.__exit__(None, None, None)
            raise _write_error(err, self.path) from None
        except BaseException:  # __exit__ does not run when __enter__ fails
            self.__exit__(None, None, None)
            raise
        return self

    def _open(self, path: Path) -> TextIO:
        if is_stdout(path):  # streamed as it comes: no temporary file, nothing to rename
            return sys.stdout
        tmp = _Temp(path, replace_read_only=self.replace_read_only)
        self._temps.append(tmp)
        handle = cast(TextIO, tmp.handle)  # opened in text mode (binary=False)
        self._handles.append(handle)
        return handle

    def _spool(self) -> TextIO:
        try:  # closed by __exit__ or commit, like the temporary files
            fh = tempfile.TemporaryFile(  # noqa: SIM115
                "w+", encoding="utf-8", newline="", dir=self.path.parent or "."
            )
        except OSError as err:
            where = str(self.path)
            raise OutputError(f"cannot write there: {err.strerror}", source=where) from None
        self._handles.append(fh)
        return fh

    def write(self, rows: Rows) -> None:
        """Append a block of rows."""
        assert self._stream is not None, "use PlanWriter as a context manager"
        try:
            self._stream.write(rows)
        except OSError as err:
            raise _write_error(err, self.path) from None
        except ValueError as err:  # json's allow_nan=False: a plan never holds NaN or inf
            raise OutputError(f"cannot write: {err}", source=str(self.path)) from None

    @property
    def rows_written(self) -> int:
        """Rows written so far."""
        return 0 if self._stream is None else self._stream.rows_written

    def commit(self, header: dict[str, Any] | None = None) -> None:
        """Finish the document (JSON: with ``header`` last) and rename every file into place."""
        assert self._stream is not None, "use PlanWriter as a context manager"
        try:
            self._stream.finish(header)
            for fh in self._handles:
                fh.close()
            if is_stdout(self.path):
                sys.stdout.flush()
        except OSError as err:
            raise _write_error(err, self.path) from None
        except ValueError as err:  # json's allow_nan=False: a plan never holds NaN or inf
            raise OutputError(f"cannot write: {err}", source=str(self.path)) from None
        _rename_all(self._temps)
        self._temps = []

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        for fh in self._handles:
            with contextlib.suppress(OSError):  # a full disk while flushing: discarded below
                fh.close()
        for tmp in self._temps:  # not committed: leave every target as it was
            tmp.discard()
        self._temps = []


def plan_csv(sim: Simulation, wheel_names: Sequence[str]) -> str:
    """A simulation as plan CSV text (the contract of ``swmr plan``)."""
    buf = io.StringIO()
    _PlanStream(buf, None, False, wheel_names).write(sim.rows())
    return buf.getvalue()


def write_plan_csv(path: str | Path, sim: Simulation, wheel_names: Sequence[str]) -> None:
    """Write a simulation as a plan CSV, atomically."""
    atomic_write(path, plan_csv(sim, wheel_names))


def plan_json(
    sim: Simulation,
    wheel_names: Sequence[str],
    header: dict[str, object],
    predictions: bool = False,
) -> str:
    """The plan as JSON: the CSV contract's columns and rows, with a header object.

    Format: ``{"swmr_plan": 1, "columns": [...], "rows": [[...], ...], "header": {...}}`` and,
    with ``predictions``, ``"predictions"``: per step the planned nu^1..nu^K, shape (T, K, 3),
    before the header (keys may come in any order; readers look them up by name).
    """
    buf = io.StringIO()
    side = io.StringIO() if predictions else None
    stream = _PlanStream(buf, side, True, wheel_names)
    stream.write(sim.rows())
    stream.finish(header)
    return buf.getvalue()


def predictions_csv(sim: Simulation) -> str:
    """Every step's predicted horizon: ``k,j,t,vx,vy,omega`` (planned at t_k for t_k + j*tau)."""
    main, side = io.StringIO(), io.StringIO()
    _PlanStream(main, side, False, []).write(sim.rows())
    return side.getvalue()


def predictions_path(plan_path: str | Path) -> Path:
    """Where ``--predictions`` writes next to a CSV plan: ``NAME.predictions.csv``."""
    p = Path(plan_path)
    return p.with_name(p.stem + ".predictions.csv")
