"""The constraint and cost terms' blocks as the program takes them: checked against the plugin
contract, their pattern kept fixed across periods."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import Inputs, PluginError, plugin_call
from ..expressions import Cone, Horizon, Square
from ..model.build import Model
from ..terms import Array, CostTerm


@dataclass(frozen=True)
class Block:
    """Rows of one plugin cone block, as COO triplets of A and the b vector."""

    kind: str
    dim: int
    rows: np.ndarray
    cols: np.ndarray
    vals: Array
    b: Array


@dataclass(frozen=True)
class VaryingBlock:
    """Where a time-varying term's block lives, to refresh it every period.

    Attributes:
        index: Block index in the term's ``cones()`` list.
        row0: First constraint row.
        b_size: Rows of the block.
        keys: Sorted ``row * n + col`` of its compiled pattern.
        positions: Matching positions in ``A.data``.
    """

    index: int
    row0: int
    b_size: int
    keys: np.ndarray
    positions: np.ndarray


@dataclass(frozen=True)
class _Seen:
    """A cone block's matrix as a term returned it last, and its COO triplets: a term that
    keeps its matrix and refreshes only the constant (most time-varying ones) returns the
    same object every period, and converting it again costs more than the rest of its block.

    Attributes:
        M: The matrix object (kept, so that its id is not reused).
        parts: Copies of what it held then (CSR data, indices, indptr; or the dense array):
            a matrix changed in place since is converted again.
        rows, cols, vals: Its COO triplets (read-only), ``vals`` negated as :class:`Block`
            holds them.
    """

    M: object
    parts: tuple[np.ndarray, ...]
    rows: np.ndarray
    cols: np.ndarray
    vals: Array


#: Memo of :func:`_blocks`: (term index, block index) -> the block's matrix seen last.
Memo = dict[tuple[int, int], _Seen]


def _matrix_parts(M: object) -> tuple[np.ndarray, ...] | None:
    """The arrays that make up a CSR or dense matrix (None for another kind: not memoised)."""
    if isinstance(M, sp.csr_array | sp.csr_matrix):
        return (M.data, M.indices, M.indptr)
    if isinstance(M, np.ndarray):
        return (M,)
    return None


def _unchanged(seen: _Seen, M: object) -> bool:
    """``M`` is the matrix ``seen`` holds, with the same entries."""
    if M is not seen.M:
        return False
    parts = _matrix_parts(M)
    return parts is not None and all(
        a.shape == b.shape and np.array_equal(a, b) for a, b in zip(parts, seen.parts, strict=True)
    )


def _coo(
    M: object, key: tuple[int, int] | None, memo: Memo | None
) -> tuple[Array, Array, Array] | None:
    """(rows, cols, -values) of ``M``, from the memo when it holds ``M`` unchanged; a new
    conversion is checked finite (one sum: finite only if every entry is; None if not) and
    memoised."""
    if memo is not None and key is not None:
        seen = memo.get(key)
        if seen is not None and _unchanged(seen, M):
            return seen.rows, seen.cols, seen.vals
    coo = sp.coo_array(M)
    if not math.isfinite(float(coo.data.sum())):
        return None
    rows, cols, vals = coo.row, coo.col, -coo.data
    parts = _matrix_parts(M)
    if memo is not None and key is not None and parts is not None:
        # own copies (a CSR's COO shares its column indices with M), read-only: shared by
        # every block made from the memo
        rows, cols = rows.copy(), cols.copy()
        for a in (rows, cols, vals):
            a.flags.writeable = False
        memo[key] = _Seen(M, tuple(np.array(a, copy=True) for a in parts), rows, cols, vals)
    return rows, cols, vals


def _blocks(
    cones: list[Cone] | tuple[Cone, ...], n: int, term: int | None = None, memo: Memo | None = None
) -> list[Block]:
    """The cones a term returned as COO blocks, checked: a Cone each, written on the whole
    decision vector (n columns), its rows and constant agreeing, every number finite.

    Args:
        term: The term's index, the memo's key with the block's (with ``memo``).
        memo: Matrices seen before (see :class:`_Seen`), updated; None converts every one.
    """
    out = []
    for j, cone in enumerate(cones):
        if not isinstance(cone, Cone):
            raise PluginError(f"returned {type(cone).__name__} from cones(), not a Cone")
        M, c = cone.expr.M, np.asarray(cone.expr.c, dtype=float)
        if getattr(M, "ndim", 0) != 2 or M.shape[1] != n:
            raise PluginError(
                f"returned cone {j} with a matrix of shape {getattr(M, 'shape', '?')} from "
                f"cones(); it must have {n} columns (write it on the handles of h)"
            )
        if c.shape != (M.shape[0],):
            raise PluginError(
                f"returned cone {j} with {M.shape[0]} rows but a constant of shape {c.shape}"
            )
        triplets = _coo(M, None if term is None else (term, j), memo)
        bad = "M" if triplets is None else None if math.isfinite(float(c.sum())) else "c"
        if bad is not None or triplets is None:
            raise PluginError(
                f"returned cone {j} with a NaN or infinite entry in its {bad} from cones()"
            )
        out.append(Block(cone.kind, cone.dim, *triplets, c.copy()))
    return out


def checked_term_blocks(model: Model, h: Horizon) -> list[list[Block]]:
    """Every constraint term's blocks at ``h``, checked against the plugin contract: a term
    that claims ``time_varying = False`` must give the same blocks at another state, and a
    time-varying one the same kinds, its pattern grown to the union of both states' (so that
    an entry that is 0 by coincidence at one state keeps its place for ``update``)."""
    blocks = [term_blocks(model, t, h) for t in range(len(model.constraints))]
    other = _perturbed(h)
    _check_invariance(model, other, blocks)
    for t, term in enumerate(model.constraints):
        if term.time_varying:
            theirs = term_blocks(model, t, other)
            if [b.kind for b in theirs] != [b.kind for b in blocks[t]]:
                raise model.blame("constraint", t, "changes its cone blocks with the state")
            blocks[t] = [_union(a, b) for a, b in zip(blocks[t], theirs, strict=True)]
    return blocks


def varying_layouts(
    model: Model,
    placed: dict[int, list[tuple[int, int, int, int, int, Block]]],
    csc_pos: np.ndarray,
    n: int,
) -> tuple[tuple[int, tuple[VaryingBlock, ...]], ...]:
    """Where each time-varying term's blocks live in the compiled program, to refresh them
    every period (see :class:`VaryingBlock`).

    Args:
        placed: Per term, (block index, first row, first assembly position, entries, rows,
            block), as the row assembler placed them.
        csc_pos: Assembly position -> position in ``A.data``.
        n: Columns of A.
    """
    out = []
    for t, term in enumerate(model.constraints):
        if not term.time_varying:
            continue
        metas = []
        for j, row0, coo0, ncoo, bsize, blk in placed.get(t, ()):
            keys = (row0 + blk.rows) * n + blk.cols
            order = np.argsort(keys)
            pos = csc_pos[np.arange(coo0, coo0 + ncoo)]
            metas.append(VaryingBlock(j, row0, bsize, keys[order], pos[order]))
        out.append((t, tuple(metas)))
    return tuple(out)


def _perturbed(h: Horizon) -> Horizon:
    """The same horizon at another, generic state (no entry that is 0 by coincidence)."""
    rng = np.random.default_rng(0)
    return Horizon(
        h.K,
        h.tau,
        h.positions,
        h.nu0 + rng.normal(size=3),
        h.pose0 + rng.normal(size=3),
        h.reference + rng.normal(size=h.reference.shape),
        None if h.turn_rates is None else h.turn_rates + rng.normal(size=h.turn_rates.shape),
        h.plant,
    )


def _union(mine: Block, theirs: Block) -> Block:
    """``mine`` with the sparsity pattern grown to include ``theirs`` (new entries are 0).

    A time-varying term's entries may be exactly 0 at one state (scipy then drops them) and not
    at another; compiling the union keeps the pattern fixed for Clarabel's ``update``.
    """
    width = int(max(mine.cols.max(initial=0), theirs.cols.max(initial=0))) + 1
    key_m = mine.rows * width + mine.cols
    key_t = theirs.rows * width + theirs.cols
    extra = np.setdiff1d(key_t, key_m)
    if not extra.size:
        return mine
    return Block(
        mine.kind,
        mine.dim,
        np.concatenate([mine.rows, extra // width]),
        np.concatenate([mine.cols, extra % width]),
        np.concatenate([mine.vals, np.zeros(extra.size)]),
        mine.b,
    )


def _check_invariance(model: Model, other: Horizon, blocks: list[list[Block]]) -> None:
    """Fail loudly when a term claims ``time_varying = False`` but its cones move with the state."""
    for t, (term, mine) in enumerate(zip(model.constraints, blocks, strict=True)):
        if term.time_varying:
            continue
        theirs = term_blocks(model, t, other)
        same = len(mine) == len(theirs) and all(
            a.kind == b.kind
            and np.array_equal(a.rows, b.rows)
            and np.array_equal(a.cols, b.cols)
            and np.array_equal(a.vals, b.vals)
            and np.array_equal(a.b, b.b)
            for a, b in zip(mine, theirs, strict=False)
        )
        if not same:
            raise model.blame(
                "constraint",
                t,
                "declares time_varying = False but its cones depend on the state "
                "(set time_varying = True)",
            )


def term_blocks(
    model: Model, t: int, h: Horizon, nu_hat: Array | None = None, memo: Memo | None = None
) -> list[Block]:
    """Constraint term ``t``'s cones at ``h`` as COO blocks, checked (see :func:`_blocks`);
    with ``nu_hat`` its :meth:`~swmr_cli.terms.ConstraintTerm.about` blocks (empty when it
    returns None: its period's blocks stand).

    Args:
        memo: The structure's memo of the cones' matrices (see :class:`_Seen`), for
            ``cones()`` every period; None converts every matrix.
    """
    term = model.constraints[t]
    inputs = Inputs()
    mine = h.guarded(inputs)
    mine_nu = None if nu_hat is None else inputs.give("nu_hat", nu_hat)

    def cones() -> list[Block] | str:
        try:
            if mine_nu is None:
                return _blocks(list(term.cones(mine)), h.n, t, memo)
            got = term.about(mine, mine_nu)
            return [] if got is None else _blocks(list(got), h.n)
        except PluginError as err:  # what _blocks found wrong with the cones returned
            return err.message

    method = "cones()" if nu_hat is None else "about()"
    blocks = plugin_call(cones, model._blamer("constraint", t), method, inputs)
    if isinstance(blocks, str):
        raise model.blame("constraint", t, blocks)
    for b in blocks:
        if b.cols.size and b.cols.max() >= h.n:
            raise model.blame("constraint", t, "wrote outside the decision vector")
    return blocks


def cost_squares(model: Model, h: Horizon) -> tuple[Square, ...]:
    """Squares of every cost term (g is their sum), checked against the contract."""
    out: list[Square] = []
    for i, term in enumerate(model.costs):
        inputs = Inputs()
        mine = h.guarded(inputs)

        def squares(term: CostTerm = term, mine: Horizon = mine) -> list[Square] | None:
            got = list(term.squares(mine))
            ok = all(isinstance(sq, Square) and sq.expr.M.shape[1] == h.n for sq in got)
            return got if ok else None

        got = plugin_call(squares, model._blamer("cost", i), "squares()", inputs)
        if got is None:
            raise model.blame("cost", i, "returned something that is not a Square of h")
        out.extend(got)
    return tuple(out)
