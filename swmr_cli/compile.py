"""Pure compilation: model + state + reference window -> a backend-neutral conic program.

The decision vector is x = (nu^1..nu^K, e^1..e^K) (stacked formulation): the dynamics of eq. (19)
are equality rows, so every cone row stays short and the data grow linearly in K and N.

Row blocks, in the program's cone order:
  zero    the dynamics e^k = e^(k-1) + tau * Rot(psi_0) nu^(k-1) - (xi_r^k - xi_r^(k-1)), then
          plugin equalities;
  nonneg  the exact step-1 steering half-planes (eq. 12 about each wheel's held heading), then
          plugin inequalities;
  soc     the contracted steering balls of Prop. 1 for k = 2..K (size 5), then plugin cones.

The ball of eq. (15) for a' R b >= 0 (a = H_n nu^(k-1), b = H_n nu^k) around (a_hat, b_hat) is
||[a - w; b - R' w]|| <= ||w|| with w = a_hat + R b_hat, so its A rows never change; only b does.
With reversible wheels the branch s = +-1 of a wheel and step (the cone about s a) is the ball of
(s a)' R b >= 0: ||[a - s w; b - R' w]|| <= ||w|| with w = s a_hat + R b_hat (|s| = 1), again
only b; a step-1 half-plane takes the branch through the sign of its heading (A's step-1 rows).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, TypeAlias

import numpy as np
import scipy.sparse as sp

from . import motion
from .backends import ConeKind, ConeSpec, ConicProgram
from .errors import Inputs, PluginError, plugin_call
from .expressions import Cone, Horizon, Square
from .kinematics import steer_rotations
from .model import Model
from .terms import Array, CostTerm

#: Matrices with at most this many entries are kept dense: for the small blocks of a typical
#: horizon a dense numpy product is several times faster than a scipy sparse one.
DENSE_LIMIT = 20_000

#: A dense ndarray or a scipy CSR array (scipy ships no type information, hence Any).
Matrix: TypeAlias = Any


def _fast(M: sp.sparray | sp.spmatrix) -> Matrix:
    """The same matrix as dense when small, CSR otherwise."""
    rows, cols = M.shape
    return M.toarray() if rows * cols <= DENSE_LIMIT else sp.csr_array(M)


#: Relative tightening of the core's steering limit inside the solver, so that an interior-point
#: solution sitting on its boundary still lies strictly inside the true limit.
SOLVER_TIGHTEN = 1e-6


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
class Structure:
    """What is fixed for a model and horizon: sparsity pattern, cones, P.

    Attributes:
        K: Horizon.
        n: Length of x.
        m: Number of constraint rows.
        P: Upper triangle of the constant quadratic cost, CSC.
        A: Constraint matrix with the pattern and the constant values, CSC.
        perm: ``A.data == coo_vals[perm]``.
        coo_vals: Values of A in assembly order (constant entries filled).
        cones: The program's cones, in row order.
        b_const: Constant part of b.
        rot_idx: Positions in ``coo_vals`` of the rotation entries of the dynamics, (K-1, 4).
        step1_idx: Positions in ``coo_vals`` of the step-1 half-plane rows, (2N, 3).
        rot_pos, step1_pos: The same entries as positions in ``A.data`` (CSC order).
        dyn_om_pos: With the exact prediction, positions in ``A.data`` of the x, y rows of
            e^k (k = 2..K) at omega^(k-1) (the arc factor's slope), shape (K-1, 2); else
            empty. Compiled as explicit zeros, refreshed every iteration.
        dyn_psi_pos: The same at the heading error e^(k-1)_psi (the rotation's slope).
        step1_maps: R_j' H_n for j = 1, 2 and every wheel, shape (2N, 2, 3).
        step1_row0: First row of the step-1 block.
        ball_row0: First row of the ball block.
        Mu: Increments u = Mu x + cu (with cu from nu^0), over the whole x.
        prox_map: 2 * rho * Mu' Mu restricted to the nu block: the proximal part of q is
            ``-prox_map @ nu_hat`` (cu cancels between u and u_hat).
        cost_matrices: Per cost square its M as compiled (a term that returns the same object
            every step takes the fast path).
        cost_weights: Per cost square its weights, which must stay fixed (P is compiled once).
        cost_map: Every cost square's M stacked, so g is one product per evaluation.
        cost_w: Their weights, stacked.
        q_map: [2 M_1' W_1 | ... | 2 M_S' W_S], so that q is one product of it with the
            stacked constants of the squares.
        ball_map: Maps nu_hat^1..nu_hat^K to every ball's -(w, R' w), stacked (its b rows
            1..4; row 0 receives ||w||).
        ball_prev_map: The part of ``ball_map`` from nu_hat^(k-1) alone, -(a_hat, R' a_hat)
            per ball, so that a branch sign s gives w = s a_hat + R b_hat.
        ball_count: Number of balls.
        varying: For each time-varying constraint term: its index and its blocks' layouts.
        rotations: R_1, R_2 of eq. (12) with the solver's tightened delta.
        plugin_rows: Row ranges of the constraint terms' zero, nonneg and soc blocks.
        plugin_soc_dims: Sizes of the terms' second-order cones, in row order.
        plugin_block: The constraint terms' entries of A alone, as (positions in
            ``A.data``, columns, rows counted in zero, nonneg, soc order), so that the small
            problems read them without slicing A.
        tangent_pos: With ``contraction = "cone"``: positions in ``A.data`` of every tangent
            cone's t row, (2N(K-1), 6), columns nu^(k-1) then nu^k; else empty.
        tangent_maps: [H_n | R_j H_n] for j = 1, 2 and every wheel, shape (2, N, 2, 6).
        hold_maps: (S_nu, S_e) with ``cost_map`` times the plans holding e_x, e_y, e_omega
            equal to ``S_nu + S_e @ move'`` for a step's pose map ``move`` (the errors of a
            held velocity grow by one move per period), each of shape (rows of cost_map, 3).
    """

    K: int
    n: int
    m: int
    P: sp.csc_matrix
    A: sp.csc_matrix
    perm: np.ndarray
    coo_vals: Array
    cones: tuple[ConeSpec, ...]
    b_const: Array
    rot_idx: np.ndarray
    step1_idx: np.ndarray
    rot_pos: np.ndarray
    step1_pos: np.ndarray
    dyn_om_pos: np.ndarray
    dyn_psi_pos: np.ndarray
    step1_maps: Array
    step1_row0: int
    ball_row0: int
    Mu: sp.csr_array
    prox_map: Matrix
    cost_matrices: tuple[sp.csr_array, ...]
    cost_weights: tuple[Array, ...]
    cost_map: Matrix
    cost_w: Array
    q_map: Matrix
    ball_map: Matrix
    ball_prev_map: Matrix
    ball_count: int
    varying: tuple[tuple[int, tuple[VaryingBlock, ...]], ...]
    rotations: tuple[Array, Array]
    plugin_rows: tuple[tuple[int, int], tuple[int, int], tuple[int, int]]
    plugin_soc_dims: tuple[int, ...]
    plugin_block: tuple[np.ndarray, np.ndarray, np.ndarray]
    tangent_pos: np.ndarray
    tangent_maps: Array
    hold_maps: tuple[Array, Array]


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
        x_stop: The decision vector of stopping now (nu^1..nu^K = 0), as :func:`complete`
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


def horizon_for(
    model: Model, nu0: Array, pose0: Array, reference: Array, turn_rates: Array | None = None
) -> Horizon:
    """Handles of one horizon (reference has K+1 rows: xi_r at t_0..t_K)."""
    return Horizon(
        model.K, model.tau, model.positions, nu0, pose0, reference, turn_rates, model.plant
    )


def _blocks(cones: list[Cone] | tuple[Cone, ...], n: int) -> list[Block]:
    """The cones a term returned as COO blocks, checked: a Cone each, written on the whole
    decision vector (n columns), its rows and constant agreeing, every number finite."""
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
        coo = sp.coo_array(M)
        # one sum per block: finite only if every entry is
        if not math.isfinite(float(coo.data.sum()) + float(c.sum())):
            what = "M" if not np.isfinite(coo.data).all() else "c"
            raise PluginError(
                f"returned cone {j} with a NaN or infinite entry in its {what} from cones()"
            )
        out.append(Block(cone.kind, cone.dim, coo.row, coo.col, -coo.data, c.copy()))
    return out


def _term_blocks(model: Model, h: Horizon) -> list[list[Block]]:
    return [_term_blocks_one(model, t, h) for t in range(len(model.constraints))]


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
        theirs = _term_blocks_one(model, t, other)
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


def build_structure(model: Model, h: Horizon) -> Structure:
    """Compile the pattern and constant data for one horizon length (done once per K).

    Args:
        model: The planner model.
        h: Handles of any step with this horizon (constants are not kept, except for
            time-invariant plugin terms).
    """
    K, N = model.K, model.N
    n = 6 * K
    H = model.H
    term_blocks = _term_blocks(model, h)
    other = _perturbed(h)
    _check_invariance(model, other, term_blocks)
    for t, term in enumerate(model.constraints):
        if term.time_varying:
            theirs = _term_blocks_one(model, t, other)
            if [b.kind for b in theirs] != [b.kind for b in term_blocks[t]]:
                raise model.blame("constraint", t, "changes its cone blocks with the state")
            term_blocks[t] = [_union(a, b) for a, b in zip(term_blocks[t], theirs, strict=True)]

    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    vals: list[Array] = []
    cursor = 0  # running count of COO entries

    def add(r: np.ndarray, c: np.ndarray, v: Array) -> np.ndarray:
        nonlocal cursor
        rows.append(np.asarray(r, dtype=np.int64).ravel())
        cols.append(np.asarray(c, dtype=np.int64).ravel())
        vals.append(np.asarray(v, dtype=float).ravel())
        idx = np.arange(cursor, cursor + rows[-1].size)
        cursor += rows[-1].size
        return idx

    b_parts: list[Array] = []
    row = 0
    varying_offsets: dict[int, list[tuple[int, int, int, int, int, Block]]] = {}

    # -- zero block: dynamics (3K rows) -------------------------------------------------
    k = np.arange(K)
    comp = np.arange(3)
    eq_rows = 3 * k[:, None] + comp[None, :]
    add(eq_rows, 3 * K + eq_rows, np.ones((K, 3)))  # +e^k
    if K > 1:
        add(eq_rows[1:], 3 * K + eq_rows[:-1], -np.ones((K - 1, 3)))  # -e^(k-1)
        r = eq_rows[1:]
        nu_prev = 3 * (k[1:, None] - 1)
        rot_idx = add(
            np.stack([r[:, 0], r[:, 0], r[:, 1], r[:, 1]], axis=1),
            np.stack([nu_prev[:, 0], nu_prev[:, 0] + 1, nu_prev[:, 0], nu_prev[:, 0] + 1], 1),
            np.zeros((K - 1, 4)),
        ).reshape(K - 1, 4)
        add(r[:, 2], nu_prev[:, 0] + 2, -model.tau * np.ones(K - 1))
    else:
        rot_idx = np.zeros((0, 4), dtype=np.int64)
    dyn_om_idx = dyn_psi_idx = np.zeros((0, 2), dtype=np.int64)
    if K > 1 and model.prediction == "exact":
        # the linearised exact step also moves x, y with omega^(k-1) and e^(k-1)_psi; the
        # entries are in the pattern from the start (values set per iteration)
        xy = eq_rows[1:, :2]
        zeros = np.zeros((K - 1, 2))
        dyn_om_idx = add(xy, np.repeat(nu_prev + 2, 2, axis=1), zeros).reshape(K - 1, 2)
        psi_prev = 3 * K + 3 * (k[1:, None] - 1) + 2
        dyn_psi_idx = add(xy, np.repeat(psi_prev, 2, axis=1), zeros).reshape(K - 1, 2)
    b_parts.append(np.zeros(3 * K))
    row += 3 * K
    m_zero = 3 * K

    def add_plugin(kind: str) -> int:
        nonlocal row
        count = 0
        for t, blocks in enumerate(term_blocks):
            for j, blk in enumerate(blocks):
                if blk.kind != kind:
                    continue
                size = blk.b.size
                start = cursor
                add(row + blk.rows, blk.cols, blk.vals)
                varying_offsets.setdefault(t, []).append(
                    (j, row, start, blk.vals.size, blk.b.size, blk)
                )
                b_parts.append(blk.b)
                row += size
                count += size
        return count

    m_zero += add_plugin("zero")

    # -- nonneg block: step-1 half-planes (2N rows), then plugins ------------------------
    step1_row0 = row
    r1 = row + np.arange(2 * N)
    step1_idx = add(np.repeat(r1, 3), np.tile(np.arange(3), 2 * N), np.zeros(6 * N))
    step1_idx = step1_idx.reshape(2 * N, 3)
    b_parts.append(np.zeros(2 * N))
    row += 2 * N
    m_nonneg = 2 * N + add_plugin("nonneg")
    plugin_nonneg = (step1_row0 + 2 * N, row)

    # -- soc block: contracted balls (2N(K-1) cones of size 5), then plugins ------------
    ball_row0 = row
    cones: list[ConeSpec] = []
    if m_zero:
        cones.append(ConeSpec(ConeKind.ZERO, m_zero))
    cones.append(ConeSpec(ConeKind.NONNEG, m_nonneg))
    R_pair = steer_rotations(model.delta * (1.0 - SOLVER_TIGHTEN))
    RH = np.stack(R_pair)[:, None] @ H[None]  # R_j H_n, (2, N, 2, 3)
    tangent_idx = np.zeros((0, 6), dtype=np.int64)
    if K > 1 and model.contraction == "cone":
        # cone index (j, k, n) with k = 2..K; its rows: t = e'(a + R_j b), then a - R_j b (2)
        jj, kk, nn = np.meshgrid(np.arange(2), np.arange(2, K + 1), np.arange(N), indexing="ij")
        base = ball_row0 + 3 * np.arange(jj.size).reshape(jj.shape)
        both = np.concatenate([3 * (kk[..., None] - 2), 3 * (kk[..., None] - 1)], axis=-1)
        cols6 = (both[..., :, None] + np.arange(3)).reshape(*jj.shape, 6)
        tangent_idx = add(
            np.broadcast_to(base[..., None], cols6.shape), cols6, np.zeros(cols6.shape)
        ).reshape(-1, 6)
        r = base[..., None, None] + 1 + np.arange(2)[:, None] + np.zeros(3, dtype=int)
        for step, entries in ((kk - 1, -H[nn]), (kk, RH[jj, nn])):
            c = 3 * (step[..., None, None] - 1) + np.arange(3) + np.zeros((2, 1), dtype=int)
            add(r, c, entries)
        ncones = jj.size
        b_parts.append(np.zeros(3 * ncones))
        row += 3 * ncones
        cones.extend([ConeSpec(ConeKind.SOC, 3)] * ncones)
    elif K > 1:
        # ball index (j, k, n) with k = 2..K; its rows: t, a(2), b(2)
        jj, kk, nn = np.meshgrid(np.arange(2), np.arange(2, K + 1), np.arange(N), indexing="ij")
        base = ball_row0 + 5 * np.arange(jj.size).reshape(jj.shape)
        negH = -H[nn]  # (2, K-1, N, 2, 3)
        for part, step in ((1, kk - 1), (3, kk)):
            r = base[..., None, None] + part + np.arange(2)[:, None] + np.zeros(3, dtype=int)
            c = 3 * (step[..., None, None] - 1) + np.arange(3) + np.zeros((2, 1), dtype=int)
            add(r, c, negH)
        nballs = jj.size
        b_parts.append(np.zeros(5 * nballs))
        row += 5 * nballs
        cones.extend([ConeSpec(ConeKind.SOC, 5)] * nballs)
    soc_start = row
    soc_dims: list[int] = []
    for t, blocks in enumerate(term_blocks):
        for j, blk in enumerate(blocks):
            if blk.kind != "soc":
                continue
            soc_dims.extend([blk.dim] * (blk.b.size // blk.dim))
            start = cursor
            add(row + blk.rows, blk.cols, blk.vals)
            varying_offsets.setdefault(t, []).append(
                (j, row, start, blk.vals.size, blk.b.size, blk)
            )
            b_parts.append(blk.b)
            cones.extend([ConeSpec(ConeKind.SOC, blk.dim)] * (blk.b.size // blk.dim))
            row += blk.b.size
    m = row

    all_rows = np.concatenate(rows)
    all_cols = np.concatenate(cols)
    coo_vals = np.concatenate(vals)
    # Map assembly order to CSC order once; explicit zeros stay in the pattern.
    tag = sp.coo_matrix(
        (np.arange(1, coo_vals.size + 1, dtype=float), (all_rows, all_cols)), shape=(m, n)
    ).tocsc()
    tag.sort_indices()
    if tag.nnz != coo_vals.size:
        raise PluginError("two constraint entries share a position; a term wrote a row twice")
    perm = tag.data.astype(np.int64) - 1
    A = tag.copy()
    A.data = coo_vals[perm]

    # -- constant quadratic: cost squares + proximal term ---------------------------------
    squares = cost_squares(model, h)
    P = sp.csc_matrix((n, n))
    for sq in squares:
        P = P + 2.0 * (sq.expr.M.T @ sp.diags_array(sq.weights) @ sq.expr.M)
    Mu = h.increments().M
    P = P + 2.0 * model.rho * (Mu.T @ Mu)
    P = sp.triu(sp.csc_matrix(P), format="csc")
    P.sort_indices()
    weights = [sq.weights for sq in squares]
    stacked_M = sp.vstack([sq.expr.M for sq in squares] or [sp.csr_array((0, n))], format="csr")
    stacked_w = np.concatenate(weights) if weights else np.zeros(0)
    q_map = 2.0 * (stacked_M.T @ sp.diags_array(stacked_w))
    cone_mode = model.contraction == "cone"
    ball_map = _ball_map(model, R_pair) if not cone_mode else np.zeros((0, 3 * K))
    csc_pos = np.empty_like(perm)
    csc_pos[perm] = np.arange(perm.size)  # assembly position -> CSC position

    varying_list = []
    for t, term in enumerate(model.constraints):
        if not term.time_varying:
            continue
        metas = []
        for j, row0, coo0, ncoo, bsize, blk in varying_offsets.get(t, ()):
            keys = (row0 + blk.rows) * n + blk.cols
            order = np.argsort(keys)
            pos = csc_pos[np.arange(coo0, coo0 + ncoo)]
            metas.append(VaryingBlock(j, row0, bsize, keys[order], pos[order]))
        varying_list.append((t, tuple(metas)))
    varying = tuple(varying_list)
    return Structure(
        K=K,
        n=n,
        m=m,
        P=P,
        A=A,
        perm=perm,
        coo_vals=coo_vals,
        cones=tuple(cones),
        b_const=np.concatenate(b_parts) if b_parts else np.zeros(0),
        rot_idx=rot_idx,
        step1_idx=step1_idx,
        rot_pos=csc_pos[rot_idx],
        step1_pos=csc_pos[step1_idx],
        dyn_om_pos=csc_pos[dyn_om_idx],
        dyn_psi_pos=csc_pos[dyn_psi_idx],
        step1_maps=np.concatenate([R_pair[0].T @ model.H, R_pair[1].T @ model.H]),
        step1_row0=step1_row0,
        ball_row0=ball_row0,
        Mu=sp.csr_array(Mu),
        prox_map=_fast(2.0 * model.rho * (Mu.T @ Mu)[:, : 3 * K]),
        cost_matrices=tuple(sq.expr.M for sq in squares),
        cost_weights=tuple(weights),
        cost_map=_fast(stacked_M),
        cost_w=stacked_w,
        q_map=_fast(q_map),
        ball_map=ball_map,
        ball_prev_map=_ball_map(model, R_pair, previous_only=True),
        ball_count=0 if cone_mode else 2 * N * (K - 1),
        tangent_pos=csc_pos[tangent_idx],
        tangent_maps=np.concatenate([H[None].repeat(2, axis=0), RH], axis=-1),
        varying=varying,
        rotations=R_pair,
        plugin_rows=((3 * K, m_zero), plugin_nonneg, (soc_start, m)),
        plugin_soc_dims=tuple(soc_dims),
        plugin_block=_plugin_block(A, ((3 * K, m_zero), plugin_nonneg, (soc_start, m))),
        hold_maps=_hold_maps(stacked_M, K),
    )


def _hold_maps(cost_map: sp.csr_array, K: int) -> tuple[Array, Array]:
    """(S_nu, S_e) of :attr:`Structure.hold_maps`: a velocity held from step 1 on is nu at
    every step, and moves the error of step k + 1 by k moves (step 1's is nu^0's)."""
    C = cost_map.toarray().reshape(cost_map.shape[0], 2, K, 3)  # (rows, nu | e, k, xyw)
    S_nu = C[:, 0].sum(axis=1)
    S_e = np.einsum("rki,k->ri", C[:, 1], np.arange(K, dtype=float))
    return S_nu, S_e


def _plugin_block(
    A: sp.csc_matrix, ranges: tuple[tuple[int, int], ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the constraint terms' entries live in ``A.data``, with their column and row."""
    rows = A.indices
    cols = np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))
    local = np.full(A.shape[0], -1, dtype=np.int64)
    offset = 0
    for r0, r1 in ranges:
        local[r0:r1] = offset + np.arange(r1 - r0)
        offset += r1 - r0
    pos = np.flatnonzero(local[rows] >= 0)
    return pos, cols[pos].astype(np.int64), local[rows[pos]]


