"""The compiled backend ("native"): an interior-point solver in C that exploits the planner's
structure, built ahead of time from ``_native.c`` (see ``setup.py``).

What it solves: ``min 1/2 x'Px + q'x  s.t.  A x + s = b, s in K`` with K made of ZERO,
NONNEG and SOC cones, by the homogeneous self-dual embedding with Nesterov-Todd scaling and
Mehrotra's predictor-corrector (the method Clarabel uses), on normal equations factorised
as a dense or banded ("envelope") LDL'.

This module does the set-up (once per pattern, in numpy): it reads the program's pattern
and describes to the C code a *core* problem made of index arrays, so that every solve only
gathers numbers and iterates, allocation-free:

* **Substitution.** Variables that appear in equality rows and P only (never in a cone row),
  as many as the equality rows that touch them and with an invertible square block E there,
  are eliminated at every solve: ``x_E = E^-1 (b_E - B x_rest)``. In the planner's default
  structure these are the error variables e^1..e^K (the dynamics), which leaves 3K variables
  and no equality: the normal equations are a 3K x 3K dense matrix. The property is checked
  on the pattern here (a plugin may break it: then the full path below is used), and the
  block E on the numbers at each solve (a singular E falls back to the full path for that
  solve).
* **Full path.** Otherwise all n variables stay, the equality rows are solved inside the
  KKT system (quasi-definite, regularised, refined), ordered by reverse Cuthill-McKee with
  each equality row right after its last variable, so the planner's horizon gives a banded
  matrix (the envelope factorisation costs O(n b^2) for bandwidth b, not O(n^3)).
* **Cone blocks.** Each SOC (and each run of nonnegative rows with one column set) keeps its
  own small dense block of A (zero-filled, so entries outside A's pattern are exact zeros),
  whose scaled Gram matrix is that cone's part of the normal equations.

Which path: substitution when the reduced problem is small enough for a dense factorisation
to beat the banded one (:data:`DENSE_MAX`), else the full path. Programs that are not worth
the set-up are handed to Clarabel inside this backend (:data:`SMALL_ROWS`: the planner's
"small problems", new at every call; see :class:`NativeBackend`).
"""

from __future__ import annotations

import math
import signal
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SolverError
from .base import Array, ConeKind, ConicProgram, SolveResult, SolverOptions, SolveStatus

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

#: Largest reduced problem (variables left after the substitution) solved with the dense
#: normal equations. Above it the substitution's dense M = E^-1 B and P_r cost more than the
#: banded factorisation of the full KKT system (measured by benchmarks/solver.py: the two
#: paths cross between K = 10 and K = 15 in the planner's structure, 3K reduced variables).
DENSE_MAX = 36
#: Programs with fewer rows than this, or fewer than :data:`SMALL_COLS` variables, and
#: without a substitution are the planner's "small problems" (dense, a new size at every
#: call, solved once): Clarabel serves them inside this backend.
SMALL_ROWS = 0
SMALL_COLS = 0
#: Interior-point iterations before MAX_ITERATIONS (Clarabel's default is 200; the
#: planner's subproblems take 6-12).
MAX_ITERATIONS = 100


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


@dataclass
class _Settings:
    """The C code's settings (the order of ``opts`` in ``_native.c``'s ws_init)."""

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
        if not (tol > 0.0 and math.isfinite(tol)) or not (ref_tol > 0.0 and ref_abs > 0.0):
            raise SolverError(f"native: bad tolerances {options}")
        return _Settings(tol, ref_tol, ref_abs, refine)

    def opts(self) -> tuple[float | int, ...]:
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
            1e-8,  # static regularisation (Clarabel's)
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
    cone: IntArray  # per row: index of its cone in program.cones
    cone_kinds: list[ConeKind]
    cone_dims: list[int]


