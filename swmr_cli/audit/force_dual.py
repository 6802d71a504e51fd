"""The audit's dual maximisation for its module-force split (:mod:`swmr_cli.audit.forces`).

The normalised frame (:class:`Layout`: the positions centred and scaled, the virtual
velocities A_i lambda, g(lambda) = sum_i ||A_i lambda|| and its gradient), the best bounds per
row (:class:`Bounds`), the N vertex candidates in closed form (:func:`vertices`) and the
damped Newton steps on the plane lambda'w = 1 (:func:`newton`); the method and the reason
for it are in :mod:`swmr_cli.audit.forces`' docstring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..terms import Array

#: A row is closed when upper - lower <= GAP_RTOL * upper (relative duality gap).
GAP_RTOL = 1e-10

#: Newton steps go on until the gap is below TARGET_RTOL * upper, or for POLISH steps after
#: it fell below GAP_RTOL (rounding may keep it from TARGET_RTOL), so that the last
#: correction in the original frame does not reopen a row.
TARGET_RTOL = 1e-13
POLISH = 2

#: Damped Newton steps tried before a row is reported open (``closed`` False).
MAX_NEWTON = 80

#: Relative rounding allowance of the line search's decrease test.
ROUNDING = 1e-14

#: Escape from a vertex: steps 1, 1/4, ..., 4^-(ESCAPE_STEPS-1) along the descent direction.
ESCAPE_STEPS = 26

#: Backtracking line search: step lengths 1, 1/2, ..., 2^-(LINE_STEPS-1).
LINE_STEPS = 40


class Layout:
    """The positions normalised: centred on their centroid c and scaled by their rms distance
    L from it, so that M M' = N I. The split of a wrench is the same in this frame, where the
    wrench is (f, (tau - c x f) / L)."""

    def __init__(self, r: Array) -> None:
        self.N = r.shape[0]
        self.centre = r.mean(axis=0)
        d = r - self.centre
        self.radius = float(np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2)))
        self.x = d[:, 0] / self.radius
        self.y = d[:, 1] / self.radius
        #: J r_i = (-y_i, x_i): lambda_z's share of module i's virtual velocity
        self.jx, self.jy = -self.y, self.x
        #: dist[k, j] = ||r_j - r_k||, normalised
        self.dist = np.hypot(self.x[None] - self.x[:, None], self.y[None] - self.y[:, None])

    def frame(self, w: Array) -> Array:
        """Wrenches (R, 3) [N, N, N m] in the normalised frame [N]."""
        c, L = self.centre, self.radius
        return np.stack([w[:, 0], w[:, 1], (w[:, 2] - (c[0] * w[:, 1] - c[1] * w[:, 0])) / L], 1)

    def dual_back(self, lam: Array) -> Array:
        """A normalised-frame lambda (R, 3) in the original frame (same A_i lambda)."""
        c, L = self.centre, self.radius
        return np.stack(
            [lam[:, 0] + lam[:, 2] * c[1] / L, lam[:, 1] - lam[:, 2] * c[0] / L, lam[:, 2] / L], 1
        )

    def velocities(self, lam: Array) -> tuple[Array, Array]:
        """A_i lambda for lambda of shape (..., 3): x and y parts, shape (..., N)."""
        l0, l1, l2 = lam[..., 0:1], lam[..., 1:2], lam[..., 2:3]
        return l0 + l2 * self.jx, l1 + l2 * self.jy

    def g(self, lam: Array) -> Array:
        """g(lambda) = sum_i ||A_i lambda|| for lambda of shape (..., 3), shape (...)."""
        vx, vy = self.velocities(lam)
        return rowsum(np.sqrt(vx * vx + vy * vy))

    def gradient(self, lam: Array) -> Array:
        """The gradient sum_i A_i' u_i of g at lambda (R, 3) (u_i = 0 where A_i lambda = 0)."""
        vx, vy = self.velocities(lam)
        n = np.sqrt(vx * vx + vy * vy)
        inv = np.where(n > 0, 1.0 / np.where(n > 0, n, 1.0), 0.0)
        return self.wrench(vx * inv, vy * inv)

    def wrench(self, fx: Array, fy: Array) -> Array:
        """M F for forces (R, N) x and y parts, shape (R, 3); also sum_i A_i' u_i."""
        return np.stack([rowsum(fx), rowsum(fy), rowsum(self.jx * fx + self.jy * fy)], 1)

    def project(self, what: Array, fx: Array, fy: Array) -> tuple[Array, Array]:
        """Forces corrected onto M F = w by the minimum-norm correction M' (w - M F) / N."""
        return self.correct(what - self.wrench(fx, fy), fx, fy)

    def correct(self, miss: Array, fx: Array, fy: Array) -> tuple[Array, Array]:
        """Forces plus the minimum-norm forces M' miss / N that make the wrench ``miss``."""
        ex, ey = self.velocities(miss / self.N)
        return fx + ex, fy + ey