def _ball_map(model: Model, rotations: tuple[Array, Array], previous_only: bool = False) -> Matrix:
    """Linear map nu_hat -> -(w, R' w) of every ball, in ball order.

    For ball (j, k, n): w = H_n nu_hat^(k-1) + R_j H_n nu_hat^k (eq. 15 expanded);
    ``previous_only``: the first part alone, w = H_n nu_hat^(k-1).
    """
    K, N = model.K, model.N
    if K < 2:
        return np.zeros((0, 3 * K))
    R = np.stack(rotations)[:, None]  # (j, 1, 2, 2)
    Rt = R.transpose(0, 1, 3, 2)
    RH = R @ model.H  # R_j H_n, (j, n, 2, 3)
    RtH = Rt @ model.H  # R_j' H_n
    RtRH = Rt @ RH  # R_j' R_j H_n (= H_n up to rounding)
    # ball (j, k, n) rows: w (2) then R_j' w (2); columns: steps k-1 and k of nu_hat
    M = np.zeros((2, K - 1, N, 4, K, 3))
    i = np.arange(K - 1)  # k - 2
    M[:, i, :, :2, i, :] = model.H[None, None]
    M[:, i, :, 2:, i, :] = RtH[None]
    if not previous_only:
        M[:, i, :, :2, i + 1, :] = RH[None]
        M[:, i, :, 2:, i + 1, :] = RtRH[None]
    return _fast(sp.csr_array(-M.reshape(-1, 3 * K)))


