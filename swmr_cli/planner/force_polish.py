"""The active-set Newton polish of the planner's module-force split.

Newton's method on the optimality conditions of min t s.t. ||F_i(y)|| <= t (F(y) = F0 + Z y)
with a guessed set of active modules (those at the max), in the scaled units of
:mod:`swmr_cli.planner.forces` (the minimum-norm split's max force 1): from a start near the
optimum (a warm split, or the interior point at CROSSOVER_RTOL) it converges quadratically, in
2-3 iterations, to rounding, where the interior point's Newton systems grow ill-conditioned;
its multipliers give the dual certificate (:func:`swmr_cli.planner.force_ipm.certificate`).

The null-space basis enters as ``Zc`` (2, N, m) and ``ZcT`` (2, m, N), as in
:mod:`swmr_cli.planner.force_ipm`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..terms import Array
from .force_ipm import certificate, rowsum, solve

#: The polish's Newton iterations at most, the times it may change its active set, and the
#: residual at which it has converged.
POLISH_ITERATIONS = 12
ACTIVE_ROUNDS = 3
POLISH_RESIDUAL = 1e-13

#: The polish's certificate must show its split within this (relative) of the optimum (a
#: module at the max with a multiplier near 0, a nearly degenerate optimum, leaves the
#: multipliers accurate to about 1e-10 only).
CERTIFY_RTOL = 2e-9

#: The polish changes its active set (a negative multiplier, a module over the max) once its
#: residual is below this: the signs are clear long before the last digits.
ACTIVE_RESIDUAL = 1e-9


@dataclass(frozen=True)
class Polish:
    """The active-set Newton's result per row (scaled units): y, t, mu (R, N), the gap of
    its dual certificate, whether that certifies CERTIFY_RTOL, and iterations."""

    y: Array
    t: Array
    mu: Array
    gap: Array
    certified: NDArray[np.bool_]
    iterations: NDArray[np.int64]


@dataclass
class _Iterate:
    """The polish's state over all R rows, updated in place: y (R, m), the split F = f0 +
    Z y (2, R, N), t (R,), mu (R, N), the active modules (R, N), and per row the Newton
    iterations, whether certified, the certified gap (inf until then) and the active-set
    changes made."""

    y: Array
    F: Array
    t: Array
    mu: Array
    active: NDArray[np.bool_]
    iterations: NDArray[np.int64]
    certified: NDArray[np.bool_]
    gap: Array
    rounds: NDArray[np.int64]


@dataclass(frozen=True)
class _Residual:
    """The optimality conditions at the rows still iterating (Ra of them): Z_i'F_i (Ra, m,
    N), ||F_i||^2 (Ra, N), the residual (Ra, m + 1 + N) and its max norm (Ra,)."""

    gx: Array
    n2: Array
    res: Array
    resmax: Array


def active_set(
    Zc: Array,
    ZcT: Array,
    f0: Array,
    y: Array,
    t: Array | None = None,
    mu: Array | None = None,
    active: NDArray[np.bool_] | None = None,
    max_iterations: int = POLISH_ITERATIONS,
) -> Polish:
    """Newton's method on the optimality conditions of min t s.t. ||F_i(y)|| <= t with a
    guessed set of active modules (those at the max), in the scaled units of f0.

    Unknowns y (m), t, mu (N); equations sum_i mu_i Z_i'F_i = 0 (m), t sum_i mu_i = 1, and
    per module (||F_i||^2 - t^2) / 2 = 0 if active, mu_i = 0 if not. A solution with
    mu >= 0 and every ||F_i|| <= t is optimal, and z_i = (mu_i t, -mu_i F_i) is then a
    dual point (:func:`certificate` bounds the gap from it; a row is certified when
    that bound is at most CERTIFY_RTOL). Where a multiplier comes out negative its
    module is dropped, where an inactive module exceeds t it is added, and Newton goes on
    (ACTIVE_ROUNDS times at most). Why: from a start near the optimum (a warm split, or
    the interior point at CROSSOVER_RTOL) it converges quadratically, in 2-3 iterations,
    to rounding.

    Args:
        Zc: Z's rows of the x parts and of the y parts, (2, N, m); ZcT their transposes.
        ZcT: (2, m, N).
        f0: The scaled minimum-norm split, (2, R, N).
        y: Start, (R, m).
        t: Start max force, (R,), else the start's max force.
        mu: Start multipliers, (R, N), else least squares at the start.
        active: The modules taken to be at the max, (R, N), else all.
        max_iterations: Newton iterations at most.
    """
    state = _start(ZcT, f0, y, t, mu, active)
    m = ZcT.shape[1]
    rows = np.arange(y.shape[0])
    for it in range(max_iterations + 1):
        Fr, tr, mr, ar = state.F[:, rows], state.t[rows], state.mu[rows], state.active[rows]
        r = _residual(ZcT, Fr, tr, mr, ar)
        ok = _certify(Zc, ZcT, f0, state, rows, r, Fr, mr)
        # converged on the wrong active set: drop the most negative multiplier, else add
        # the module most over the max
        small = ~ok & (r.resmax <= ACTIVE_RESIDUAL)
        negative = ar & (mr < 0)
        over = ~ar & (r.n2 > tr[:, None] ** 2)
        wrong = small & (negative.any(axis=1) | over.any(axis=1))
        change = wrong & (state.rounds[rows] < ACTIVE_ROUNDS)
        if np.any(change):
            _change_active(state, rows, change, negative, over, r, mr, tr, m)
        # stuck: the wrong active set with no changes left, or converged uncertified
        stuck = (wrong & ~change) | (~ok & ~wrong & (r.resmax <= POLISH_RESIDUAL))
        go = ~ok & ~stuck & np.all(np.isfinite(r.res), axis=1)
        if it == max_iterations or not np.any(go):
            break
        rows = rows[go]
        _newton_step(Zc, ZcT, f0, state, rows, r.gx[go], r.res[go])
    return Polish(
        y=state.y,
        t=state.t,
        mu=state.mu,
        gap=state.gap,
        certified=state.certified,
        iterations=state.iterations,
    )


def _start(
    ZcT: Array,
    f0: Array,
    y: Array,
    t: Array | None,
    mu: Array | None,
    active: NDArray[np.bool_] | None,
) -> _Iterate:
    """The polish's first iterate: t the start's max force unless given, all modules active
    unless given, and mu the given multipliers on the active modules, else least squares at
    the start clipped at 0 (a small positive value where that leaves an active one at 0) and
    scaled to t sum_i mu_i = 1."""
    R, N = y.shape[0], ZcT.shape[2]
    y = y.copy()
    F = f0 + y @ ZcT
    norm = np.sqrt(F[0] ** 2 + F[1] ** 2)
    t = norm.max(axis=1) if t is None else t.copy()
    active = np.ones((R, N), dtype=bool) if active is None else active.copy()
    if mu is None:
        mu = np.maximum(multipliers(ZcT, F, t, active), 0.0)
        mu = np.where(active & (mu <= 0), 1e-3 / (N * t[:, None]), mu)
        mu /= (t * rowsum(mu))[:, None]
    else:
        mu = np.where(active, mu, 0.0)
    return _Iterate(
        y=y,
        F=F,
        t=t,
        mu=mu,
        active=active,
        iterations=np.zeros(R, dtype=np.int64),
        certified=np.zeros(R, dtype=bool),
        gap=np.full(R, np.inf),
        rounds=np.zeros(R, dtype=np.int64),
    )


def _residual(ZcT: Array, Fr: Array, tr: Array, mr: Array, ar: NDArray[np.bool_]) -> _Residual:
    """The optimality conditions' residual at the rows' split Fr (2, Ra, N), max force tr,
    multipliers mr and active modules ar: (sum_i mu_i Z_i'F_i, t sum_i mu_i - 1, per module
    (||F_i||^2 - t^2) / 2 if active, else mu_i)."""
    Ra, N = tr.shape[0], ZcT.shape[2]
    m = ZcT.shape[1]
    ZxT, ZyT = ZcT[0], ZcT[1]  # (m, N)
    gx = ZxT * Fr[0][:, None, :] + ZyT * Fr[1][:, None, :]  # (Ra, m, N): Z_i'F_i
    n2 = Fr[0] ** 2 + Fr[1] ** 2
    res = np.empty((Ra, m + 1 + N))
    res[:, :m] = (gx @ mr[..., None])[..., 0]
    res[:, m] = tr * rowsum(mr) - 1
    res[:, m + 1 :] = np.where(ar, 0.5 * (n2 - tr[:, None] ** 2), mr)
    return _Residual(gx=gx, n2=n2, res=res, resmax=np.abs(res).max(axis=1))


def _certify(
    Zc: Array,
    ZcT: Array,
    f0: Array,
    state: _Iterate,
    rows: NDArray[np.intp],
    r: _Residual,
    Fr: Array,
    mr: Array,
) -> NDArray[np.bool_]:
    """The certificate of this iterate, where it is near a solution: z_i = (mu_i T, -mu_i
    F_i), mu clipped at 0 and T = max_i ||F_i|| (see :func:`certificate`). Marks the rows it
    certifies (their gap recorded) in ``state``; returns which of ``rows`` they are."""
    ok = np.zeros(rows.size, dtype=bool)
    near = np.flatnonzero(r.resmax <= ACTIVE_RESIDUAL)
    if near.size:
        top = np.sqrt(r.n2[near].max(axis=1))
        mc = np.maximum(mr[near], 0.0)
        Fn = Fr[:, near]
        z = np.stack([mc * top[:, None], -mc * Fn[0], -mc * Fn[1]])
        bound = certificate(Zc, ZcT, f0[:, rows[near]], z, top)
        ok[near] = bound <= CERTIFY_RTOL * top
        state.gap[rows[near[ok[near]]]] = bound[ok[near]]
        state.certified[rows[ok]] = True
    return ok


def _change_active(
    state: _Iterate,
    rows: NDArray[np.intp],
    change: NDArray[np.bool_],
    negative: NDArray[np.bool_],
    over: NDArray[np.bool_],
    r: _Residual,
    mr: Array,
    tr: Array,
    m: int,
) -> None:
    """Change the active set of the rows ``rows[change]``: drop the module with the most
    negative multiplier where there is one, else add the module most over the max; their
    residual's module part (``r.res``, in place) follows the new set."""
    rc = rows[change]
    has_neg = negative[change].any(axis=1)
    drop = np.where(negative[change], mr[change], np.inf).argmin(axis=1)
    add = np.where(over[change], r.n2[change], -np.inf).argmax(axis=1)
    state.active[rc[has_neg], drop[has_neg]] = False
    state.mu[rc[has_neg], drop[has_neg]] = 0.0
    state.active[rc[~has_neg], add[~has_neg]] = True
    state.rounds[rc] += 1
    r.res[change, m + 1 :] = np.where(
        state.active[rc], 0.5 * (r.n2[change] - tr[change, None] ** 2), state.mu[rc]
    )


