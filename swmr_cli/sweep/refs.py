"""A sweep's references: CSV files, Choreo ``.traj`` files and ``swmr ref`` generators, read
once by the client and shipped to the workers as data (a cluster's workers need not see the
client's files), each resampled on a point's own tau there."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, ReferenceFileError, SwmrError
from ..interop.choreo.traj import ChoreoTrajectory, read_traj, traj_reference
from ..references.generators import ALIASES, generate
from ..references.samples import load_rows, resample
from ..terms import Array


@dataclass(frozen=True)
class Reference:
    """One reference of a sweep.

    Attributes:
        name: Its name in the results (the path as written, a generator's call, or ``name``).
        rows: Its (t, x, y, psi) rows as read or generated [s, m, m, rad], or None for a
            ``.traj``.
        traj: The Choreo trajectory of a ``.traj``, or None.
        digest: A hash of its content (what the resume key holds: an edited file plans again).
    """

    name: str
    rows: Array | None
    traj: ChoreoTrajectory | None
    digest: str

    def samples(self, tau: float) -> Array:
        """The reference on the planner's grid of step ``tau`` [s], rows (t, x, y, psi).

        Raises:
            ReferenceFileError: more steps than a run may take, or shorter than one step.
        """
        try:
            if self.traj is not None:
                samples = traj_reference(self.traj, tau)
            else:
                assert self.rows is not None
                samples = resample(self.rows, tau)
        except ReferenceFileError as e:
            e.source = e.source or self.name
            raise
        if samples.shape[0] < 2:
            raise ReferenceFileError(
                f"shorter than one planner.tau ({tau:g} s); give a longer reference",
                source=self.name,
            )
        return samples


def _digest(kind: str, data: Array) -> str:
    h = hashlib.sha256(kind.encode())
    h.update(np.ascontiguousarray(data, dtype=float).tobytes())
    return h.hexdigest()


def _file(path: Path, name: str, notes: list[str]) -> Reference:
    if path.suffix.lower() == ".traj":
        traj = read_traj(path, ReferenceFileError)
        return Reference(name, None, traj, _digest("traj", traj.samples))
    rows = load_rows(path, True, notes)
    return Reference(name, rows, None, _digest("rows", rows))


def _call(generator: str, options: dict[str, Any]) -> str:
    """A generator reference's default name: ``line(length=2, duration=1)``."""
    args = ", ".join(f"{k}={v}" for k, v in options.items())
    return f"{generator}({args})" if args else generator


def load_reference(entry: Any, index: int, folder: Path, notes: list[str]) -> Reference:
    """One entry of ``references``: a path (CSV or ``.traj``, relative to the sweep file) or
    a table ``{ generator = "line", length = 1.0, ... }`` or ``{ file = "...", name = "..." }``.

    Raises:
        ConfigError: naming ``references[i]`` (a bad table, a generator option).
        ReferenceFileError: the file's own problem, naming the file.
    """
    field = f"references[{index}]"
    if isinstance(entry, str):
        entry = {"file": entry}
    if not isinstance(entry, dict):
        raise ConfigError(
            'must be a file path or a table such as { generator = "line" }', field=field
        )
    options = dict(entry)
    name, file, generator = (
        options.pop("name", None),
        options.pop("file", None),
        options.pop("generator", None),
    )
    if (file is None) == (generator is None):
        raise ConfigError("give either file or generator", field=field)
    if name is not None and not isinstance(name, str):
        raise ConfigError("must be a string", field=f"{field}.name")
    if file is not None:
        if not isinstance(file, str):
            raise ConfigError("must be a path (a string)", field=f"{field}.file")
        if options:
            raise ConfigError(
                f"unknown key {next(iter(options))!r} for a file; a file takes only name",
                field=field,
            )
        return _file(folder / file, name or file, notes)
    if not isinstance(generator, str):
        raise ConfigError("must be a generator's name (a string)", field=f"{field}.generator")
    try:
        rows = generate(generator, **options)
    except SwmrError as e:
        where = "generator" if e.field == "NAME" else e.field
        raise ConfigError(e.message, field=f"{field}.{where}" if where else field) from None
    label = name or _call(ALIASES.get(generator, generator), options)
    return Reference(label, rows, None, _digest("rows", rows))