def step_directions_rows(model: Model, s: Structure, directions: Array) -> Array:
    """Coefficients of the step-1 half-planes (R_j d_n)' H_n nu^1 >= 0, shape (2N, 3)."""
    # (R_j d)' H = d' (R_j' H): one batched product with the precomputed R_j' H_n
    d = np.concatenate([directions, directions])[:, None, :]  # (2N, 1, 2)
    return np.asarray((d @ s.step1_maps)[:, 0, :])


def redirect(model: Model, s: Structure, step: StepData, directions: Array) -> StepData:
    """``step`` with other step-1 headings: only the half-plane rows of A change."""
    A_data = step.A_data.copy()
    A_data[s.step1_pos] = -step_directions_rows(model, s, directions)
    return replace(step, A_data=A_data)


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
        blocks = _term_blocks_one(model, t, h)
        if len(blocks) != len(metas):
            raise model.blame("constraint", t, "changed its number of cone blocks")
        for meta in metas:
            blk = blocks[meta.index]
            new = (meta.row0 + blk.rows) * s.n + blk.cols
            at = np.minimum(np.searchsorted(meta.keys, new), meta.keys.size - 1)
            if blk.b.size != meta.b_size or np.any(meta.keys[at] != new):
                raise model.blame("constraint", t, "changed its sparsity between steps")
            A_data[meta.positions] = 0.0  # entries this state leaves out are zeros
            A_data[meta.positions[at]] = blk.vals
            b[meta.row0 : meta.row0 + meta.b_size] = blk.b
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