def _pattern(program: ConicProgram) -> _Pattern:
    """Read and check the program's shape, cones and pattern (SolverError if malformed)."""
    A, P = program.A, program.P
    try:
        m, n = (int(d) for d in A.shape)
        if A.format != "csc" or P.format != "csc" or P.shape != (n, n):
            raise ValueError("A and P must be scipy CSC matrices, P of shape (n, n)")
        indptr = np.asarray(A.indptr, dtype=np.int64)
        rows = np.asarray(A.indices, dtype=np.int64)
        nnz = len(A.data)
        if indptr.shape != (n + 1,) or indptr[0] != 0 or indptr[-1] != nnz or len(rows) != nnz:
            raise ValueError("A's CSC arrays are inconsistent")
        if nnz and (np.diff(indptr).min() < 0 or rows.min() < 0 or rows.max() >= m):
            raise ValueError("A's CSC arrays are inconsistent")
        if np.shape(program.q) != (n,) or np.shape(program.b) != (m,):
            raise ValueError(f"q must have {n} entries and b {m}")
    except (AttributeError, TypeError, ValueError) as err:
        raise SolverError(f"native: malformed program: {err}") from None
    kinds, dims = [], []
    for c in program.cones:
        if not isinstance(c.dim, int | np.integer) or c.dim < (1 if c.kind is ConeKind.SOC else 0):
            raise SolverError(f"native: bad cone {c}")
        kinds.append(ConeKind(c.kind))
        dims.append(int(c.dim))
    if sum(dims) != m:
        raise SolverError(f"native: the cones cover {sum(dims)} rows, A has {m}")
    code = {ConeKind.ZERO: 0, ConeKind.NONNEG: 1, ConeKind.SOC: 2}
    kind = np.repeat(np.array([code[k] for k in kinds], dtype=np.int64), dims)
    cone = np.repeat(np.arange(len(dims), dtype=np.int64), dims)
    cols = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
    return _Pattern(n, m, nnz, rows, cols, kind, cone, kinds, dims)


def _substitution(pt: _Pattern, program: ConicProgram) -> tuple[IntArray, IntArray] | None:
    """(columns, rows) of the equality-defined variables and their square block, or None.

    The columns appear in equality rows only (and in P); the rows are the equality rows that
    touch them; there must be as many of each, and the block must be invertible at the
    set-up's numbers (each solve re-checks it at its own).
    """
    eq_entry = pt.kind[pt.rows] == 0
    if not eq_entry.any():
        return None
    in_eq = np.bincount(pt.cols[eq_entry], minlength=pt.n) > 0
    in_cone = np.bincount(pt.cols[~eq_entry], minlength=pt.n) > 0
    cols = np.flatnonzero(in_eq & ~in_cone)
    if not cols.size or cols.size == pt.n:
        return None
    is_col = np.zeros(pt.n, dtype=bool)
    is_col[cols] = True
    rows = np.unique(pt.rows[is_col[pt.cols]])
    if rows.size != cols.size:
        return None
    # the block at the set-up's numbers: invertible, not nearly singular
    pick = is_col[pt.cols]
    E = np.zeros((rows.size, cols.size))
    r_of = np.full(pt.m, -1, dtype=np.int64)
    r_of[rows] = np.arange(rows.size)
    c_of = np.full(pt.n, -1, dtype=np.int64)
    c_of[cols] = np.arange(cols.size)
    np.add.at(E, (r_of[pt.rows[pick]], c_of[pt.cols[pick]]), np.asarray(program.A.data)[pick])
    with np.errstate(all="ignore"):
        cond = np.linalg.cond(E) if np.isfinite(E).all() else math.inf
    if not cond < 1e10:
        return None
    return _i64(cols), _i64(rows)


def _ordering(nk: int, nr: int, ea: IntArray, eb: IntArray, eq_rows: IntArray, eq_cols: IntArray,
              dense: bool) -> IntArray:
    """Position of each KKT index (variables 0..nr-1, equality duals nr..nk-1).

    Reverse Cuthill-McKee on the KKT graph keeps the planner's horizon banded; each
    equality dual then follows the last of its variables, so its pivot comes after theirs
    (a quasi-definite pivot away from zero) and its column adds no fill below it.
    """
    if dense or nk <= 1:
        return np.arange(nk, dtype=np.int64)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    a = np.concatenate([ea, eb, np.arange(nk)])
    b = np.concatenate([eb, ea, np.arange(nk)])
    graph = coo_matrix((np.ones(a.size, dtype=np.int8), (a, b)), shape=(nk, nk)).tocsr()
    order = np.asarray(reverse_cuthill_mckee(graph, symmetric_mode=True), dtype=np.int64)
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