def _newton_step(
    Zc: Array,
    ZcT: Array,
    f0: Array,
    state: _Iterate,
    rows: NDArray[np.intp],
    gx: Array,
    res: Array,
) -> None:
    """One Newton step of the rows ``rows`` (Z_i'F_i ``gx``, residual ``res``, at their
    current active set) on (y, t, mu), and their split F = f0 + Z y, in ``state``."""
    tr, mr, ar = state.t[rows], state.mu[rows], state.active[rows]
    Ra, N = rows.size, ZcT.shape[2]
    m = ZcT.shape[1]
    ZxT, ZyT = ZcT[0], ZcT[1]  # (m, N)
    eye = np.arange(N)
    J = np.zeros((Ra, m + 1 + N, m + 1 + N))
    Zx, Zy = Zc[0], Zc[1]
    J[:, :m, :m] = (ZxT * mr[:, None, :]) @ Zx + (ZyT * mr[:, None, :]) @ Zy
    J[:, :m, m + 1 :] = gx
    J[:, m, m] = rowsum(mr)
    J[:, m, m + 1 :] = tr[:, None]
    J[:, m + 1 :, :m] = np.where(ar[..., None], np.swapaxes(gx, 1, 2), 0.0)
    J[:, m + 1 :, m] = np.where(ar, -tr[:, None], 0.0)
    J[:, m + 1 + eye, m + 1 + eye] = np.where(ar, 0.0, 1.0)
    step = solve(J, -res)
    state.y[rows] += step[:, :m]
    state.t[rows] += step[:, m]
    state.mu[rows] += step[:, m + 1 :]
    state.iterations[rows] += 1
    state.F[:, rows] = f0[:, rows] + state.y[rows] @ ZcT


def multipliers(ZcT: Array, F: Array, t: Array, active: NDArray[np.bool_]) -> Array:
    """Least-squares multipliers at a split: min ||sum_i mu_i Z_i'F_i||^2 +
    (t sum_i mu_i - 1)^2 over the active mu_i (the others 0)."""
    R, N = t.shape[0], ZcT.shape[2]
    gx = ZcT[0] * F[0][:, None, :] + ZcT[1] * F[1][:, None, :]  # (R, m, N)
    G = np.swapaxes(gx, 1, 2) @ gx + (t**2)[:, None, None]
    rhs = np.broadcast_to(t[:, None], (R, N)).copy()
    eye = np.eye(N, dtype=bool)[None]
    both = active[:, :, None] & active[:, None, :]
    G = np.where(both, G, np.where(eye, 1.0, 0.0))
    rhs = np.where(active, rhs, 0.0)
    return solve(G, rhs)