def _term_blocks_one(model: Model, t: int, h: Horizon) -> list[Block]:
    term = model.constraints[t]
    inputs = Inputs()
    mine = h.guarded(inputs)

    def cones() -> list[Block] | str:
        try:
            return _blocks(list(term.cones(mine)), h.n)
        except PluginError as err:  # what _blocks found wrong with the cones returned
            return err.message

    blocks = plugin_call(cones, model._blamer("constraint", t), "cones()", inputs)
    if isinstance(blocks, str):
        raise model.blame("constraint", t, blocks)
    for b in blocks:
        if b.cols.size and b.cols.max() >= h.n:
            raise model.blame("constraint", t, "wrote outside the decision vector")
    return blocks


def relinearise(model: Model, s: Structure, step: StepData, nu_hat: Array) -> tuple[Array, Array]:
    """A's values and b of the exact prediction's dynamics, linearised about ``nu_hat``.

    e^k = e^(k-1) + F(psi^(k-1), nu^(k-1)) - (xi_r^k - xi_r^(k-1)), F the plant's pose change
    (:func:`swmr_cli.motion.linearised_moves`) and psi^(k-1) = psi_r^(k-1) + e^(k-1)_psi, is
    replaced by its first-order expansion about the iterate's headings and velocities: the
    subproblem stays a convex program, and at ``nu_hat`` its errors are the exact ones of
    :func:`complete`.

    Returns:
        (A_data, b): b with the dynamics rows set (the balls are filled by
        :func:`iteration_data`).
    """
    K, tau = model.K, model.tau
    A_data = step.A_data.copy()
    b = step.b.copy()
    if K < 2:
        return A_data, b
    h = step.horizon
    moved = nu_hat[:-1]  # nu^1..nu^(K-1), the velocities the subproblem moves
    # psi-hat^1..psi-hat^(K-1) = psi_0 + tau * (omega^0 + ... + omega-hat^(k-1))
    turn = np.empty(K - 1)
    turn[0] = h.nu0[2]
    turn[1:] = moved[:-1, 2]
    headings = h.pose0[2] + tau * np.cumsum(turn)
    _, J_v, J_om, J_psi = motion.linearised_moves(headings, moved, tau, model.plant)
    A_data[s.rot_pos] = -J_v.reshape(K - 1, 4)
    A_data[s.dyn_om_pos] = -J_om
    A_data[s.dyn_psi_pos] = -J_psi
    # rows e^2..e^K, x and y: b holds xi_r^(k-1) - xi_r^k; F_hat - J_v v_hat = 0, so what
    # stays of the expansion's constant is -J_om omega_hat + J_psi (psi_r^(k-1) - psi_hat^(k-1))
    rows = b[3 : 3 * K].reshape(K - 1, 3)
    rows[:, :2] += J_psi * (h.reference[1:-1, 2] - headings)[:, None] - J_om * moved[:, 2:3]
    return A_data, b