class _Core:
    """The C workspace of one program pattern, with or without the substitution."""

    def __init__(self, program: ConicProgram, pt: _Pattern, settings: _Settings,
                 substitute: bool):
        assert _native is not None
        n, m = pt.n, pt.m
        sub = _substitution(pt, program) if substitute else None
        if sub is not None and n - sub[0].size > DENSE_MAX:
            sub = None
        self.substituted = sub is not None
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

        # core cones (zero-dimensional NONNEG cones dropped) and their rows
        soc_start = np.zeros(mc, dtype=bool)  # first row of an SOC
        is_soc_row = np.zeros(mc, dtype=bool)
        cone_of_row = np.zeros(mc, dtype=np.int64)
        r0 = 0
        for c, (kind, dim) in enumerate(zip(pt.cone_kinds, pt.cone_dims, strict=True)):
            if kind is ConeKind.ZERO or dim == 0:
                continue
            cone_of_row[r0 : r0 + dim] = c
            if kind is ConeKind.SOC:
                soc_start[r0] = True
                is_soc_row[r0 : r0 + dim] = True
            r0 += dim

        rows, cols = pt.rows, pt.cols
        kind_k = pt.kind[rows]
        # --- cone blocks: partition the cone rows; an SOC is one block, consecutive
        # nonnegative rows of one cone with one column set (possibly empty) are one block ----
        kc = np.flatnonzero(kind_k != 0)  # entries in cone rows
        crow = rowmap[rows[kc]]  # core cone row
        ccol = colmap[cols[kc]]  # core column (never -1: substituted columns have no cone row)
        width = max(nr, 1)
        uniq = np.unique(crow * width + ccol)
        urow, ucol = uniq // width, uniq % width
        cnt = np.bincount(urow, minlength=mc)
        start = np.concatenate([[0], np.cumsum(cnt)])[:-1]
        same = np.zeros(mc, dtype=bool)  # nonnegative row r has the column set of row r - 1
        if mc > 1:
            rr = np.arange(1, mc)
            cand = (cnt[1:] == cnt[:-1]) & (cone_of_row[1:] == cone_of_row[:-1])
            cand &= ~is_soc_row[1:]
            cr = rr[cand & (cnt[1:] > 0)]
            if cr.size:  # compare the candidate rows' columns with their partners'
                ent = np.repeat(cr, cnt[cr])
                off = np.arange(ent.size) - np.repeat(np.cumsum(cnt[cr]) - cnt[cr], cnt[cr])
                differ = ucol[start[ent] + off] != ucol[start[ent - 1] + off]
                cand[np.unique(ent[differ]) - 1] = False
            same[1:] = cand
        new_block = np.where(is_soc_row, soc_start, ~same)
        if mc:
            new_block[0] = True
        blk_row0 = np.flatnonzero(new_block).astype(np.int64)
        nblk = blk_row0.size
        block_of_row = np.cumsum(new_block) - 1
        blk_nrows = np.diff(np.append(blk_row0, mc)).astype(np.int64)
        blk_kind = is_soc_row[blk_row0].astype(np.int64)
        bk = block_of_row[urow]
        keys = np.unique(bk * width + ucol)
        kb, kcol = keys // width, keys % width
        blk_ncols = np.bincount(kb, minlength=nblk).astype(np.int64)
        blk_coloff = np.concatenate([[0], np.cumsum(blk_ncols)]).astype(np.int64)
        blk_cols = kcol.astype(np.int64)
        blk_pairoff = np.concatenate(
            [[0], np.cumsum(blk_ncols * (blk_ncols + 1) // 2)]
        ).astype(np.int64)
        blk_valoff = np.concatenate([[0], np.cumsum(blk_nrows * blk_ncols)]).astype(np.int64)
        # slot of each cone entry in its block's dense column-major (rows x cols) box
        eb = block_of_row[crow]
        pos_in = np.searchsorted(keys, eb * width + ccol) - blk_coloff[eb]
        gath_dst = (blk_valoff[eb] + pos_in * blk_nrows[eb] + (crow - blk_row0[eb])).astype(
            np.int64
        )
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

        maxblk = int((blk_nrows * blk_ncols).max(initial=1))
        dims = (
            n, m, pt.nnz, nr, pe, mc, nblk, blk_cols.size, int(blk_valoff[-1]), npair,
            gath_src.size, eq_src.size, pr_i.size, int(rowptr[-1]), ps, kE.size, kB.size, maxblk,
        )  # fmt: skip
        arrays = (
            blk_kind, blk_row0, blk_nrows, blk_coloff, blk_valoff, blk_pairoff, blk_cols,
            blk_pairs, gath_src, gath_dst, eq_src, eq_row, eq_col, eq_env, pr_i, pr_j,
            pr_env, pos, first, rowptr, row_eq, row_cone, col_core, e_cols, e_rows, kE, E_dst,
            kB, B_dst,
        )  # fmt: skip
        floats = (pr_const, PRR, PRE, PEE)
        try:
            self.ws = _native.Workspace(
                tuple(int(d) for d in dims),
                settings.opts(),
                tuple(_i64(a) for a in arrays) + tuple(_f64(np.ravel(f)) for f in floats),
            )
        except (ValueError, MemoryError, TypeError) as err:
            raise SolverError(f"native: set-up failed: {err}") from None
        self.envelope = int(rowptr[-1])
        self.nk = nk


class NativeSession:
    """A compiled solver kept across solves; ``update`` copies numbers in (checked finite).

    The session keeps references to the latest numbers it was given (no copy: the planner
    builds new arrays for every update), which the full path reads if the substitution's
    block turns singular at some solve.
    """

    def __init__(self, program: ConicProgram, options: SolverOptions):
        self._n, self._m = program.n, program.m
        self._settings = _Settings.of(options)
        self._pattern = _pattern(program)
        self._program = program
        self._core = _Core(program, self._pattern, self._settings, substitute=True)
        self._full: _Core | None = None if self._core.substituted else self._core
        self._A: Any = _f64(program.A.data)
        self._b: Any = _f64(program.b)
        self._q: Any = _f64(program.q)
        self._send(self._core, self._A, self._b, self._q)

    @property
    def substituted(self) -> bool:
        """The equality-defined variables are substituted out (the dense reduced path)."""
        return self._core.substituted

    @staticmethod
    def _send(core: _Core, A: Any, b: Any, q: Any) -> None:
        try:
            core.ws.update(A, b, q)
        except (ValueError, TypeError, RuntimeError) as err:
            raise SolverError(f"native: bad update: {err}") from None

    def update(
        self, *, A_data: Array | None = None, b: Array | None = None, q: Array | None = None
    ) -> None:
        """Replace numbers (``A_data`` in ``A.data`` order); a non-finite one is a SolverError
        and changes nothing."""
        A_data, b, q = _f64(A_data), _f64(b), _f64(q)
        self._send(self._core, A_data, b, q)
        if A_data is not None:
            self._A = A_data
        if b is not None:
            self._b = b
        if q is not None:
            self._q = q

    def _full_core(self) -> _Core:
        """The full path's workspace (built at the first singular block E)."""
        if self._full is None:
            self._full = _Core(self._program, self._pattern, self._settings, substitute=False)
        self._send(self._full, self._A, self._b, self._q)
        return self._full

    def solve(self, time_limit: float | None = None) -> SolveResult:
        """Solve with the current numbers within ``time_limit`` seconds of wall time."""
        started = time.perf_counter()
        limit = math.inf if time_limit is None else float(time_limit)
        defer = math.isfinite(limit) and threading.current_thread() is _MAIN_THREAD
        x = np.empty(self._n)
        z = np.empty(self._m)
        try:
            code, iterations, caught, wrote = self._core.ws.solve(limit, defer, x, z)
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
    except (ValueError, OSError):
        return
    if handler == signal.SIG_DFL:
        signal.raise_signal(signum)


class NativeBackend:
    """The compiled interior-point solver (see the module docstring).

    Small programs (fewer than :data:`SMALL_ROWS` rows or :data:`SMALL_COLS` variables;
    the planner's "small problems", each solved once) go to Clarabel, whose set-up costs
    less than this backend's pattern analysis there.

    Raises:
        SolverError: at set-up, when the extension was not built (see :func:`available`).
    """

    name = "native"

    def setup(self, program: ConicProgram, options: SolverOptions) -> Any:
        """Analyse ``program``'s pattern and set the C workspace up for it."""
        if _native is None:
            raise SolverError(f"native backend not built ({BUILD_ERROR})")
        if program.m < SMALL_ROWS or program.n < SMALL_COLS:
            from .clarabel_ import ClarabelSession

            return ClarabelSession(program, options)
        return NativeSession(program, options)
