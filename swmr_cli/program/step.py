"""The numbers of one control period that stay fixed over its iterations."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from .. import motion
from ..errors import PluginError
from ..expressions import Horizon
from ..model.build import Model
from ..terms import Array, ConstraintTerm
from .plugin_blocks import Block, VaryingBlock, cost_squares, term_blocks
from .structure import Matrix, Structure


@dataclass(frozen=True)
class StepData:
    """Numbers of one control period that stay fixed over its iterations.

    Attributes:
        A_data: Values of A in CSC order.
        b: b with everything but the contracted balls filled.
        q: Linear cost of g (the proximal term's is added per iteration).
        cost_map: The cost squares' M stacked (the structure's, unless a term builds new
            matrices every step).
        cost_c: Their constants, stacked.
        cost_w: Their weights, stacked: g(x) = sum cost_w * (cost_map x + cost_c)^2.
        horizon: The handles this step was built on.
        move: The motion model's step map, transposed, so that a row velocity times it is a
            pose step (eq. 19).
        e_offset: xi(t_0) - xi_r^k for k = 1..K, shape (K, 3).
        x_stop: The decision vector of stopping now (nu^1..nu^K = 0), as :func:`decision_vector`
            gives it: the robot stays where nu^0 takes it, shape (6K,).
    """

    A_data: Array
    b: Array
    q: Array
    cost_map: Matrix
    cost_c: Array
    cost_w: Array
    horizon: Horizon
    move: Array
    e_offset: Array
    x_stop: Array


def step_directions_rows(model: Model, s: Structure, directions: Array) -> Array:
    """Coefficients of the step-1 half-planes (R_j d_n)' H_n nu^1 >= 0, shape (2N, 3)."""
    # (R_j d)' H = d' (R_j' H): one batched product with the precomputed R_j' H_n
    d = np.concatenate([directions, directions])[:, None, :]  # (2N, 1, 2)
    return np.asarray((d @ s.step1_maps)[:, 0, :])


def with_headings(model: Model, s: Structure, step: StepData, directions: Array) -> StepData:
    """``step`` with other step-1 headings: only the half-plane rows of A change."""
    A_data = step.A_data.copy()
    A_data[s.step1_pos] = -step_directions_rows(model, s, directions)
    return replace(step, A_data=A_data)


def _write(
    model: Model,
    s: Structure,
    t: int,
    metas: tuple[VaryingBlock, ...],
    blocks: list[Block],
    A_data: Array,
    b: Array,
) -> None:
    """Term ``t``'s blocks written into A's values and b (in place), in its compiled pattern.

    A block made of the triplets written last (the same arrays, from the structure's memo:
    :attr:`.structure.Structure.write_memo`) takes the positions found then."""
    if len(blocks) != len(metas):
        raise model.blame("constraint", t, "changed its number of cone blocks")
    for meta in metas:
        blk = blocks[meta.index]
        if blk.b.size != meta.b_size:
            raise model.blame("constraint", t, "changed its sparsity between steps")
        key = (t, meta.index)
        seen = s.write_memo.get(key)
        if seen is not None and seen[0] is blk.rows and seen[1] is blk.cols:
            at = seen[2]  # the same (read-only) triplets: the same places
        else:
            new = (meta.row0 + blk.rows) * s.n + blk.cols
            at = np.minimum(np.searchsorted(meta.keys, new), meta.keys.size - 1)
            if np.any(meta.keys[at] != new):
                raise model.blame("constraint", t, "changed its sparsity between steps")
            if not (blk.rows.flags.writeable or blk.cols.flags.writeable):  # the memo's
                s.write_memo[key] = (blk.rows, blk.cols, at)
        A_data[meta.positions] = 0.0  # entries this state leaves out are zeros
        A_data[meta.positions[at]] = blk.vals
        b[meta.row0 : meta.row0 + meta.b_size] = blk.b


