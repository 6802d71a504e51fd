"""The native backend's private analysis (:mod:`.native`'s, and no other solver's): a
program's pattern read once, with numpy, into a *plan* of index arrays for the C workspace
(``_native.c``'s ws_init), so that every solve only gathers numbers and iterates.

* **Substitution.** Variables that appear in equality rows and P only (never in a cone row),
  as many as the equality rows that touch them, are eliminated at every solve:
  ``x_E = E^-1 (b_E - B x_rest)``. In the planner's default structure these are the error
  variables e^1..e^K (the dynamics) and 3K variables remain, with no equality left: the
  normal equations are a 3K x 3K dense matrix. The property is read from the pattern (a
  plugin may break it: the full path below is then used), E is checked invertible at set-up
  (:func:`block_ok`) and again at every solve (a singular E sends that solve to the full path).
* **Full path.** Otherwise all n variables stay and the equality rows are solved inside the
  KKT system (quasi-definite, regularised, refined), ordered by reverse Cuthill-McKee with
  each equality row right after its last variable: the planner's horizon gives a banded
  matrix, factorised in O(n b^2) for bandwidth b (the long horizons, K = 25 and 50, take
  this path: a dense 3K x 3K system would cost O(K^3)).
* **Cone blocks.** Cones of one kind and dimension with one column set (the planner's
  wheels at one step) form a block whose rows the C code keeps consecutive, with the block's
  dense box of A (zero-filled, so entries outside A's pattern are exact zeros).

Which path: substitution when the reduced problem has at most :data:`DENSE_MAX` variables,
else the full path. Plans are cached by pattern (:data:`PLAN_CACHE`), so the planner's
``reset()`` and the set-up after a SolverError cost a workspace, not an analysis.

The pattern itself, the core and the cone blocks are read by :mod:`.native_pattern`; this
module adds P, the KKT ordering and envelope and the substitution's gathers, and keeps the
cache. It imports only that module, :mod:`.base`, the errors and the extension (reverse
Cuthill-McKee); :mod:`.native` is the backend and its session.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SolverError
from .base import Array, ConeKind, ConicProgram
from .native_pattern import (
    IntArray,
    Pattern,
    Split,
    cone_blocks,
    f64,
    i64,
    read_pattern,
    split_core,
)

try:
    from . import _native  # type: ignore[attr-defined]
except ImportError:  # no compiler at install time: native.py reports it at set-up
    _native = None

#: Largest reduced problem (variables left after the substitution) solved on the dense
#: normal equations; above it the full path's banded factorisation is used. The planner's
#: structure leaves 3K variables: K <= 12 substitutes. Measured (medians of the planner's
#: subproblems along the paper reference, both paths in one run): imoro K = 6 substituted
#: 286 us / banded 319 us, K = 10 582 / 613, K = 12 781 / 794, K = 15 1052 / 985; rover6
#: (K = 10) 1210 / 1164: the paths cross near 36 variables.
DENSE_MAX = 36
#: Pattern analyses kept (least recently used first out).
PLAN_CACHE = 8


@dataclass(frozen=True)
class Plan:
    """A program pattern's description for the C workspace (see ``_native.c``'s ws_init)."""

    dims: tuple[int, ...]
    arrays: tuple[IntArray, ...]
    floats: tuple[Array, ...]
    substituted: bool
    equalities: bool  # equality rows remain in the core (the quasi-definite system)
    E_src: IntArray  # the substituted block E: A.data entries and their slots (row-major)
    E_dst: IntArray
    ps: int


def _substitution(pt: Pattern) -> tuple[IntArray, IntArray] | None:
    """(columns, rows) of the equality-defined variables and their square block, or None.

    The columns appear in equality rows only (and in P); the rows are the equality rows that
    touch them; there must be as many of each (the block's numbers are checked apart, see
    :func:`block_ok`), and at most :data:`DENSE_MAX` other variables.
    """
    eq_entry = pt.kind[pt.rows] == 0
    if not eq_entry.any():
        return None
    in_eq = np.bincount(pt.cols[eq_entry], minlength=pt.n) > 0
    in_cone = np.bincount(pt.cols[~eq_entry], minlength=pt.n) > 0
    cols = np.flatnonzero(in_eq & ~in_cone)
    if not cols.size or cols.size == pt.n or pt.n - cols.size > DENSE_MAX:
        return None
    is_col = np.zeros(pt.n, dtype=bool)
    is_col[cols] = True
    rows = np.unique(pt.rows[is_col[pt.cols]])
    if rows.size != cols.size:
        return None
    return i64(cols), i64(rows)


def _hessian(
    program: ConicProgram, n: int, sp: Split
) -> tuple[IntArray, IntArray, Array, Array, Array, Array]:
    """P's part of the plan: (row, column, constant) of each entry of the core's P (upper
    triangle) and the dense blocks P_RR, P_RE, P_EE of the substitution (empty without).

    With a substitution the core's P is dense (the C code forms it from the blocks and E at
    every solve): its entries are the whole upper triangle of the nr core variables, with zero
    constants, and the blocks hold P symmetrised. Without, the entries are P's own upper
    triangle with its numbers. SolverError if P has a non-finite entry.
    """
    Pu = program.P.tocoo()
    keep = Pu.row <= Pu.col  # the upper triangle (P's contract)
    if sp.ps:
        pr_i, pr_j = (v.astype(np.int64) for v in np.triu_indices(sp.nr))
        pr_const = np.zeros(pr_i.size)
        Pd = np.zeros((n, n))
        np.add.at(Pd, (Pu.row[keep], Pu.col[keep]), Pu.data[keep])
        Pd = Pd + np.triu(Pd, 1).T
        PRR = Pd[np.ix_(sp.col_core, sp.col_core)]
        PRE = Pd[np.ix_(sp.col_core, sp.e_cols)]
        PEE = Pd[np.ix_(sp.e_cols, sp.e_cols)]
    else:
        pr_i = Pu.row[keep].astype(np.int64)
        pr_j = Pu.col[keep].astype(np.int64)
        pr_const = np.asarray(Pu.data[keep], dtype=np.float64)
        PRR = PRE = PEE = np.zeros(0)
    if not np.isfinite(pr_const).all() or not np.isfinite(PRR).all():
        raise SolverError("native: P has a non-finite entry")
    if sp.ps and not (np.isfinite(PRE).all() and np.isfinite(PEE).all()):
        raise SolverError("native: P has a non-finite entry")
    return pr_i, pr_j, pr_const, PRR, PRE, PEE


def _ordering(
    nk: int, nr: int, ea: IntArray, eb: IntArray, eq_rows: IntArray, eq_cols: IntArray,
    dense: bool,
) -> IntArray:  # fmt: skip
    """Position of each KKT index (variables 0..nr-1, equality duals nr..nk-1).

    Reverse Cuthill-McKee on the KKT graph keeps the planner's horizon banded; each
    equality dual then follows the last of its variables, so its pivot comes after theirs
    (a quasi-definite pivot away from zero) and its column adds no fill below it.
    """
    if dense or nk <= 1:
        return np.arange(nk, dtype=np.int64)
    assert _native is not None
    a = np.concatenate([ea, eb])
    b = np.concatenate([eb, ea])
    off = a != b
    a, b = a[off], b[off]
    key = np.unique(a * nk + b)
    a, b = key // nk, key % nk
    indptr = np.concatenate([[0], np.cumsum(np.bincount(a, minlength=nk))]).astype(np.int64)
    order = np.empty(nk, dtype=np.int64)
    _native.rcm(indptr, i64(b), order)
    prim = order[order < nr]
    rank = np.empty(nr, dtype=np.int64)
    rank[prim] = np.arange(nr)
    pe = nk - nr
    last = np.full(pe, -1, dtype=np.int64)
    if eq_rows.size:
        np.maximum.at(last, eq_rows, rank[eq_cols])
    # keys: variable of rank r -> 2r; equality row after its last variable -> 2 last + 1
    # (a row without variables goes last)
    keys = np.concatenate([2 * rank, np.where(last >= 0, 2 * last + 1, 2 * nr + 1)])
    seq = np.argsort(keys, kind="stable")
    pos = np.empty(nk, dtype=np.int64)
    pos[seq] = np.arange(nk)
    return pos


def _envelope(
    sp: Split, ea: IntArray, eb: IntArray, eq_row: IntArray, eq_col: IntArray
) -> tuple[IntArray, IntArray, IntArray, IntArray]:
    """The KKT matrix's ordering and envelope for its entries ``(ea[i], eb[i])`` (KKT
    indices, either triangle): (position of each index, first column of each row's
    envelope, row offsets into the envelope, each entry's slot in it).

    The substituted path with no equality left is dense and keeps the natural order.
    """
    pos = _ordering(sp.nk, sp.nr, ea, eb, eq_row, eq_col, dense=sp.ps > 0 and sp.pe == 0)
    pa, pb = pos[ea], pos[eb]
    hi, lo = np.maximum(pa, pb), np.minimum(pa, pb)
    first = np.arange(sp.nk, dtype=np.int64)
    if hi.size:
        np.minimum.at(first, hi, lo)
    rowptr = np.concatenate([[0], np.cumsum(np.arange(sp.nk) - first + 1)]).astype(np.int64)
    return pos, first, rowptr, rowptr[hi] + lo - first[hi]


def _eliminated(pt: Pattern, sp: Split) -> tuple[IntArray, IntArray, IntArray, IntArray]:
    """The substitution's gathers: (A.data index, row-major slot) of each entry of the
    block E (e_rows x e_cols) and of B (e_rows x core columns); empty without one."""
    if not sp.ps:
        none = np.zeros(0, dtype=np.int64)
        return none, none, none, none
    rows, cols, ps = pt.rows, pt.cols, sp.ps
    r_of = np.full(pt.m, -1, dtype=np.int64)
    r_of[sp.e_rows] = np.arange(ps)
    e_of = np.full(pt.n, -1, dtype=np.int64)
    e_of[sp.e_cols] = np.arange(ps)
    kE = np.flatnonzero(sp.is_erow[rows] & sp.is_e[cols])
    kB = np.flatnonzero(sp.is_erow[rows] & ~sp.is_e[cols])
    E_dst = r_of[rows[kE]] * ps + e_of[cols[kE]]
    B_dst = r_of[rows[kB]] * sp.nr + sp.colmap[cols[kB]]
    return kE, E_dst, kB, B_dst


def _analyse(program: ConicProgram, pt: Pattern, sub: tuple[IntArray, IntArray] | None) -> Plan:
    """The plan of ``program``'s pattern, with the substitution ``sub`` (or none): the
    core, its cone blocks, its equality rows, P, the KKT envelope and the substitution's
    gathers, packed in the order of ``_native.c``'s ws_init (dims, arrays, floats)."""
    sp = split_core(pt, sub)
    bl = cone_blocks(pt, sp)
    # the equality rows kept in the core: their entries, core rows and core columns
    ke = np.flatnonzero((pt.kind[pt.rows] == 0) & ~sp.is_erow[pt.rows])
    eq_src = ke.astype(np.int64)
    eq_row = sp.rowmap[pt.rows[ke]]
    eq_col = sp.colmap[pt.cols[ke]]
    pr_i, pr_j, pr_const, PRR, PRE, PEE = _hessian(program, pt.n, sp)
    # the KKT entries: the blocks' column pairs, P's entries, the equality rows' entries
    ea = np.concatenate([bl.pair_a, pr_i, sp.nr + eq_row])
    eb = np.concatenate([bl.pair_c, pr_j, eq_col])
    pos, first, rowptr, env = _envelope(sp, ea, eb, eq_row, eq_col)
    npair = bl.pair_a.size
    blk_pairs = env[:npair]
    pr_env = env[npair : npair + pr_i.size]
    eq_env = env[npair + pr_i.size :]
    kE, E_dst, kB, B_dst = _eliminated(pt, sp)

    maxblk = int(max((bl.rows * bl.ncols).max(initial=1), (bl.k * bl.ncols).max(initial=1)))
    dims = (
        pt.n, pt.m, pt.nnz, sp.nr, sp.pe, sp.mc, bl.kind.size, bl.ncone, bl.cols.size,
        int(bl.valoff[-1]), npair, int(bl.ggoff[-1]), bl.gath_src.size, eq_src.size,
        pr_i.size, int(rowptr[-1]), sp.ps, kE.size, kB.size, maxblk,
    )  # fmt: skip
    arrays = (
        bl.kind, bl.t0, bl.dim, bl.k, bl.row0, bl.cone0, bl.coloff, bl.valoff,
        bl.pairoff, bl.ggoff, bl.cols,
        blk_pairs, bl.gath_src, bl.gath_dst, eq_src, eq_row, eq_col, eq_env, pr_i, pr_j,
        pr_env, pos, first, rowptr, sp.row_eq, bl.row_cone, sp.col_core, sp.e_cols,
        sp.e_rows, kE, E_dst, kB, B_dst,
    )  # fmt: skip
    floats = (pr_const, PRR, PRE, PEE)
    if not np.isfinite(pr_const).all():  # pragma: no cover - P is checked finite before
        raise SolverError("native: P has a non-finite entry")
    return Plan(
        tuple(int(d) for d in dims),
        tuple(i64(a) for a in arrays),
        tuple(f64(np.ravel(f)) for f in floats),
        sp.ps > 0,
        sp.pe > 0,
        i64(kE),
        i64(E_dst),
        sp.ps,
    )


_PLANS: OrderedDict[tuple[Any, ...], Plan] = OrderedDict()


def cached_plan(
    program: ConicProgram, kinds: list[ConeKind], dims: list[int], substitute: bool
) -> Plan:
    """The cached plan of ``program``'s pattern (A's and P's patterns, P's numbers, cones),
    with the substitution if ``substitute`` and the pattern allows it; ``kinds`` and
    ``dims`` are its cones, already checked."""
    A, P = program.A, program.P
    key = (
        substitute,
        A.shape,
        np.asarray(A.indptr).tobytes(),
        np.asarray(A.indices).tobytes(),
        tuple(zip(kinds, dims, strict=True)),
        np.asarray(P.indptr).tobytes(),
        np.asarray(P.indices).tobytes(),
        np.asarray(P.data, dtype=np.float64).tobytes(),
    )
    plan = _PLANS.get(key)
    if plan is not None:
        _PLANS.move_to_end(key)
        return plan
    pt = read_pattern(program, kinds, dims)
    plan = _analyse(program, pt, _substitution(pt) if substitute else None)
    _PLANS[key] = plan
    while len(_PLANS) > PLAN_CACHE:
        _PLANS.popitem(last=False)
    return plan


def block_ok(plan: Plan, A_data: Array) -> bool:
    """The substituted block E is well conditioned at these numbers (each solve checks its
    own numbers again, by its LU's pivots)."""
    E = np.zeros(plan.ps * plan.ps)
    np.add.at(E, plan.E_dst, A_data[plan.E_src])
    with np.errstate(all="ignore"):
        cond = np.linalg.cond(E.reshape(plan.ps, plan.ps))
    return bool(cond < 1e10)