def iteration_data(
    model: Model,
    s: Structure,
    step: StepData,
    nu_hat: Array,
    b_base: Array | None = None,
    signs: Array | None = None,
) -> tuple[Array, Array]:
    """b and q of the contracted subproblem Q^K(u_hat) of eq. (17).

    Args:
        nu_hat: The current iterate as velocities nu_hat^1..nu_hat^K, shape (K, 3).
        b_base: b with everything but the balls filled, if not ``step.b`` (the exact
            prediction's, from :func:`relinearise`; it is written in place).
        signs: Branch of every wheel at steps 2..K, shape (K-1, N): +1 the cone about
            z_n^(k-1), -1 the cone about -z_n^(k-1) (reversible wheels); None: all +1.

    Returns:
        (b, q) for Clarabel.
    """
    flat = nu_hat.ravel()
    b = step.b if b_base is None else b_base
    if s.ball_count:
        b = b.copy() if b_base is None else b
        wr = s.ball_map @ flat  # per ball: -w (2), -R' w (2)
        row0, count = s.ball_row0, s.ball_count
        balls = b[row0 : row0 + 5 * count].reshape(count, 5)
        if signs is not None and (signs < 0.0).any():
            # w = s a_hat + R b_hat, and the a rows take -s w (see the module docstring)
            sb = np.tile(np.asarray(signs, dtype=float).ravel(), 2)[:, None]  # balls (j, k, n)
            W = wr.reshape(count, 4) + (sb - 1.0) * (s.ball_prev_map @ flat).reshape(count, 4)
            balls[:, 1:3] = sb * W[:, :2]
            balls[:, 3:] = W[:, 2:]
            balls[:, 0] = np.hypot(W[:, 0], W[:, 1])
        else:
            balls[:, 1:] = wr.reshape(count, 4)
            balls[:, 0] = np.hypot(wr[0::4], wr[1::4])
    q = step.q - s.prox_map @ flat
    return b, q


