"""The pattern half of the native backend's private analysis (:mod:`.native`'s, and no
other solver's; :mod:`.native_plan` builds the plan from it): a program's pattern, the core
that stays after a substitution, and the cone blocks with the gathers of A into them.

Index arrays only: nothing here reads the program's numbers, so what it returns depends on
the pattern alone (the plan cache's key).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SolverError
from .base import ConeKind, ConicProgram

IntArray = np.ndarray[Any, np.dtype[np.int64]]
BoolArray = np.ndarray[Any, np.dtype[np.bool_]]


def f64(v: Any) -> Any:
    """A C-contiguous float64 array of ``v`` (no copy when it is one already); None stays."""
    if v is None:
        return None
    return np.ascontiguousarray(v, dtype=np.float64)


def i64(v: Any) -> IntArray:
    """A C-contiguous int64 array of ``v`` (no copy when it is one already)."""
    return np.ascontiguousarray(v, dtype=np.int64)


@dataclass
class Pattern:
    """The program's pattern in the form the analysis reads it."""

    n: int
    m: int
    nnz: int
    rows: IntArray  # row of each A.data entry
    cols: IntArray  # column of each A.data entry
    kind: IntArray  # per row: 0 zero, 1 nonneg, 2 soc
    cone_kinds: list[ConeKind]
    cone_dims: list[int]


def read_pattern(program: ConicProgram, kinds: list[ConeKind], dims: list[int]) -> Pattern:
    """A's pattern with each entry's row, column and row kind (the program's shapes and
    cones already checked by the session)."""
    A = program.A
    m, n = (int(d) for d in A.shape)
    indptr = np.asarray(A.indptr, dtype=np.int64)
    rows = np.asarray(A.indices, dtype=np.int64)
    if rows.size and (np.diff(indptr).min() < 0 or rows.min() < 0 or rows.max() >= m):
        raise SolverError("native: malformed program: A's CSC arrays are inconsistent")
    code = {ConeKind.ZERO: 0, ConeKind.NONNEG: 1, ConeKind.SOC: 2}
    kind = np.repeat(np.array([code[k] for k in kinds], dtype=np.int64), dims)
    cols = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
    return Pattern(n, m, rows.size, rows, cols, kind, kinds, dims)


@dataclass(frozen=True)
class Split:
    """What stays in the core (the problem the iterations solve) and its indices: the
    columns and rows of the substitution are out, every other column is a core variable,
    every other equality row a core equality row, every cone row a core cone row.

    Invariant: a substituted column has no entry in a cone row (the substitution's
    property), so every cone entry has a core column.
    """

    e_cols: IntArray  # substituted columns (none on the full path)
    e_rows: IntArray  # the equality rows that define them
    is_e: BoolArray  # per column: substituted
    is_erow: BoolArray  # per row: one of e_rows
    col_core: IntArray  # program column of each core variable, ascending
    colmap: IntArray  # core variable of each column, -1 if substituted
    row_eq: IntArray  # program row of each core equality row, ascending
    row_cone: IntArray  # program row of each cone row, in program order
    rowmap: IntArray  # core equality row, or cone row in program order, of each row; -1 for e_rows
    ps: int  # substituted variables (= rows)
    nr: int  # core variables
    pe: int  # core equality rows
    mc: int  # cone rows
    nk: int  # KKT indices: variables, then equality duals


def split_core(pt: Pattern, sub: tuple[IntArray, IntArray] | None) -> Split:
    """The core of ``pt`` with the substitution ``sub`` (or none: everything stays)."""
    n, m = pt.n, pt.m
    if sub is not None:
        e_cols, e_rows = sub
    else:
        e_cols = e_rows = np.zeros(0, dtype=np.int64)
    is_e = np.zeros(n, dtype=bool)
    is_e[e_cols] = True
    col_core = np.flatnonzero(~is_e).astype(np.int64)
    nr = col_core.size
    colmap = np.full(n, -1, dtype=np.int64)
    colmap[col_core] = np.arange(nr)
    is_erow = np.zeros(m, dtype=bool)
    is_erow[e_rows] = True
    row_eq = np.flatnonzero((pt.kind == 0) & ~is_erow).astype(np.int64)
    row_cone = np.flatnonzero(pt.kind != 0).astype(np.int64)
    pe, mc = row_eq.size, row_cone.size
    rowmap = np.full(m, -1, dtype=np.int64)
    rowmap[row_eq] = np.arange(pe)
    rowmap[row_cone] = np.arange(mc)
    return Split(
        e_cols, e_rows, is_e, is_erow, col_core, colmap, row_eq, row_cone, rowmap,
        e_cols.size, nr, pe, mc, nr + pe,
    )  # fmt: skip


