"""The wedge: velocities that keep every wheel within delta/2 of its heading, and the QP over it
solved exactly without a solver."""

from __future__ import annotations

import contextlib
from functools import lru_cache

import numpy as np

from ... import kernels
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


def _dot(a: Array, b: Array) -> Array:
    """Row-wise a . b of (m, 3) arrays (b may be one row), as (a0 b0 + a1 b1) + a2 b2."""
    return np.asarray(a[:, 0] * b[..., 0] + a[:, 1] * b[..., 1] + a[:, 2] * b[..., 2])


def _apply(P: Array, x: Array) -> Array:
    """Row-wise P x of (m, 3) rows x, each entry (P_i0 x0 + P_i1 x1) + P_i2 x2."""
    out = np.empty(x.shape)
    for i in range(3):
        out[:, i] = P[i, 0] * x[:, 0] + P[i, 1] * x[:, 1] + P[i, 2] * x[:, 2]
    return out


def _norms(x: Array) -> Array:
    """Row-wise Euclidean norms of (m, 3) rows, as hypot(hypot(x0, x1), x2)."""
    return np.asarray(np.hypot(np.hypot(x[:, 0], x[:, 1]), x[:, 2]))


def wedge_qp(P: Array, q: Array, G: Array, free: Array | None = None) -> Array | None:
    """argmin 1/2 x'Px + q'x over velocities x (3,) with G x >= 0, P positive definite.

    The feasible set is a polyhedral cone with its apex at 0 (e.g. every wheel within delta/2
    of its heading, :func:`wedge`), so the minimiser is the apex, the free minimiser, or the
    minimiser on one row's plane or on the line where two rows' planes meet (in three
    dimensions a face of the cone lies in at most two of them). Every such candidate is
    computed and the feasible one of least cost is the answer (the first of equals): no
    solver, no iterations. Each candidate meets its own rows by construction (on a plane
    x = B y, B an orthonormal basis of it; on a line x = t (G_i x G_j)), never through P^-1,
    so a P that hardly weighs one direction (a cost blind to it, the held QP's 1e-6 ridge
    alone) leaves them exact; the other rows are checked to rounding (G x >= -1e-12 |G_i| |x|).

    Compiled (``swmr_cli.kernels``: ``wedge_qp``, the same operations in the same order, so
    the same bits) where the kernels are built; :func:`_wedge_qp` otherwise.

    Args:
        P: Symmetric, shape (3, 3).
        free: -P^-1 q, if the caller has it (else solved here; left out when P is singular).

    Returns:
        The minimiser, or None when the numbers are not finite or no candidate is.
    """
    if free is None:
        # singular: the faces still answer
        with contextlib.suppress(np.linalg.LinAlgError), np.errstate(all="ignore"):
            free = np.asarray(np.linalg.solve(P, -q), dtype=float)
    C = kernels.compiled
    if C is not None:
        out = np.empty(3)
        try:
            return out if C.wedge_qp(out, P, q, G, free) else None
        except kernels.REFUSED:  # not float64 or not contiguous: the Python below
            pass
    return _wedge_qp(P, q, G, free)


def _wedge_qp(P: Array, q: Array, G: Array, free: Array | None) -> Array | None:
    """:func:`wedge_qp`'s candidates in numpy, every product element-wise in a fixed order
    (the compiled kernel's twin)."""
    if not (np.isfinite(P).all() and np.isfinite(q).all() and np.isfinite(G).all()):
        return None
    norms = _norms(G)
    rows = norms > 0.0  # a zero row holds everywhere: it bounds nothing
    G, norms = G[rows], norms[rows]
    cands: list[Array] = [np.zeros((1, 3))]
    if free is not None:
        cands.append(np.asarray(free, dtype=float).reshape(1, 3))
    with np.errstate(all="ignore"):
        if G.shape[0]:
            # each row's plane: an orthonormal basis (b1, b2) of the vectors it is zero on
            n = G / norms[:, None]
            b1 = _cross(n, np.eye(3)[np.argmin(np.abs(n), axis=1)])
            b1 /= _norms(b1)[:, None]
            b2 = _cross(n, b1)
            Pb1, Pb2 = _apply(P, b1), _apply(P, b2)
            M00, M01, M11 = _dot(b1, Pb1), _dot(b1, Pb2), _dot(b2, Pb2)  # B'PB
            r0, r1 = -_dot(b1, q), -_dot(b2, q)
            det = M00 * M11 - M01 * M01
            y0 = (M11 * r0 - M01 * r1) / det
            y1 = (M00 * r1 - M01 * r0) / det
            cands.append(b1 * y0[:, None] + b2 * y1[:, None])
            # each pair of rows whose planes meet in a line: the minimiser on that line
            i, j = _pairs(G.shape[0])
            U = _cross(G[i], G[j])
            U = U[_norms(U) > 1e-12 * norms[i] * norms[j]]
            t = -_dot(U, q) / _dot(U, _apply(P, U))
            cands.append(U * t[:, None])
        X = np.concatenate(cands)
        tol = 1e-12 * norms * _norms(X)[:, None]
        XG = (
            X[:, None, 0] * G[None, :, 0]
            + X[:, None, 1] * G[None, :, 1]
            + X[:, None, 2] * G[None, :, 2]
        )
        ok = np.isfinite(X).all(axis=1) & np.all(XG + tol >= 0.0, axis=1)
        cost = 0.5 * _dot(X, _apply(P, X)) + _dot(X, q)
    cost[~ok] = np.inf
    best = int(np.argmin(cost))  # the first of equals, or the first NaN
    return X[best] if np.isfinite(cost[best]) else None