def rowsum(a: Array) -> Array:
    """Sum over the last axis (modules), by adding columns: numpy's reduction over a short
    trailing axis costs several times more."""
    total = a[..., 0].copy()
    for j in range(1, a.shape[-1]):
        total += a[..., j]
    return total


@dataclass
class Bounds:
    """Best bounds so far per row (normalised frame, unit wrench)."""

    lower: Array  # (R,)
    lam: Array  # (R, 3) the lambda of lower, sum_i ||A_i lam|| = 1
    upper: Array  # (R,)
    fx: Array  # (R, N) the split of upper, x parts
    fy: Array  # (R, N) and y parts
    polish: NDArray[np.int64]  # (R,) steps taken since the gap fell below GAP_RTOL

    @staticmethod
    def start(R: int, N: int) -> Bounds:
        return Bounds(
            lower=np.zeros(R),
            lam=np.zeros((R, 3)),
            upper=np.full(R, np.inf),
            fx=np.zeros((R, N)),
            fy=np.zeros((R, N)),
            polish=np.zeros(R, dtype=np.int64),
        )

    def offer(self, idx: NDArray[np.intp], lower: Array, lam: Array, fx: Array, fy: Array) -> None:
        """Keep, per row ``idx``, the larger lower bound and the smaller upper bound."""
        better = lower > self.lower[idx]
        self.lower[idx[better]] = lower[better]
        self.lam[idx[better]] = lam[better]
        up = np.sqrt(fx * fx + fy * fy).max(axis=1)
        smaller = up < self.upper[idx]
        self.upper[idx[smaller]] = up[smaller]
        self.fx[idx[smaller]] = fx[smaller]
        self.fy[idx[smaller]] = fy[smaller]

    def open(self, idx: NDArray[np.intp]) -> NDArray[np.bool_]:
        """Which rows ``idx`` still want steps: gap above TARGET_RTOL, and not yet POLISH
        steps below GAP_RTOL (where rounding may keep it from TARGET_RTOL); called once a
        step, it counts those steps."""
        gap = self.upper[idx] - self.lower[idx]
        self.polish[idx] += gap <= GAP_RTOL * self.upper[idx]
        return ~(gap <= TARGET_RTOL * self.upper[idx]) & (self.polish[idx] <= POLISH)