def iteration_matrix(s: Structure, step: StepData, nu_hat: Array) -> Array | None:
    """Values of A for the tangent cones about ``nu_hat`` (None with the ball contraction,
    whose A never changes within a period).

    The steering cone a' R_j b >= 0 of eq. (12) is ||a - R_j b|| <= ||a + R_j b||; the right
    side is convex, so its linearisation e'(a + R_j b), e = w / ||w||, w = a_hat + R_j b_hat,
    is a lower bound and ||a - R_j b|| <= e'(a + R_j b) is a convex subset of the cone that
    holds at the iterate and is tangent to the cone's boundary there. Unlike Prop. 1's ball
    (the subset of points within ||w|| of w), it does not bound the step.
    """
    if not s.tangent_pos.size:
        return None
    G = s.tangent_maps  # (2, N, 2, 6)
    X = np.concatenate([nu_hat[:-1], nu_hat[1:]], axis=1)  # (nu_hat^(k-1), nu_hat^k), (K-1, 6)
    w = np.einsum("jnab,kb->jkna", G, X)
    norm = np.hypot(w[..., 0], w[..., 1])
    # a wheel at rest at both steps: any unit e gives a convex subset of the cone holding 0
    flat = norm <= 1e-12
    e = w / np.where(flat, 1.0, norm)[..., None]
    if flat.any():
        e[flat] = (1.0, 0.0)
    coef = np.einsum("jkna,jnab->jknb", e, G)
    A_data = step.A_data.copy()
    A_data[s.tangent_pos] = -coef.reshape(-1, 6)
    return A_data


