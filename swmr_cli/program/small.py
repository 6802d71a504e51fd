"""The small programs of the first-iterate strategies: a plan map x = x0 + T theta, the constraint
terms' rows restricted to it."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..backends import ConeKind, ConeSpec, ConicProgram
from ..terms import Array
from .step import StepData
from .structure import Structure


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
