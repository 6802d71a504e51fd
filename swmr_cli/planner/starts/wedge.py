"""The wedge: velocities that keep every wheel within delta/2 of its heading, and the QP over it
solved exactly without a solver."""

from __future__ import annotations

import contextlib
import math
from functools import lru_cache

import numpy as np

from ...kinematics import stacked_rotations
from ...model.build import Model
from ...terms import Array


def wedge(model: Model, directions: Array) -> Array:
    """Rows G with G nu >= 0 iff every wheel's velocity lies within delta/2 of its heading:
    row (j, n) is (R_j d_n)' H_n (two batched products: einsum costs several times more)."""
    N = model.N
    Rd = (directions @ stacked_rotations(0.5 * model.delta)).reshape(N, 2, 1, 2)  # (n, j, 1, xy)
    return (Rd @ model.H[:, None]).reshape(N, 2, 3).transpose(1, 0, 2).reshape(2 * N, 3)


@lru_cache(maxsize=8)
def _pairs(m: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair i < j of m rows (numpy's triu_indices costs more than the rest of a solve)."""
    return np.triu_indices(m, 1)


def _cross(a: Array, b: Array) -> Array:
    """Row-wise cross products of (m, 3) arrays (np.cross costs ten times as much here)."""
    out = np.empty(a.shape)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def wedge_qp(P: Array, q: Array, G: Array, free: Array | None = None) -> Array | None:
    """argmin 1/2 x'Px + q'x over velocities x (3,) with G x >= 0, P positive definite.

    The feasible set is a polyhedral cone with its apex at 0 (e.g. every wheel within delta/2
    of its heading, :func:`wedge`), so the minimiser is the apex, the free minimiser, or the
    minimiser on one row's plane or on the line where two rows' planes meet (in three
    dimensions a face of the cone lies in at most two of them). Every such candidate is
    computed at once and the feasible one of least cost is the answer: no solver, no
    iterations. Each candidate meets its own rows by construction (on a plane x = B y, B an
    orthonormal basis of it; on a line x = t (G_i x G_j)), never through P^-1, so a P that
    hardly weighs one direction (a cost blind to it, the held QP's 1e-6 ridge alone) leaves
    them exact; the other rows are checked to rounding (G x >= -1e-12 |G_i| |x|).

    Args:
        free: -P^-1 q, if the caller has it.

    Returns:
        The minimiser, or None when the numbers are not finite or no candidate is.
    """
    if not math.isfinite(float(P.sum() + q.sum() + G.sum())):  # finite only if every entry is
        return None
    norms = np.hypot.reduce(G, axis=1)
    rows = norms > 0.0  # a zero row holds everywhere: it bounds nothing
    G, norms = G[rows], norms[rows]
    cands: list[Array] = [np.zeros((1, 3))]
    if free is not None:
        cands.append(free[None])
    else:
        with contextlib.suppress(np.linalg.LinAlgError):  # singular: the faces still answer
            cands.append(np.asarray(np.linalg.solve(P, -q), dtype=float)[None])
    if G.shape[0]:
        # each row's plane: an orthonormal basis (b1, b2) of the vectors it is zero on
        n = G / norms[:, None]
        b1 = _cross(n, np.eye(3)[np.argmin(np.abs(n), axis=1)])
        b1 /= np.hypot.reduce(b1, axis=1)[:, None]
        B = np.stack([b1, _cross(n, b1)], axis=2)  # (m, 3, 2)
        M = B.transpose(0, 2, 1) @ P @ B  # B'PB, positive definite
        r = -(q @ B)  # (m, 2)
        det = M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            y = np.stack(
                [
                    (M[:, 1, 1] * r[:, 0] - M[:, 0, 1] * r[:, 1]) / det,
                    (M[:, 0, 0] * r[:, 1] - M[:, 0, 1] * r[:, 0]) / det,
                ],
                axis=1,
            )
        cands.append((B @ y[:, :, None])[:, :, 0])
        # each pair of rows whose planes meet in a line: the minimiser on that line
        i, j = _pairs(G.shape[0])
        U = _cross(G[i], G[j])
        meet = np.hypot.reduce(U, axis=1) > 1e-12 * norms[i] * norms[j]
        U = U[meet]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -(U @ q) / ((U @ P) * U).sum(axis=1)
        cands.append(U * t[:, None])
    X = np.concatenate(cands)
    tol = 1e-12 * norms * np.hypot.reduce(X, axis=1)[:, None]
    ok = np.isfinite(X).all(axis=1) & np.all(X @ G.T + tol >= 0.0, axis=1)
    cost = 0.5 * ((X @ P) * X).sum(axis=1) + X @ q
    cost[~ok] = np.inf
    best = int(np.argmin(cost))
    return X[best] if np.isfinite(cost[best]) else None
