"""The compiled backend ("native"): an interior-point solver in C that exploits the planner's
structure, built ahead of time from ``_native.c`` (see ``setup.py``; optional: without a C
compiler the package installs without it and :func:`available` is False).

What it solves: ``min 1/2 x'Px + q'x  s.t.  A x + s = b, s in K`` with K made of ZERO,
NONNEG and SOC cones, by the homogeneous self-dual embedding with Nesterov-Todd scaling and
Mehrotra's predictor-corrector (the method of Clarabel), on normal equations factorised as a
dense or banded ("envelope") LDL'. Infeasibility is reported only from a certificate that
meets Clarabel's tests (1e-8).

This module analyses a program's pattern (numpy, once per pattern) into a *plan* of index
arrays for the C code, so that every solve only gathers numbers and iterates, allocation-free:

* **Substitution.** Variables that appear in equality rows and P only (never in a cone row),
  as many as the equality rows that touch them, are eliminated at every solve:
  ``x_E = E^-1 (b_E - B x_rest)``. In the planner's default structure these are the error
  variables e^1..e^K (the dynamics) and 3K variables remain, with no equality left: the
  normal equations are a 3K x 3K dense matrix. The property is read from the pattern (a
  plugin may break it: the full path below is then used), E is checked invertible at set-up
  and again at every solve (a singular E sends that solve to the full path).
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

The contract with the planner (as Clarabel's backend keeps it): a time limit is checked at
the start of each interior-point iteration on the monotonic clock (MAX_TIME, with the current
iterate, when one more iteration as long as the last would pass the deadline and the
tolerances are not met yet); SIGINT and SIGTERM during a budgeted solve in the main thread
are recorded by a C handler chained to Python's, stop the solve at the next iteration and
are handled by Python after it returns; a non-finite or malformed number is a SolverError
at set-up or update, which then changes nothing.

Handover: a program without equality rows goes to Clarabel inside this backend (see
:class:`NativeBackend`): the planner's "small problems" are such programs, dense, of a new
size at every call and solved once, where Clarabel's set-up (0.1-0.2 ms) costs less than
this analysis (about 1 ms); every subproblem of the planner has its dynamics' equalities.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SolverError
from .base import (
    Array,
    ConeKind,
    ConicProgram,
    SolveResult,
    SolverOptions,
    SolverSession,
    SolveStatus,
)

try:
    from . import _native  # type: ignore[attr-defined]

    BUILD_ERROR: str | None = None
except ImportError as _err:  # no compiler at install time (setup.py builds it optionally)
    _native = None
    BUILD_ERROR = f"{type(_err).__name__}: {_err}"

IntArray = np.ndarray[Any, np.dtype[np.int64]]

#: Status codes of ``_native.c`` (its enum) in order.
_STATUS = (
    SolveStatus.SOLVED,
    SolveStatus.ALMOST_SOLVED,
    SolveStatus.MAX_ITERATIONS,
    SolveStatus.MAX_TIME,
    SolveStatus.PRIMAL_INFEASIBLE,
    SolveStatus.DUAL_INFEASIBLE,
    SolveStatus.NUMERICAL_ERROR,
    SolveStatus.INSUFFICIENT_PROGRESS,
)
#: The C code's answer when the substitution's block E is singular at the current numbers.
_SUBSTITUTION_FAILED = 8

#: Largest reduced problem (variables left after the substitution) solved on the dense
#: normal equations; above it the full path's banded factorisation is used. The planner's
#: structure leaves 3K variables: K <= 12 substitutes. Measured (medians of the planner's
#: subproblems along the paper reference, both paths in one run): imoro K = 6 substituted
#: 286 us / banded 319 us, K = 10 582 / 613, K = 12 781 / 794, K = 15 1052 / 985; rover6
#: (K = 10) 1210 / 1164: the paths cross near 36 variables.
DENSE_MAX = 36
#: Interior-point iterations before MAX_ITERATIONS (Clarabel's default is 200; the
#: planner's subproblems take 6-14).
MAX_ITERATIONS = 100
#: Pattern analyses kept (least recently used first out).
PLAN_CACHE = 8


def available() -> bool:
    """The compiled extension was built and imports."""
    return _native is not None


_MAIN_THREAD = threading.main_thread()


def _f64(v: Any) -> Any:
    """A C-contiguous float64 array of ``v`` (no copy when it is one already); None stays."""
    if v is None:
        return None
    return np.ascontiguousarray(v, dtype=np.float64)


def _i64(v: Any) -> IntArray:
    return np.ascontiguousarray(v, dtype=np.int64)


@dataclass(frozen=True)
class _Settings:
    """The solver's settings from the backend-neutral options (Clarabel's defaults where an
    option is None)."""

    tol: float
    ref_tol: float
    ref_abs: float
    refine_max: int

    @staticmethod
    def of(options: SolverOptions) -> _Settings:
        tol = 1e-8 if options.tolerance is None else float(options.tolerance)
        rt = options.refinement_tolerance
        ref_tol = 1e-13 if rt is None else float(rt)
        ref_abs = 1e-12 if rt is None else float(rt)
        refine = 0 if options.refinement is False else 10
        if not (0.0 < tol < 1.0) or not (ref_tol > 0.0 and ref_abs > 0.0):
            raise SolverError(f"native: bad tolerances {options}")
        return _Settings(tol, ref_tol, ref_abs, refine)

    def opts(self, equalities: bool) -> tuple[float | int, ...]:
        """The C code's ``opts`` tuple (its order in ws_init)."""
        tol = self.tol
        return (
            tol,  # gap, absolute
            tol,  # gap, relative
            tol,  # feasibility
            1e-8,  # infeasibility certificate, absolute (Clarabel's default)
            1e-8,  # infeasibility certificate, relative
            10.0 * tol,  # kappa / tau
            max(5e-5, tol),  # reduced gap of ALMOST_SOLVED (Clarabel's)
            max(1e-4, tol),  # reduced feasibility of ALMOST_SOLVED
            self.ref_tol,
            self.ref_abs,
            # static regularisation: Clarabel's 1e-8 where equality rows make the KKT system
            # quasi-definite; the normal equations alone (positive semidefinite) take 1e-12,
            # small enough that there is nothing for refinement to correct
            1e-8 if equalities else 1e-12,
            2e-7,  # dynamic regularisation's replacement pivot (Clarabel's)
            MAX_ITERATIONS,
            self.refine_max,
        )