@dataclass(frozen=True)
class _Units:
    """The cone units (each SOC, and each nonnegative row; zero-dimensional cones dropped)
    in row order, and the entries of A in cone rows."""

    kind: IntArray  # 1 SOC, 0 nonnegative row
    dim: IntArray
    start: IntArray  # first cone row of each unit
    of_row: IntArray  # unit of each cone row
    t0: BoolArray  # per unit: an entry in its first row
    count: IntArray  # core columns of each unit
    keys: IntArray  # per unit: kind, dim, t0, count, its columns ascending, -1 padded
    kc: IntArray  # A.data index of each entry in a cone row
    crow: IntArray  # its cone row, in program order
    ccol: IntArray  # its core column (never -1: substituted columns have no cone row)
    width: int  # the key base of (unit or block, column) pairs


def _units(pt: Pattern, sp: Split) -> _Units:
    """The cone units of ``pt`` with their grouping keys: units with equal keys (kind,
    dimension, column set, and for an SOC whether its first row has entries) share a block."""
    unit_kind, unit_dim = [], []
    for kind, dim in zip(pt.cone_kinds, pt.cone_dims, strict=True):
        if kind is ConeKind.SOC:
            unit_kind.append(1)
            unit_dim.append(dim)
        elif kind is ConeKind.NONNEG:
            unit_kind.extend([0] * dim)
            unit_dim.extend([1] * dim)
    ukind = np.array(unit_kind, dtype=np.int64)
    udim = np.array(unit_dim, dtype=np.int64)
    nunit = ukind.size
    ustart = np.concatenate([[0], np.cumsum(udim)])[:-1].astype(np.int64)
    unit_of_row = np.repeat(np.arange(nunit, dtype=np.int64), udim)
    kc = np.flatnonzero(pt.kind[pt.rows] != 0)
    crow = sp.rowmap[pt.rows[kc]]
    ccol = sp.colmap[pt.cols[kc]]
    width = max(sp.nr, 1)
    ut0 = np.zeros(nunit, dtype=bool)
    ut0[unit_of_row[crow[crow == ustart[unit_of_row[crow]]]]] = True
    upair = np.unique(unit_of_row[crow] * width + ccol)
    pu, pcol = upair // width, upair % width
    ucount = np.bincount(pu, minlength=nunit)
    maxc = int(ucount.max(initial=0))
    keys = np.full((nunit, 4 + maxc), -1, dtype=np.int64)
    keys[:, 0], keys[:, 1], keys[:, 2], keys[:, 3] = ukind, udim, ut0, ucount
    if upair.size:
        upos = np.arange(upair.size) - np.repeat(np.cumsum(ucount) - ucount, ucount)
        keys[pu, 4 + upos] = pcol
    return _Units(ukind, udim, ustart, unit_of_row, ut0, ucount, keys, kc, crow, ccol, width)


def _group(u: _Units) -> tuple[IntArray, IntArray, IntArray]:
    """(block of each unit, units by block then row order, each block's first unit in
    block order): blocks numbered in the order of their first unit."""
    nunit = u.kind.size
    if nunit:
        _, first_unit, group = np.unique(u.keys, axis=0, return_index=True, return_inverse=True)
        group = np.ravel(group)
    else:
        first_unit = group = np.zeros(0, dtype=np.int64)
    rank = np.empty(first_unit.size, dtype=np.int64)
    rank[np.argsort(first_unit, kind="stable")] = np.arange(first_unit.size)
    ublock = rank[group] if nunit else group
    uorder = np.lexsort((np.arange(nunit), ublock))
    return ublock, uorder, np.sort(first_unit)


@dataclass(frozen=True)
class Blocks:
    """The cone blocks: the C code's per-block arrays (in ws_init's order, ``kind`` to
    ``cols``), the cone rows in block order and the gathers of A into the blocks' boxes."""

    kind: IntArray  # 1 SOC, 0 nonnegative rows
    t0: IntArray  # 1: the SOCs' first rows have entries (1 for nonnegative rows); 0: norm balls
    dim: IntArray  # dimension of each unit
    k: IntArray  # units in the block
    row0: IntArray  # the block's first core cone row
    cone0: IntArray  # the block's first SOC (SOCs numbered across blocks)
    coloff: IntArray  # the block's first entry in ``cols``
    valoff: IntArray  # the block's box of A (rows x cols, column-major) in the values
    pairoff: IntArray  # the block's first column pair
    ggoff: IntArray  # the block's G1'G1 products in the scratch (norm balls only, else empty)
    cols: IntArray  # each block's core columns, ascending
    rows: IntArray  # cone rows of each block
    ncols: IntArray  # columns of each block
    row_cone: IntArray  # program row of each core cone row (blocks' rows consecutive)
    ncone: int  # SOCs
    gath_src: IntArray  # A.data index of each cone entry
    gath_dst: IntArray  # its slot in its block's box
    pair_a: IntArray  # each block's column pairs (a <= c), in block order
    pair_c: IntArray