def vertices(lay: Layout, what: Array, state: Bounds) -> Array:
    """The N rotations about a module, in closed form (exact where a module is inactive).

    lambda_k = (y_k, -x_k, 1) moves module k not at all and module j at J (r_j - r_k); its
    ratio |lambda_k'w| / sum_j ||r_j - r_k|| is a lower bound. The best k's split: every other
    module pushes t u_j, and the modules at r_k share the rest F_k equally; it is optimal
    exactly when ||F_k|| <= t.

    Returns:
        A start for Newton's method on the plane lambda'w = 1, shape (R, 3), with g below its
        value at every vertex: where the best vertex is not optimal, a point found from it
        along the direction d with A_k d = F_k / t (module k starts moving with its force,
        the steepest descent of g there), the largest of 1, 1/4, 1/16, ... that decreases g;
        otherwise lambda = w.
    """
    R = what.shape[0]
    lam = np.stack([lay.y, -lay.x, np.ones(lay.N)], axis=1)  # (N, 3)
    gk = rowsum(lay.dist)  # (N,) > 0: not all at one point
    p = what @ lam.T  # (R, N)
    ratio = np.abs(p) / gk
    rowsr = np.arange(R)
    k = np.argmax(ratio, axis=1)
    t = ratio[rowsr, k]
    sign = np.where(p[rowsr, k] >= 0, 1.0, -1.0)
    lk = lam[k] * (sign / gk[k])[:, None]  # sum_j ||A_j lk|| = 1
    vx, vy = lay.velocities(lk[:, None, :])
    vx, vy = vx[:, 0], vy[:, 0]
    moving = lay.dist[k] > 0  # (R, N)
    vn = np.where(moving, np.sqrt(vx * vx + vy * vy), 1.0)
    fx = np.where(moving, t[:, None] * vx / vn, 0.0)
    fy = np.where(moving, t[:, None] * vy / vn, 0.0)
    rest = what - lay.wrench(fx, fy)
    still = rowsum((~moving).astype(float))  # modules at r_k (at least k itself)
    fx = np.where(moving, fx, (rest[:, 0] / still)[:, None])
    fy = np.where(moving, fy, (rest[:, 1] / still)[:, None])
    state.offer(rowsr, t, lk, *lay.project(what, fx, fy))
    start = what.copy()
    esc = np.flatnonzero((t > 0) & (np.hypot(rest[:, 0], rest[:, 1]) > t))
    if esc.size == 0:
        return start
    b1, b2 = _plane_basis(what[esc])
    base = lk[esc] / np.sum(lk[esc] * what[esc], axis=1)[:, None]  # on the plane
    # A_k (c1 b1 + c2 b2) = F_k / t: a 2 x 2 system with columns A_k b1, A_k b2
    jk = np.stack([lay.jx[k[esc]], lay.jy[k[esc]]], axis=1)  # (E, 2)
    col1 = b1[:, :2] + b1[:, 2:3] * jk
    col2 = b2[:, :2] + b2[:, 2:3] * jk
    rhs = rest[esc, :2] / t[esc, None]
    det = col1[:, 0] * col2[:, 1] - col1[:, 1] * col2[:, 0]
    solvable = det != 0  # A_k b is singular only if lambda_k'w = 0, i.e. t = 0
    det = np.where(solvable, det, 1.0)
    c1 = (rhs[:, 0] * col2[:, 1] - rhs[:, 1] * col2[:, 0]) / det
    c2 = (col1[:, 0] * rhs[:, 1] - col1[:, 1] * rhs[:, 0]) / det
    d = c1[:, None] * b1 + c2[:, None] * b2
    # g is convex along the ray and decreases from the vertex: the largest step at which it
    # still decreases (a negative directional derivative, which unlike the change of g does
    # not drown in rounding when the vertex is nearly optimal)
    back = np.flatnonzero(solvable)
    for j in range(ESCAPE_STEPS):
        trial = base[back] + 4.0**-j * d[back]
        ok = np.sum(lay.gradient(trial) * d[back], axis=1) < 0
        start[esc[back[ok]]] = trial[ok]
        back = back[~ok]
        if back.size == 0:
            break
    return start


def newton(lay: Layout, what: Array, start: Array, state: Bounds) -> None:
    """Damped Newton minimisation of g(lambda) on the plane lambda'w = 1 for the open rows.

    Starts at ``start`` (from :func:`vertices`: below every vertex, so that the monotone
    steps never meet a point where g is not differentiable); each step solves the 2 x 2
    reduced Newton system (with a tiny Levenberg damping: g is flat along some lines when the
    modules are collinear), then backtracks to an Armijo decrease.
    """
    idx = np.flatnonzero(state.open(np.arange(what.shape[0])))
    if idx.size == 0:
        return
    wo = what[idx]
    b1, b2 = _plane_basis(wo)
    lam = start[idx]
    for _ in range(MAX_NEWTON):
        g, ux, uy, inv = _offer_iterate(lay, wo, lam, idx, state)
        keep = state.open(idx)
        if not np.any(keep):
            return
        idx = idx[keep]
        wo, b1, b2, lam, g, ux, uy, inv = (a[keep] for a in (wo, b1, b2, lam, g, ux, uy, inv))
        d, slope = _direction(lay, b1, b2, ux, uy, inv)
        moved = _line_search(lay, lam, d, g, slope)
        # back onto the plane lambda'w = 1 against drift
        lam += (1 - np.sum(lam * wo, axis=1))[:, None] * wo
        if not np.any(moved):
            return