@dataclass
class _Pattern:
    """The program's pattern in the form the analysis reads it."""

    n: int
    m: int
    nnz: int
    rows: IntArray  # row of each A.data entry
    cols: IntArray  # column of each A.data entry
    kind: IntArray  # per row: 0 zero, 1 nonneg, 2 soc
    cone_kinds: list[ConeKind]
    cone_dims: list[int]


def _checked(program: ConicProgram) -> tuple[list[ConeKind], list[int]]:
    """The program's cones, after checking its shapes (SolverError if malformed)."""
    A, P = program.A, program.P
    try:
        m, n = (int(d) for d in A.shape)
        if A.format != "csc" or P.format != "csc" or P.shape != (n, n):
            raise ValueError("A and P must be scipy CSC matrices, P of shape (n, n)")
        nnz = len(A.data)
        if len(A.indptr) != n + 1 or A.indptr[0] != 0 or A.indptr[-1] != nnz:
            raise ValueError("A's CSC arrays are inconsistent")
        if len(A.indices) != nnz:
            raise ValueError("A's CSC arrays are inconsistent")
        if np.shape(program.q) != (n,) or np.shape(program.b) != (m,):
            raise ValueError(f"q must have {n} entries and b {m}")
    except (AttributeError, TypeError, ValueError) as err:
        raise SolverError(f"native: malformed program: {err}") from None
    kinds, dims = [], []
    for c in program.cones:
        try:
            kind, dim = ConeKind(c.kind), int(c.dim)
        except (AttributeError, TypeError, ValueError):
            raise SolverError(f"native: bad cone {c!r}") from None
        if dim < (1 if kind is ConeKind.SOC else 0) or dim != c.dim:
            raise SolverError(f"native: bad cone {c!r}")
        kinds.append(kind)
        dims.append(dim)
    if sum(dims) != m:
        raise SolverError(f"native: the cones cover {sum(dims)} rows, A has {m}")
    return kinds, dims


