"""What is fixed for a model and horizon: the program's pattern, cones, P and the maps that
refresh its numbers (built once per K)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, TypeAlias

import numpy as np
import scipy.sparse as sp

from ..backends import ConeKind, ConeSpec
from ..expressions import Horizon
from ..kinematics import steer_rotations
from ..model.build import Model
from ..terms import Array
from .assembly import RowAssembler, ball_rows, dynamics_rows, step1_rows, tangent_rows
from .plugin_blocks import Memo, VaryingBlock, checked_term_blocks, cost_squares, varying_layouts

#: Matrices with at most this many entries are kept dense: for the small blocks of a typical
#: horizon a dense numpy product is several times faster than a scipy sparse one.
DENSE_LIMIT = 20_000


#: A dense ndarray or a scipy CSR array (scipy ships no type information, hence Any).
Matrix: TypeAlias = Any


def _dense_if_small(M: sp.sparray | sp.spmatrix) -> Matrix:
    """The same matrix as dense when small, CSR otherwise."""
    rows, cols = M.shape
    return M.toarray() if rows * cols <= DENSE_LIMIT else sp.csr_array(M)


#: Relative tightening of the core's steering limit inside the solver, so that an interior-point
#: solution sitting on its boundary still lies strictly inside the true limit.
SOLVER_TIGHTEN = 1e-6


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
        block_memo: The time-varying terms' matrices as they returned them last, with their
            COO triplets (see :func:`.plugin_blocks.term_blocks`): filled as the periods run.
        write_memo: Per time-varying block, (rows, cols, positions in its compiled pattern)
            of the triplets written last (see :mod:`.step`): the same triplets
            are placed without searching the pattern again.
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
    block_memo: Memo = field(default_factory=dict, compare=False, repr=False)
    write_memo: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = field(
        default_factory=dict, compare=False, repr=False
    )


def horizon_for(
    model: Model, nu0: Array, pose0: Array, reference: Array, turn_rates: Array | None = None
) -> Horizon:
    """Handles of one horizon (reference has K+1 rows: xi_r at t_0..t_K)."""
    return Horizon(
        model.K, model.tau, model.positions, nu0, pose0, reference, turn_rates, model.plant
    )


def build_structure(model: Model, h: Horizon) -> Structure:
    """Compile the pattern and constant data for one horizon length (done once per K).

    Args:
        model: The planner model.
        h: Handles of any step with this horizon (constants are not kept, except for
            time-invariant plugin terms).
    """
    K, N, H = model.K, model.N, model.H
    n = 6 * K
    term_blocks = checked_term_blocks(model, h)
    asm = RowAssembler(n)
    dyn = dynamics_rows(asm, model)
    m_zero = 3 * K + asm.plugin_blocks(term_blocks, "zero")
    step1_row0, step1_idx = step1_rows(asm, N)
    m_nonneg = 2 * N + asm.plugin_blocks(term_blocks, "nonneg")
    plugin_nonneg = (step1_row0 + 2 * N, asm.row)
    ball_row0 = asm.row
    if m_zero:
        asm.cones.append(ConeSpec(ConeKind.ZERO, m_zero))
    asm.cones.append(ConeSpec(ConeKind.NONNEG, m_nonneg))
    R_pair = steer_rotations(model.delta * (1.0 - SOLVER_TIGHTEN))
    RH = np.stack(R_pair)[:, None] @ H[None]  # R_j H_n, (2, N, 2, 3)
    cone_mode = model.contraction == "cone"
    tangent_idx = np.zeros((0, 6), dtype=np.int64)
    if K > 1 and cone_mode:
        tangent_idx = tangent_rows(asm, model, RH)
    elif K > 1:
        ball_rows(asm, model)
    soc_start = asm.row
    soc_dims_start = len(asm.cones)
    asm.plugin_blocks(term_blocks, "soc")
    soc_dims = tuple(c.dim for c in asm.cones[soc_dims_start:])
    m = asm.row
    A, perm, coo_vals, csc_pos, b_const = asm.finish()
    cost = _quadratic(model, h)
    plugin_rows = ((3 * K, m_zero), plugin_nonneg, (soc_start, m))
    return Structure(
        K=K,
        n=n,
        m=m,
        P=cost.P,
        A=A,
        perm=perm,
        coo_vals=coo_vals,
        cones=tuple(asm.cones),
        b_const=b_const,
        rot_idx=dyn.rot,
        step1_idx=step1_idx,
        rot_pos=csc_pos[dyn.rot],
        step1_pos=csc_pos[step1_idx],
        dyn_om_pos=csc_pos[dyn.omega],
        dyn_psi_pos=csc_pos[dyn.psi],
        step1_maps=np.concatenate([R_pair[0].T @ model.H, R_pair[1].T @ model.H]),
        step1_row0=step1_row0,
        ball_row0=ball_row0,
        Mu=sp.csr_array(cost.Mu),
        prox_map=_dense_if_small(2.0 * model.rho * (cost.Mu.T @ cost.Mu)[:, : 3 * K]),
        cost_matrices=cost.matrices,
        cost_weights=cost.weights,
        cost_map=_dense_if_small(cost.stacked),
        cost_w=cost.stacked_w,
        q_map=_dense_if_small(2.0 * (cost.stacked.T @ sp.diags_array(cost.stacked_w))),
        ball_map=_ball_map(model, R_pair) if not cone_mode else np.zeros((0, 3 * K)),
        ball_prev_map=_ball_map(model, R_pair, previous_only=True),
        ball_count=0 if cone_mode else 2 * N * (K - 1),
        tangent_pos=csc_pos[tangent_idx],
        tangent_maps=np.concatenate([H[None].repeat(2, axis=0), RH], axis=-1),
        varying=varying_layouts(model, asm.placed, csc_pos, n),
        rotations=R_pair,
        plugin_rows=plugin_rows,
        plugin_soc_dims=soc_dims,
        plugin_block=_plugin_block(A, plugin_rows),
        hold_maps=_hold_maps(cost.stacked, K),
    )


@dataclass(frozen=True)
class _Cost:
    """The constant quadratic of the program: the cost squares and the proximal term."""

    P: sp.csc_matrix  # upper triangle
    Mu: sp.sparray  # the increments u = Mu x + cu
    matrices: tuple[sp.csr_array, ...]
    weights: tuple[Array, ...]
    stacked: sp.csr_array  # every square's M
    stacked_w: Array


def _quadratic(model: Model, h: Horizon) -> _Cost:
    """P of eq. (17): 2 M'WM of every cost square plus the proximal 2 rho Mu'Mu."""
    n = 6 * model.K
    squares = cost_squares(model, h)
    P = sp.csc_matrix((n, n))
    for sq in squares:
        P = P + 2.0 * (sq.expr.M.T @ sp.diags_array(sq.weights) @ sq.expr.M)
    Mu = h.increments().M
    P = P + 2.0 * model.rho * (Mu.T @ Mu)
    P = sp.triu(sp.csc_matrix(P), format="csc")
    P.sort_indices()
    weights = tuple(sq.weights for sq in squares)
    stacked = sp.vstack([sq.expr.M for sq in squares] or [sp.csr_array((0, n))], format="csr")
    stacked_w = np.concatenate(weights) if weights else np.zeros(0)
    return _Cost(P, Mu, tuple(sq.expr.M for sq in squares), weights, stacked, stacked_w)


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
    return _dense_if_small(sp.csr_array(-M.reshape(-1, 3 * K)))