def complete(model: Model, step: StepData, nu: Array) -> Array:
    """The full decision vector for velocities nu^1..nu^K with the exact errors of the
    prediction: eq. (19) (``first_order``), or the plant's integrator along the plan's own
    headings (``exact``; then g of this vector is the cost being minimised)."""
    h = step.horizon
    nus = np.concatenate([h.nu0[None], nu[:-1]])  # nu^0..nu^(K-1)
    if model.prediction == "exact":
        e = motion.rollout(h.pose0, nus, model.tau, model.plant) - h.reference[1:]
    else:
        e = step.e_offset + np.add.accumulate(nus @ step.move, axis=0)
    return np.concatenate([nu.ravel(), e.ravel()])


def predicted_poses(step: StepData, nu: Array) -> Array:
    """xi^1..xi^K for velocities nu^1..nu^K at the pose handles' headings, shape (K, 3).

    With the ``exact`` plant each period's arc is the plan's own (the handles take it at the
    scheduled turn rate), so xi^1 and xi^2 are the poses the plant reaches.
    """
    h = step.horizon
    nus = np.concatenate([h.nu0[None], nu[:-1]])
    if h.plant == "exact" and h.turn_rates is not None:
        moves = motion.moves(h.headings(), nus, h.tau, h.plant)
    else:
        moves = np.einsum("lij,lj->li", h.pose_steps(), nus)
    return np.asarray(h.pose0 + np.cumsum(moves, axis=0))


def cost_value(step: StepData, x: Array) -> float:
    """g at a decision vector: sum of the cost terms' weighted squares."""
    r = step.cost_map @ x + step.cost_c
    return float(step.cost_w @ (r * r))


def conic_program(s: Structure, A_data: Array, b: Array, q: Array) -> ConicProgram:
    """The backend-neutral program of one subproblem (pattern and P from the structure)."""
    A = s.A.copy()
    A.data = A_data
    return ConicProgram(s.P, q, A, b, s.cones)