def iterate_hooks(model: Model, s: Structure) -> tuple[tuple[int, tuple[VaryingBlock, ...]], ...]:
    """The time-varying constraint terms with an ``about`` hook (a set about the iterate) and
    where their blocks live; empty for a model without one."""
    return tuple(
        (t, metas)
        for t, metas in s.varying
        if type(model.constraints[t]).about is not ConstraintTerm.about
    )


def about_iterate(
    model: Model,
    s: Structure,
    step: StepData,
    hooks: tuple[tuple[int, tuple[VaryingBlock, ...]], ...],
    nu_hat: Array,
    A_data: Array,
    b: Array,
) -> None:
    """The ``hooks`` terms' blocks about the iterate ``nu_hat`` written into A's values and b
    (in place); a term whose hook returns None gets its period's blocks (``step``'s)."""
    for t, metas in hooks:
        blocks = term_blocks(model, t, step.horizon, nu_hat)
        if blocks:
            _write(model, s, t, metas, blocks, A_data, b)
            continue
        for meta in metas:  # A_data may hold an earlier iteration's blocks
            A_data[meta.positions] = step.A_data[meta.positions]
            rows = slice(meta.row0, meta.row0 + meta.b_size)
            b[rows] = step.b[rows]


def build_step(model: Model, s: Structure, h: Horizon, directions: Array) -> StepData:
    """Numbers of one control period.

    Args:
        model: The planner model.
        s: The structure for this horizon.
        h: Handles with this period's nu^0, pose and reference window.
        directions: Unit heading of each wheel for the step-1 half-planes (its held angle,
            signed by its roll direction), shape (N, 2).
    """
    K, tau = model.K, model.tau
    psi0 = float(h.pose0[2])
    move = motion.step_map(psi0, tau)  # nu^(k-1) moves the predicted pose by move @ nu^(k-1)
    A_data = s.A.data.copy()
    if K > 1:
        A_data[s.rot_pos] = -move[:2, :2].ravel()
    A_data[s.step1_pos] = -step_directions_rows(model, s, directions)
    b = s.b_const.copy()
    ref = h.reference
    b[: 3 * K] = (ref[:-1] - ref[1:]).ravel()
    # the first move is nu^0's, known: the exact prediction takes the plant's own
    plant = model.plant if model.prediction == "exact" else "euler"
    first = motion.displacement(psi0, h.nu0, tau, plant)
    b[:3] = h.pose0 - ref[1]
    b[:3] += first
    for t, metas in s.varying:
        _write(model, s, t, metas, term_blocks(model, t, h, memo=s.block_memo), A_data, b)
    squares = cost_squares(model, h)
    if len(squares) != len(s.cost_matrices):
        raise PluginError("a cost term changed its number of squares between steps")
    same = True
    for sq, M, W in zip(squares, s.cost_matrices, s.cost_weights, strict=True):
        if sq.weights is not W and not np.array_equal(sq.weights, W):
            raise PluginError(
                "a cost term changed its weights between steps (P is compiled once per horizon); "
                "keep the weights fixed and move what changes into the constant"
            )
        same = same and sq.expr.M is M
    consts = [sq.expr.c for sq in squares]
    cost_c = np.concatenate(consts) if consts else np.zeros(0)
    if same:
        cost_map = s.cost_map
        q = s.q_map @ cost_c
    else:  # a cost term that builds new matrices every step: correct, only slower
        cost_map = sp.vstack([sq.expr.M for sq in squares], format="csr")
        q = 2.0 * (cost_map.T @ (s.cost_w * cost_c))
    x_stop = np.zeros(s.n)
    x_stop[3 * K :] = ((h.pose0 - ref[1:]) + first).ravel()
    return StepData(
        A_data,
        b,
        q,
        cost_map,
        cost_c,
        s.cost_w,
        h,
        move.T.copy(),
        h.pose0 - h.reference[1:],
        x_stop,
    )