def _offer_iterate(
    lay: Layout, wo: Array, lam: Array, idx: NDArray[np.intp], state: Bounds
) -> tuple[Array, Array, Array, Array]:
    """Offer the bounds of the iterate lam (R, 3) of the rows ``idx`` (unit wrenches wo) to
    ``state``; returns g (R,), the unit velocities u_i = A_i lambda / ||A_i lambda|| (R, N)
    x and y parts (0 where A_i lambda = 0), and 1 / ||A_i lambda|| (R, N) (0 there too)."""
    vx, vy = lay.velocities(lam[:, None, :])
    vx, vy = vx[:, 0], vy[:, 0]
    n = np.sqrt(vx * vx + vy * vy)  # (R, N)
    g = rowsum(n)
    moving = n > 0
    inv = np.where(moving, 1.0 / np.where(moving, n, 1.0), 0.0)
    ux, uy = vx * inv, vy * inv
    # the bounds of this iterate: lambda'w / g, and the split t u corrected onto M F = w
    t = np.sum(lam * wo, axis=1) / g
    fx, fy = t[:, None] * ux, t[:, None] * uy
    state.offer(idx, t, lam / g[:, None], *lay.project(wo, fx, fy))
    # and the same with the slowest module making the rest: near a vertex its direction
    # u_k = A_k lambda / ||A_k lambda|| is the ratio of two tiny numbers, while the rest
    # is accurate
    k = np.argmin(n, axis=1)
    rows = np.arange(k.size)
    fx[rows, k] = fy[rows, k] = 0.0
    rest = wo - lay.wrench(fx, fy)
    fx[rows, k], fy[rows, k] = rest[:, 0], rest[:, 1]
    state.offer(idx, t, lam / g[:, None], *lay.project(wo, fx, fy))
    return g, ux, uy, inv


def _direction(
    lay: Layout, b1: Array, b2: Array, ux: Array, uy: Array, inv: Array
) -> tuple[Array, Array]:
    """The damped Newton direction d (R, 3) on the plane spanned by b1, b2 (R, 3), from the
    unit velocities (ux, uy) and 1 / ||A_i lambda|| ``inv`` (R, N), and its slope g'd <= 0
    (R,)."""
    # gradient and Hessian on the plane: with p_i = J u_i (u_i turned by 90 degrees) the
    # Hessian of ||A_i lambda|| is a_i a_i' / ||A_i lambda||, a_i = A_i' p_i
    grad = lay.wrench(ux, uy)  # sum_i A_i' u_i
    px, py = -uy, ux
    pz = lay.jx * px + lay.jy * py
    q1 = b1[:, 0:1] * px + b1[:, 1:2] * py + b1[:, 2:3] * pz  # (R, N): b1'a_i
    q2 = b2[:, 0:1] * px + b2[:, 1:2] * py + b2[:, 2:3] * pz
    h11 = rowsum(inv * q1 * q1)
    h12 = rowsum(inv * q1 * q2)
    h22 = rowsum(inv * q2 * q2)
    g1 = np.sum(b1 * grad, axis=1)
    g2 = np.sum(b2 * grad, axis=1)
    damp = 1e-14 * (h11 + h22) + 1e-300
    h11, h22 = h11 + damp, h22 + damp
    det = h11 * h22 - h12 * h12
    det = np.where(det > 0, det, np.inf)
    s1 = -(h22 * g1 - h12 * g2) / det
    s2 = -(h11 * g2 - h12 * g1) / det
    slope = s1 * g1 + s2 * g2  # <= 0
    return s1[:, None] * b1 + s2[:, None] * b2, slope


def _line_search(lay: Layout, lam: Array, d: Array, g: Array, slope: Array) -> NDArray[np.bool_]:
    """Backtrack from lam (R, 3), in place, along d to step lengths 1, 1/2, ...: Armijo; or,
    where the change of g is within rounding (near a nearly optimal vertex g is so curved
    that its decrease drowns in rounding long before the gradient, hence the gap, is small),
    a directional derivative halved in magnitude. Returns which rows moved."""
    bar = g * (1 + ROUNDING)
    moved = np.zeros(lam.shape[0], dtype=bool)
    back = np.arange(lam.shape[0])
    for j in range(LINE_STEPS):
        trial = lam[back] + 0.5**j * d[back]
        gt = lay.g(trial)
        ok = gt <= g[back] + 1e-4 * 0.5**j * slope[back]
        flat = ~ok & (gt <= bar[back])
        if np.any(flat):
            dd = np.sum(lay.gradient(trial[flat]) * d[back[flat]], axis=1)
            ok[flat] = np.abs(dd) <= 0.5 * np.abs(slope[back[flat]])
        lam[back[ok]] = trial[ok]
        moved[back[ok]] = True
        back = back[~ok]
        if back.size == 0:
            break
    return moved


def _plane_basis(w: Array) -> tuple[Array, Array]:
    """An orthonormal basis (b1, b2) of the orthogonal complement of each unit w (R, 3)."""
    axis = np.argmin(np.abs(w), axis=1)
    e = np.zeros_like(w)
    e[np.arange(w.shape[0]), axis] = 1.0
    b1 = np.cross(w, e)
    b1 /= np.sqrt(np.sum(b1 * b1, axis=1))[:, None]
    b2 = np.cross(w, b1)
    b2 /= np.sqrt(np.sum(b2 * b2, axis=1))[:, None]
    return b1, b2
