"""The memo of the time-varying terms' matrices (``program/plugin_blocks.py``): a matrix a term
keeps between periods is converted once, and one it changed in place is read again (its
new numbers, a NaN, a new pattern), so the memo never hides what a term returned."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import scipy.sparse as sp

import swmr_cli.program.plugin_blocks as plugin_blocks
from swmr_cli.errors import PluginError
from swmr_cli.expressions import Affine, Cone, Horizon
from swmr_cli.model.build import Model
from swmr_cli.program.step import build_step
from swmr_cli.program.structure import Structure, build_structure, horizon_for
from swmr_cli.terms import ConstraintTerm, Evaluation, Trajectory

from .conftest import imoro_variant


class _Kept(ConstraintTerm):
    """vx^k <= 1 + 0.01 |nu0| for every step, on a CSR matrix kept between periods; from its
    fourth call on (after the structure's two and one period's, which fills the memo)
    ``mode`` changes that matrix in place."""

    time_varying = True
    mode = "keep"

    def cones(self, h: Horizon) -> list[Any]:
        st = self.__dict__.setdefault("_st", {"calls": 0})
        st["calls"] += 1
        if "M" not in st:
            K, n = h.K, h.n
            st["M"] = sp.csr_array((-np.ones(K), (np.arange(K), 3 * np.arange(K))), shape=(K, n))
        M = st["M"]
        if st["calls"] > 3:
            if self.mode == "scale":
                M.data *= 0.5
            elif self.mode == "nan":
                M.data[0] = math.nan
            elif self.mode == "pattern":
                M.indices[0] += 1  # vy^1 instead of vx^1
        c = np.full(h.K, 1.0 + 0.01 * float(np.abs(h.nu0).sum()))
        return [Cone("nonneg", Affine(M, c))]

    def evaluate(self, traj: Trajectory) -> list[Evaluation]:
        return [Evaluation("kept", traj.nu[:, 0], 1.0, "m/s")]


def _setup(mode: str) -> tuple[Model, Structure, list[Horizon]]:
    base = imoro_variant([{"type": "wheel_speed", "max": 5.0}])
    cls = type(f"Kept_{mode}", (_Kept,), {"mode": mode})
    term = cls(cls.Options(), base.positions, base.wheel_names)
    model = base.with_settings(constraints=(*base.constraints, term))
    K = model.K
    ref = np.zeros((K + 1, 3))
    ref[:, 0] = np.linspace(0.0, 0.3, K + 1)
    hs = [
        horizon_for(model, np.array([v, 0.0, 0.1]), np.zeros(3), ref, None) for v in (0.0, 0.2, 0.4)
    ]
    return model, build_structure(model, hs[0]), hs


def _fresh(model: Model, s: Structure, h: Horizon, directions: np.ndarray) -> np.ndarray:
    """A_data as a build without the memos gives it (every matrix converted again)."""
    s.block_memo.clear()
    s.write_memo.clear()
    return build_step(model, s, h, directions).A_data


def test_a_kept_matrix_is_converted_once_and_gives_the_same_program(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    model, s, hs = _setup("keep")
    d = np.tile([1.0, 0.0], (model.N, 1))
    first = build_step(model, s, hs[0], d)
    conversions = []
    real = sp.coo_array
    monkeypatch.setattr(plugin_blocks.sp, "coo_array", lambda M: conversions.append(M) or real(M))
    later = [build_step(model, s, h, d) for h in hs[1:]]
    assert conversions == []  # the memo answered for the kept matrix
    monkeypatch.undo()
    for h, step in zip(hs[1:], later, strict=True):
        assert np.array_equal(step.A_data, _fresh(model, s, h, d))
        assert np.array_equal(step.b, build_step(model, s, h, d).b)
    assert np.array_equal(first.A_data, _fresh(model, s, hs[0], d))


def test_a_matrix_changed_in_place_is_read_again() -> None:
    model, s, hs = _setup("scale")
    d = np.tile([1.0, 0.0], (model.N, 1))
    t = len(model.constraints) - 1
    rows = [meta for tt, metas in s.varying if tt == t for meta in metas]
    where = rows[0].positions
    seen = [build_step(model, s, h, d).A_data[where].copy() for h in hs]
    # from the second period on the term halves its kept matrix in place: the program has
    # each period's numbers
    assert np.allclose(seen[1], 0.5 * seen[0]) and np.allclose(seen[2], 0.5 * seen[1])
    assert not np.allclose(seen[0], 0.0)


@pytest.mark.parametrize(
    ("mode", "says"),
    [("nan", "NaN or infinite entry in its M"), ("pattern", "changed its sparsity")],
)
def test_a_kept_matrix_spoiled_in_place_is_refused(mode: str, says: str) -> None:
    model, s, hs = _setup(mode)
    d = np.tile([1.0, 0.0], (model.N, 1))
    with pytest.raises(PluginError, match=says):
        for h in hs:
            build_step(model, s, h, d)