def small_program_data(
    s: Structure,
    step: StepData,
    x0: Array,
    T: Array,
    P: Array,
    q: Array,
    extra: list[tuple[Array, Array]],
    margin: float,
    dedupe: bool = True,
) -> ConicProgram:
    """A small problem over theta: min 1/2 theta' P theta + q' theta for plans x = x0 + T theta
    that meet every constraint term strictly, and extra rows ``G theta <= h`` given as (G, h).

    Inequalities and cone radii that theta moves are tightened by ``margin``; a row fixed by
    the state (e.g. one on xi^1, already decided by nu^0) holds or not whatever theta is.
    The steering cones are not included: the caller's plans keep them by construction.
    Rows and cones that repeat (a velocity held over the horizon meets the same limit at
    every step) and fixed rows that hold are dropped: the feasible set is the same
    (``dedupe=False`` keeps them, for comparison).
    """
    (z0, z1), (n0, n1), (c0, c1) = s.plugin_rows
    pos, idx, row_of = s.plugin_block
    nz, nn = z1 - z0, n1 - n0
    R = nz + nn + (c1 - c0)
    vals = step.A_data[pos]
    # A x + s = b with x = x0 + T theta: A T theta + s = b - A x0, summed row by row
    terms = vals[:, None] * T[idx]
    AT = np.empty((R, T.shape[1]))
    for j in range(T.shape[1]):
        AT[:, j] = np.bincount(row_of, weights=terms[:, j], minlength=R)
    Ax0 = np.bincount(row_of, weights=vals * x0[idx], minlength=R)
    rhs: Array = np.concatenate([step.b[z0:z1], step.b[n0:n1], step.b[c0:c1]]) - Ax0
    parts_A: list[Array] = []
    parts_b: list[Array] = []
    cones: list[ConeSpec] = []
    if nz:
        Az, bz = _unique_rows(AT[:nz], rhs[:nz], dedupe)
        parts_A.append(Az)
        parts_b.append(bz)
        cones.append(ConeSpec(ConeKind.ZERO, bz.size))
    An, bn = AT[nz : nz + nn], rhs[nz : nz + nn]
    moved = np.abs(An).sum(axis=1) > 0.0
    keep = moved | (bn < 0.0) | (not dedupe)  # a fixed row that holds says nothing
    An, bn = _unique_rows(An[keep], bn[keep] - margin * moved[keep], dedupe)
    rows_nn = [An, *(G for G, _ in extra)]
    b_nn = [bn, *(h for _, h in extra)]
    parts_A.append(np.vstack(rows_nn))
    parts_b.append(np.concatenate(b_nn))
    cones.append(ConeSpec(ConeKind.NONNEG, parts_b[-1].size))
    row = nz + nn
    dims = np.asarray(s.plugin_soc_dims, dtype=np.int64)
    for dim in np.unique(dims):  # cones of one size as one block, each cone a row of it
        starts = row + np.concatenate([[0], np.cumsum(dims)[:-1]])[dims == dim]
        sel = starts[:, None] + np.arange(dim)
        Ac = AT[sel]  # (cones, dim, J)
        bc = rhs[sel].copy()  # (cones, dim)
        moves = np.abs(Ac).sum(axis=(1, 2)) > 0.0
        holds = bc[:, 0] >= np.linalg.norm(bc[:, 1:], axis=1)
        keep = moves | ~holds | (not dedupe)
        bc[:, 0] -= margin * moves  # tighten the radius of every cone theta moves
        J = Ac.shape[2]
        flat = np.concatenate([Ac[keep].reshape(-1, dim * J), bc[keep]], axis=1)
        if dedupe:
            flat = _distinct(flat)
        parts_A.append(flat[:, : dim * J].reshape(-1, J))
        parts_b.append(flat[:, dim * J :].reshape(-1))
        cones.extend([ConeSpec(ConeKind.SOC, int(dim))] * flat.shape[0])
    return ConicProgram(
        _dense_csc(np.triu(P)),
        q,
        _dense_csc(np.vstack(parts_A)),
        np.concatenate(parts_b),
        tuple(cones),
    )


def _dense_csc(D: Array) -> sp.csc_matrix:
    """A small dense matrix as CSC with every entry stored (cheaper than scipy's conversion)."""
    m, n = D.shape
    return sp.csc_matrix(
        (
            np.asarray(D, dtype=float).ravel(order="F"),
            np.tile(np.arange(m), n),
            np.arange(0, m * n + 1, m),
        ),
        shape=(m, n),
    )


def _unique_rows(A: Array, b: Array, dedupe: bool = True) -> tuple[Array, Array]:
    """Rows of (A, b) without repeats."""
    if not (b.size and dedupe):
        return A, b
    both = _distinct(np.column_stack([A, b]))
    return both[:, :-1], both[:, -1]


def _distinct(rows: Array) -> Array:
    """The distinct rows, in their first order (bit-for-bit comparison of each row)."""
    flat = np.ascontiguousarray(rows)
    keys = flat.view(np.dtype((np.void, flat.dtype.itemsize * flat.shape[1]))).ravel()
    _, first = np.unique(keys, return_index=True)
    return flat[np.sort(first)]