def cone_blocks(pt: Pattern, sp: Split) -> Blocks:
    """The cone blocks of ``pt``, their rows made consecutive in the core (a block's units
    in row order) and every cone entry's slot in its block's zero-filled box."""
    u = _units(pt, sp)
    ublock, uorder, lead = _group(u)
    nblk = lead.size
    blk_kind = u.kind[lead].astype(np.int64)
    blk_dim = u.dim[lead].astype(np.int64)
    blk_t0 = np.where(blk_kind == 1, u.t0[lead], True).astype(np.int64)
    blk_k = np.bincount(ublock, minlength=nblk).astype(np.int64)
    blk_rows = blk_k * blk_dim
    blk_row0 = np.concatenate([[0], np.cumsum(blk_rows)])[:-1].astype(np.int64)
    soc_k = np.where(blk_kind == 1, blk_k, 0)
    blk_cone0 = (np.cumsum(soc_k) - soc_k).astype(np.int64)
    # new position of every cone row: units in block order, each unit's rows in order
    unew0 = np.empty(u.kind.size, dtype=np.int64)
    unew0[uorder] = np.concatenate([[0], np.cumsum(u.dim[uorder])])[:-1]
    new_row = unew0[u.of_row] + (np.arange(sp.mc) - u.start[u.of_row])
    row_cone = np.empty(sp.mc, dtype=np.int64)
    row_cone[new_row] = sp.row_cone
    # block columns: the lead unit's columns
    blk_ncols = u.count[lead].astype(np.int64)
    blk_coloff = np.concatenate([[0], np.cumsum(blk_ncols)]).astype(np.int64)
    blk_cols = (
        np.concatenate([u.keys[i, 4 : 4 + u.count[i]] for i in lead]).astype(np.int64)
        if nblk
        else np.zeros(0, dtype=np.int64)
    )
    blk_valoff = np.concatenate([[0], np.cumsum(blk_rows * blk_ncols)]).astype(np.int64)
    blk_pairoff = np.concatenate([[0], np.cumsum(blk_ncols * (blk_ncols + 1) // 2)]).astype(
        np.int64
    )
    npr_b = blk_ncols * (blk_ncols + 1) // 2
    ggs = np.where((blk_kind == 1) & (blk_t0 == 0), blk_k * npr_b, 0)
    blk_ggoff = np.concatenate([[0], np.cumsum(ggs)]).astype(np.int64)
    # slot of each cone entry in its block's dense column-major (rows x cols) box
    eb = ublock[u.of_row[u.crow]]
    nrow = new_row[u.crow]
    bkey = np.repeat(np.arange(nblk, dtype=np.int64), blk_ncols) * u.width + blk_cols
    pos_in = np.searchsorted(bkey, eb * u.width + u.ccol) - blk_coloff[eb]
    gath_dst = (blk_valoff[eb] + pos_in * blk_rows[eb] + (nrow - blk_row0[eb])).astype(np.int64)
    pair_a, pair_c = _pairs(blk_ncols, blk_coloff, blk_pairoff, blk_cols)
    return Blocks(
        blk_kind, blk_t0, blk_dim, blk_k, blk_row0, blk_cone0, blk_coloff, blk_valoff,
        blk_pairoff, blk_ggoff, blk_cols, blk_rows, blk_ncols, row_cone, int(soc_k.sum()),
        u.kc.astype(np.int64), gath_dst, pair_a, pair_c,
    )  # fmt: skip


def _pairs(
    ncols: IntArray, coloff: IntArray, pairoff: IntArray, cols: IntArray
) -> tuple[IntArray, IntArray]:
    """The pairs (a <= c) of each block's columns, upper triangle row by row, in block order
    (the entries each block adds to the normal equations)."""
    pair_a = np.zeros(int(pairoff[-1]), dtype=np.int64)
    pair_c = np.zeros(int(pairoff[-1]), dtype=np.int64)
    for C in np.unique(ncols):
        C = int(C)
        bs = np.flatnonzero(ncols == C)
        ia, ic = np.triu_indices(C)
        colsmat = cols[coloff[bs][:, None] + np.arange(C)[None, :]]
        at = pairoff[bs][:, None] + np.arange(ia.size)[None, :]
        pair_a[at] = colsmat[:, ia]
        pair_c[at] = colsmat[:, ic]
    return pair_a, pair_c