def _pattern(program: ConicProgram, kinds: list[ConeKind], dims: list[int]) -> _Pattern:
    """A's pattern with each entry's row, column and row kind."""
    A = program.A
    m, n = (int(d) for d in A.shape)
    indptr = np.asarray(A.indptr, dtype=np.int64)
    rows = np.asarray(A.indices, dtype=np.int64)
    if rows.size and (np.diff(indptr).min() < 0 or rows.min() < 0 or rows.max() >= m):
        raise SolverError("native: malformed program: A's CSC arrays are inconsistent")
    code = {ConeKind.ZERO: 0, ConeKind.NONNEG: 1, ConeKind.SOC: 2}
    kind = np.repeat(np.array([code[k] for k in kinds], dtype=np.int64), dims)
    cols = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
    return _Pattern(n, m, rows.size, rows, cols, kind, kinds, dims)


def _substitution(pt: _Pattern) -> tuple[IntArray, IntArray] | None:
    """(columns, rows) of the equality-defined variables and their square block, or None.

    The columns appear in equality rows only (and in P); the rows are the equality rows that
    touch them; there must be as many of each (the block's numbers are checked apart, see
    :func:`_block_ok`), and at most :data:`DENSE_MAX` other variables.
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
    return _i64(cols), _i64(rows)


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
    _native.rcm(indptr, _i64(b), order)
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


@dataclass(frozen=True)
class _Plan:
    """A program pattern's description for the C workspace (see ``_native.c``'s ws_init)."""

    dims: tuple[int, ...]
    arrays: tuple[IntArray, ...]
    floats: tuple[Array, ...]
    substituted: bool
    equalities: bool  # equality rows remain in the core (the quasi-definite system)
    E_src: IntArray  # the substituted block E: A.data entries and their slots (row-major)
    E_dst: IntArray
    ps: int


def _analyse(program: ConicProgram, pt: _Pattern, sub: tuple[IntArray, IntArray] | None) -> _Plan:
    """The plan of ``program``'s pattern, with the substitution ``sub`` (or none)."""
    n, m = pt.n, pt.m
    if sub is not None:
        e_cols, e_rows = sub
    else:
        e_cols = e_rows = np.zeros(0, dtype=np.int64)
    ps = e_cols.size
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
    nk = nr + pe
    rowmap = np.full(m, -1, dtype=np.int64)  # core eq row or core cone row of each row
    rowmap[row_eq] = np.arange(pe)
    rowmap[row_cone] = np.arange(mc)

    rows, cols = pt.rows, pt.cols
    kind_k = pt.kind[rows]
    # --- cone blocks -------------------------------------------------------------------
    # units: each SOC, and each nonnegative row (zero-dimensional cones dropped), in row
    # order; a block groups the units of one kind, dimension and column set (for an SOC
    # also whether its first row has entries); the core orders the cone rows by block so
    # that a block's rows are consecutive (row_cone maps them back)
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
    kc = np.flatnonzero(kind_k != 0)  # entries in cone rows
    crow = rowmap[rows[kc]]  # cone row, in program order
    ccol = colmap[cols[kc]]  # core column (never -1: substituted columns have no cone row)
    width = max(nr, 1)
    ut0 = np.zeros(nunit, dtype=bool)  # an entry in the unit's first row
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
    if nunit:
        _, first_unit, group = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        group = np.ravel(group)
    else:
        first_unit = group = np.zeros(0, dtype=np.int64)
    rank = np.empty(first_unit.size, dtype=np.int64)  # blocks in order of first unit
    rank[np.argsort(first_unit, kind="stable")] = np.arange(first_unit.size)
    ublock = rank[group] if nunit else group
    uorder = np.lexsort((np.arange(nunit), ublock))  # units by block, then row order
    nblk = first_unit.size
    lead = np.sort(first_unit)  # each block's first unit, in block order
    blk_kind = ukind[lead].astype(np.int64)
    blk_dim = udim[lead].astype(np.int64)
    blk_t0 = np.where(blk_kind == 1, ut0[lead], True).astype(np.int64)
    blk_k = np.bincount(ublock, minlength=nblk).astype(np.int64)
    blk_rows = blk_k * blk_dim
    blk_row0 = np.concatenate([[0], np.cumsum(blk_rows)])[:-1].astype(np.int64)
    soc_k = np.where(blk_kind == 1, blk_k, 0)
    blk_cone0 = (np.cumsum(soc_k) - soc_k).astype(np.int64)
    ncone = int(soc_k.sum())
    # new position of every cone row: units in block order, each unit's rows in order
    unew0 = np.empty(nunit, dtype=np.int64)
    unew0[uorder] = np.concatenate([[0], np.cumsum(udim[uorder])])[:-1]
    new_row = unew0[unit_of_row] + (np.arange(mc) - ustart[unit_of_row])
    row_cone_new = np.empty(mc, dtype=np.int64)
    row_cone_new[new_row] = row_cone
    row_cone = row_cone_new
    # block columns: the lead unit's columns
    blk_ncols = ucount[lead].astype(np.int64)
    blk_coloff = np.concatenate([[0], np.cumsum(blk_ncols)]).astype(np.int64)
    blk_cols = (
        np.concatenate([keys[u, 4 : 4 + ucount[u]] for u in lead]).astype(np.int64)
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
    eb = ublock[unit_of_row[crow]]
    nrow = new_row[crow]
    bkey = np.repeat(np.arange(nblk, dtype=np.int64), blk_ncols) * width + blk_cols
    pos_in = np.searchsorted(bkey, eb * width + ccol) - blk_coloff[eb]
    gath_dst = (blk_valoff[eb] + pos_in * blk_rows[eb] + (nrow - blk_row0[eb])).astype(np.int64)
    gath_src = kc.astype(np.int64)

    # pairs of each block's columns (a <= c), in block order
    pair_a = np.zeros(int(blk_pairoff[-1]), dtype=np.int64)
    pair_c = np.zeros(int(blk_pairoff[-1]), dtype=np.int64)
    for C in np.unique(blk_ncols):
        C = int(C)
        bs = np.flatnonzero(blk_ncols == C)
        ia, ic = np.triu_indices(C)
        colsmat = blk_cols[blk_coloff[bs][:, None] + np.arange(C)[None, :]]
        at = blk_pairoff[bs][:, None] + np.arange(ia.size)[None, :]
        pair_a[at] = colsmat[:, ia]
        pair_c[at] = colsmat[:, ic]

    # --- equality rows kept in the core ------------------------------------------------
    ke = np.flatnonzero((kind_k == 0) & ~is_erow[rows])
    eq_src = ke.astype(np.int64)
    eq_row = rowmap[rows[ke]]
    eq_col = colmap[cols[ke]]

    # --- P_r ---------------------------------------------------------------------------
    Pu = program.P.tocoo()
    keep = Pu.row <= Pu.col  # the upper triangle (P's contract)
    if ps:
        pr_i, pr_j = (v.astype(np.int64) for v in np.triu_indices(nr))
        pr_const = np.zeros(pr_i.size)
        Pd = np.zeros((n, n))
        np.add.at(Pd, (Pu.row[keep], Pu.col[keep]), Pu.data[keep])
        Pd = Pd + np.triu(Pd, 1).T
        PRR = Pd[np.ix_(col_core, col_core)]
        PRE = Pd[np.ix_(col_core, e_cols)]
        PEE = Pd[np.ix_(e_cols, e_cols)]
    else:
        pr_i = Pu.row[keep].astype(np.int64)
        pr_j = Pu.col[keep].astype(np.int64)
        pr_const = np.asarray(Pu.data[keep], dtype=np.float64)
        PRR = PRE = PEE = np.zeros(0)
    if not np.isfinite(pr_const).all() or not np.isfinite(PRR).all():
        raise SolverError("native: P has a non-finite entry")
    if ps and not (np.isfinite(PRE).all() and np.isfinite(PEE).all()):
        raise SolverError("native: P has a non-finite entry")

    # --- the KKT ordering and envelope --------------------------------------------------
    ea = np.concatenate([pair_a, pr_i, nr + eq_row])
    ebb = np.concatenate([pair_c, pr_j, eq_col])
    pos = _ordering(nk, nr, ea, ebb, eq_row, eq_col, dense=ps > 0 and pe == 0)
    pa, pb = pos[ea], pos[ebb]
    hi, lo = np.maximum(pa, pb), np.minimum(pa, pb)
    first = np.arange(nk, dtype=np.int64)
    if hi.size:
        np.minimum.at(first, hi, lo)
    rowptr = np.concatenate([[0], np.cumsum(np.arange(nk) - first + 1)]).astype(np.int64)
    env = rowptr[hi] + lo - first[hi]
    npair = pair_a.size
    blk_pairs = env[:npair]
    pr_env = env[npair : npair + pr_i.size]
    eq_env = env[npair + pr_i.size :]

    # --- substitution gathers ----------------------------------------------------------
    if ps:
        r_of = np.full(m, -1, dtype=np.int64)
        r_of[e_rows] = np.arange(ps)
        e_of = np.full(n, -1, dtype=np.int64)
        e_of[e_cols] = np.arange(ps)
        kE = np.flatnonzero(is_erow[rows] & is_e[cols])
        kB = np.flatnonzero(is_erow[rows] & ~is_e[cols])
        E_dst = r_of[rows[kE]] * ps + e_of[cols[kE]]
        B_dst = r_of[rows[kB]] * nr + colmap[cols[kB]]
    else:
        kE = kB = E_dst = B_dst = np.zeros(0, dtype=np.int64)

    maxblk = int(max((blk_rows * blk_ncols).max(initial=1), (blk_k * blk_ncols).max(initial=1)))
    dims = (
        n, m, pt.nnz, nr, pe, mc, nblk, ncone, blk_cols.size, int(blk_valoff[-1]), npair,
        int(blk_ggoff[-1]), gath_src.size, eq_src.size, pr_i.size, int(rowptr[-1]), ps,
        kE.size, kB.size, maxblk,
    )  # fmt: skip
    arrays = (
        blk_kind, blk_t0, blk_dim, blk_k, blk_row0, blk_cone0, blk_coloff, blk_valoff,
        blk_pairoff, blk_ggoff, blk_cols,
        blk_pairs, gath_src, gath_dst, eq_src, eq_row, eq_col, eq_env, pr_i, pr_j,
        pr_env, pos, first, rowptr, row_eq, row_cone, col_core, e_cols, e_rows, kE, E_dst,
        kB, B_dst,
    )  # fmt: skip
    floats = (pr_const, PRR, PRE, PEE)
    if not np.isfinite(pr_const).all():  # pragma: no cover - P is checked finite before
        raise SolverError("native: P has a non-finite entry")
    return _Plan(
        tuple(int(d) for d in dims),
        tuple(_i64(a) for a in arrays),
        tuple(_f64(np.ravel(f)) for f in floats),
        ps > 0,
        pe > 0,
        _i64(kE),
        _i64(E_dst),
        ps,
    )


_PLANS: OrderedDict[tuple[Any, ...], _Plan] = OrderedDict()


def _plan(program: ConicProgram, kinds: list[ConeKind], dims: list[int], substitute: bool) -> _Plan:
    """The cached plan of ``program``'s pattern (A's and P's patterns, P's numbers, cones)."""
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
    pt = _pattern(program, kinds, dims)
    plan = _analyse(program, pt, _substitution(pt) if substitute else None)
    _PLANS[key] = plan
    while len(_PLANS) > PLAN_CACHE:
        _PLANS.popitem(last=False)
    return plan


def _block_ok(plan: _Plan, A_data: Array) -> bool:
    """The substituted block E is well conditioned at these numbers (each solve checks its
    own numbers again, by its LU's pivots)."""
    E = np.zeros(plan.ps * plan.ps)
    np.add.at(E, plan.E_dst, A_data[plan.E_src])
    with np.errstate(all="ignore"):
        cond = np.linalg.cond(E.reshape(plan.ps, plan.ps))
    return bool(cond < 1e10)


class _Core:
    """The C workspace of one plan."""

    def __init__(self, plan: _Plan, settings: _Settings):
        assert _native is not None
        self.plan = plan
        try:
            self.ws = _native.Workspace(
                plan.dims, settings.opts(plan.equalities), plan.arrays + plan.floats
            )
        except (ValueError, MemoryError, TypeError) as err:
            raise SolverError(f"native: set-up failed: {err}") from None


class NativeSession:
    """A compiled solver kept across solves; ``update`` copies numbers in (checked finite).

    The session keeps references to the latest numbers it was given (no copy: the planner
    builds new arrays for every update), which the full path reads if the substitution's
    block turns singular at some solve.
    """

    def __init__(self, program: ConicProgram, options: SolverOptions):
        self._n, self._m = program.n, program.m
        self._settings = _Settings.of(options)
        self._program = program
        self._kinds, self._dims = _checked(program)
        A, b, q = _f64(program.A.data), _f64(program.b), _f64(program.q)
        plan = _plan(program, self._kinds, self._dims, substitute=True)
        if plan.substituted and not (np.isfinite(A).all() and _block_ok(plan, A)):
            plan = _plan(program, self._kinds, self._dims, substitute=False)
        self._core = _Core(plan, self._settings)
        self._full: _Core | None = None if plan.substituted else self._core
        self._A, self._b, self._q = A, b, q
        self._send(self._core.ws, A, b, q)

    @property
    def substituted(self) -> bool:
        """The equality-defined variables are substituted out (the dense reduced path)."""
        return self._core.plan.substituted

    @staticmethod
    def _send(ws: Any, A: Any, b: Any, q: Any) -> None:
        try:
            ws.update(A, b, q)
        except (ValueError, TypeError, BufferError):  # not float64 or not contiguous
            try:
                ws.update(_f64(A), _f64(b), _f64(q))
            except (ValueError, TypeError, RuntimeError, BufferError) as err:
                raise SolverError(f"native: bad update: {err}") from None
        except RuntimeError as err:
            raise SolverError(f"native: bad update: {err}") from None

    def update(
        self, *, A_data: Array | None = None, b: Array | None = None, q: Array | None = None
    ) -> None:
        """Replace numbers (``A_data`` in ``A.data`` order); a non-finite one is a SolverError
        and changes nothing."""
        self._send(self._core.ws, A_data, b, q)
        if A_data is not None:
            self._A = A_data
        if b is not None:
            self._b = b
        if q is not None:
            self._q = q

    def _full_core(self) -> _Core:
        """The full path's workspace (built at the first singular block E), with the
        latest numbers."""
        if self._full is None:
            plan = _plan(self._program, self._kinds, self._dims, substitute=False)
            self._full = _Core(plan, self._settings)
        self._send(self._full.ws, self._A, self._b, self._q)
        return self._full

    def solve(self, time_limit: float | None = None) -> SolveResult:
        """Solve with the current numbers within ``time_limit`` seconds of wall time (checked
        at the start of each interior-point iteration, as Clarabel's callback does)."""
        started = time.perf_counter()
        limit = math.inf if time_limit is None else float(time_limit)
        # SIGINT/SIGTERM are deferred (in C) during a budgeted solve in the main thread
        defer = limit != math.inf and threading.current_thread() is _MAIN_THREAD
        x = np.empty(self._n)
        z = np.empty(self._m)
        try:
            # the budget counts from this call: what is left of it when the C code starts
            left = limit - (time.perf_counter() - started)
            code, iterations, caught, wrote = self._core.ws.solve(left, defer, x, z)
            if code == _SUBSTITUTION_FAILED:
                left = limit - (time.perf_counter() - started)
                code, iterations, caught, wrote = self._full_core().ws.solve(left, defer, x, z)
        except (ValueError, TypeError, RuntimeError, MemoryError) as err:
            raise SolverError(f"native: solve failed: {type(err).__name__}: {err}") from None
        if caught:
            _after_signal(caught)
        elapsed = time.perf_counter() - started
        status = _STATUS[code] if 0 <= code < len(_STATUS) else SolveStatus.NUMERICAL_ERROR
        return SolveResult.checked(
            status, x if wrote in (0, 2) else None, z if wrote in (0, 1) else None,
            self._n, self._m, iterations, elapsed,
        )  # fmt: skip


def _after_signal(signum: int) -> None:
    """A signal came during the solve: its Python handler (queued by the C handler chained
    to Python's) runs when this returns; one left at SIG_DFL is raised again now, so that
    its default action (terminating) happens after the solve rather than inside it."""
    try:
        handler = signal.getsignal(signum)
    except (ValueError, OSError):  # pragma: no cover - only SIGINT/SIGTERM come here
        return
    if handler == signal.SIG_DFL:
        signal.raise_signal(signum)


def has_equalities(program: ConicProgram) -> bool:
    """The program has an equality (ZERO cone) row."""
    return any(c.kind is ConeKind.ZERO and c.dim > 0 for c in program.cones)


class NativeBackend:
    """The compiled interior-point solver (see the module docstring).

    Args:
        handover: Programs without equality rows (the planner's small problems, each solved
            once) go to Clarabel, whose set-up costs less there than this backend's pattern
            analysis; False serves every program here (tests, benchmarks).

    Raises:
        SolverError: at set-up, when the extension was not built (see :func:`available`).
    """

    name = "native"

    def __init__(self, handover: bool = True):
        self.handover = handover

    def setup(self, program: ConicProgram, options: SolverOptions) -> SolverSession:
        """Analyse ``program``'s pattern (or take the cached plan) and set the C workspace
        up for it."""
        if _native is None:
            raise SolverError(f"native backend not built ({BUILD_ERROR})")
        if self.handover and not has_equalities(program):
            from .clarabel_ import ClarabelSession

            return ClarabelSession(program, options)
        return NativeSession(program, options)
