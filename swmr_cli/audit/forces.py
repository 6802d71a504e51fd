"""The audit's own module-force split: the smallest achievable max module force of a wrench.

A chassis with N modules at positions r_i = (x_i, y_i) [m] makes the wrench
w = (f_x, f_y, tau_z) [N, N, N m] from module forces F_i [N] (chassis frame) by

    sum_i F_i = (f_x, f_y),    sum_i (x_i F_iy - y_i F_ix) = tau_z,

written M F = w with M = [I_2 ... I_2; (J r_1)' ... (J r_N)'] and J r = (-y, x). The audit
decides per plan row whether ``value(w) = min over M F = w of max_i ||F_i||`` is at most the
module force limit, independently of the planner (``swmr_cli/planner/forces.py`` minimises the
primal over the null space of M, by an interior-point method and an active-set Newton polish;
this module maximises the dual over the rigid motions, so that one cannot share the other's
mistake).

The method (why: it is exact to rounding and certifies every answer by two bounds; the dual
maximisation is in :mod:`swmr_cli.audit.force_dual`):

* By conic duality ``value(w) = max over lambda of lambda'w / g(lambda)`` with
  ``g(lambda) = sum_i ||A_i lambda||`` and ``A_i lambda = (lambda_x, lambda_y) + lambda_z J r_i``:
  the virtual velocity of module i under the rigid motion lambda; g is a norm when the modules
  are not all at one point. So value is the norm dual to g, and on the plane lambda'w = 1 the
  problem is the convex minimisation of g over two coordinates.
* A module that ends below the max (an *inactive* module) puts the dual optimum exactly on the
  line A_k lambda = 0, i.e. lambda is the pure rotation about module k, where g is not
  differentiable. Those N candidates are tried in closed form first: the other modules push
  tangentially with the candidate's ratio t, module k makes the rest (which M_k can always
  make, since lambda_k'(rest) = 0), and the candidate is optimal exactly when that force is at
  most t.
* Otherwise every module is active, g is smooth near the optimum, and damped Newton steps on
  the plane (2 x 2 systems, a backtracking line search) converge quadratically. They start
  below every vertex (a step from the best vertex along its steepest descent), so that the
  monotone steps never meet one; near a vertex the decrease of g drowns in rounding long
  before the gradient is small, so the line search then goes by the directional derivative.
* Every dual iterate gives a lower bound lambda'w / g(lambda); the split F_i = t A_i lambda /
  ||A_i lambda|| corrected onto M F = w by the minimum-norm correction gives an upper bound,
  and so does the same split with the slowest module making the rest (near a vertex its
  direction A_k lambda / ||A_k lambda|| is a ratio of two tiny numbers). A row is *closed*
  when ``upper - lower <= GAP_RTOL * upper``: relative, not ``GAP_RTOL * max(1, upper)``,
  so that a wrench of 1e-6 N is decided as exactly as one of 1e6 N.

Positions are centred on their centroid and scaled by their rms radius first (the split is the
same; then M M' = N I) and each wrench is scaled to unit norm (value is positively
homogeneous), so the tolerances are relative whatever the units' magnitudes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..terms import Array
from .force_dual import GAP_RTOL as GAP_RTOL
from .force_dual import Bounds, Layout, newton, rowsum, vertices


@dataclass(frozen=True)
class ForceSplit:
    """The smallest max module force of T wrenches, with a split and a certificate.

    Attributes:
        value: The smallest achievable max module force, shape (T,) [N]: ``upper`` (the max
            module force of ``forces``, which achieves the wrench). Where ``closed`` is False
            it is still an achievable upper bound, conservative for a limit check; inf where
            ``achievable`` is False; 0 for a zero wrench; NaN for a non-finite wrench.
        forces: A split achieving it, shape (T, N, 2) [N], with M F = w to rounding; NaN where
            no split achieves the wrench.
        upper: Max module force of ``forces``, shape (T,) [N] (a primal upper bound).
        lower: A dual lower bound lambda'w / sum_i ||A_i lambda|| for the best lambda found,
            shape (T,) [N]; inf (a Farkas certificate) where ``achievable`` is False.
        module: Index of the module with the largest force, shape (T,): the lowest index among
            those within 1e-9 relative of ``upper``; -1 where no split exists.
        dual: The lambda of ``lower``, shape (T, 3), scaled so that sum_i ||A_i lambda|| = 1
            (then lower = lambda'w) [1, 1, 1/m]; a ray with sum_i ||A_i lambda|| = 0
            and lambda'w > 0 where ``achievable`` is False.
        achievable: Whether any split makes the wrench, shape (T,) (False only when all
            modules stand at one point and the torque is not the one the common force makes).
        closed: Whether ``upper - lower <= GAP_RTOL * upper`` (exact to that tolerance),
            shape (T,).
    """

    value: Array
    forces: Array
    upper: Array
    lower: Array
    module: NDArray[np.int64]
    dual: Array
    achievable: NDArray[np.bool_]
    closed: NDArray[np.bool_]


def smallest_max_force(positions: Array, wrench: Array) -> ForceSplit:
    """The smallest max module force that makes each wrench, certified by primal and dual
    bounds (see the module docstring for the method and the reason for it).

    Args:
        positions: Module positions r_i in the chassis frame, shape (N, 2) [m], N >= 2.
        wrench: Wrenches (f_x, f_y, tau_z), shape (T, 3) [N, N, N m].

    Returns:
        The :class:`ForceSplit` of the T rows.

    Raises:
        ValueError: On shapes other than (N, 2) with N >= 2 and (T, 3), or non-finite
            positions.
    """
    r = np.asarray(positions, dtype=float)
    w = np.asarray(wrench, dtype=float)
    if r.ndim != 2 or r.shape[1] != 2 or r.shape[0] < 2:
        raise ValueError(f"positions must have shape (N, 2) with N >= 2, not {r.shape}")
    if w.ndim != 2 or w.shape[1] != 3:
        raise ValueError(f"wrench must have shape (T, 3), not {w.shape}")
    if not np.all(np.isfinite(r)):
        raise ValueError("positions must be finite")
    T, N = w.shape[0], r.shape[0]
    out = _Result.empty(T, N)
    finite = np.all(np.isfinite(w), axis=1)
    for a in (out.value, out.upper, out.lower, out.forces, out.dual):
        a[~finite] = np.nan
    out.module[~finite] = -1
    out.closed[~finite] = False
    rows = np.flatnonzero(finite)
    if np.all(r == r[0]):
        _coincident(r[0], w, rows, out)
    else:
        _general(Layout(r), w, rows, out)
    return out.freeze()


@dataclass
class _Result:
    """Mutable arrays of a :class:`ForceSplit` while rows are filled in."""

    value: Array
    forces: Array
    upper: Array
    lower: Array
    module: NDArray[np.int64]
    dual: Array
    achievable: NDArray[np.bool_]
    closed: NDArray[np.bool_]

    @staticmethod
    def empty(T: int, N: int) -> _Result:
        return _Result(
            value=np.zeros(T),
            forces=np.zeros((T, N, 2)),
            upper=np.zeros(T),
            lower=np.zeros(T),
            module=np.zeros(T, dtype=np.int64),
            dual=np.zeros((T, 3)),
            achievable=np.ones(T, dtype=bool),
            closed=np.ones(T, dtype=bool),
        )

    def freeze(self) -> ForceSplit:
        return ForceSplit(
            value=self.value,
            forces=self.forces,
            upper=self.upper,
            lower=self.lower,
            module=self.module,
            dual=self.dual,
            achievable=self.achievable,
            closed=self.closed,
        )


def _coincident(p: Array, w: Array, rows: NDArray[np.intp], out: _Result) -> None:
    """All modules at one point p [m]: M has rank 2, and the torque must be p x f.

    Then every module pushes f/N (the least max force of N forces summing to f); otherwise no
    split exists, certified by the rotation about p (A_i lambda = 0 for every module while
    lambda'w = tau_z - p x f != 0).
    """
    N = out.forces.shape[1]
    f = w[rows, :2]
    miss = w[rows, 2] - (p[0] * f[:, 1] - p[1] * f[:, 0])
    scale = np.abs(w[rows, 2]) + np.hypot(p[0], p[1]) * np.hypot(f[:, 0], f[:, 1])
    ok = np.abs(miss) <= 1e-12 * scale
    good, bad = rows[ok], rows[~ok]
    fn = np.hypot(w[good, 0], w[good, 1])
    out.forces[good] = w[good, None, :2] / N
    out.value[good] = out.upper[good] = out.lower[good] = fn / N
    out.dual[good, :2] = w[good, :2] / (N * np.where(fn > 0, fn, 1.0)[:, None])
    out.module[good] = 0
    ray = np.array([p[1], -p[0], 1.0])
    out.dual[bad] = np.sign(miss[~ok])[:, None] * ray[None]
    out.value[bad] = out.upper[bad] = out.lower[bad] = np.inf
    out.forces[bad] = np.nan
    out.module[bad] = -1
    out.achievable[bad] = False


def _general(lay: Layout, w: Array, rows: NDArray[np.intp], out: _Result) -> None:
    """Modules not all at one point: the vertex candidates, then damped Newton on the plane;
    ``rows`` (the finite ones) of ``out`` filled in."""
    N = lay.N
    wn = lay.frame(w[rows])
    scale = np.sqrt(wn[:, 0] ** 2 + wn[:, 1] ** 2 + wn[:, 2] ** 2)
    zero = scale == 0
    out.dual[rows[zero], 0] = 1.0 / N  # zero wrench: value 0, zero forces, lower 0
    live = rows[~zero]
    if live.size == 0:
        return
    s = scale[~zero]
    what = wn[~zero] / s[:, None]  # unit wrench
    state = Bounds.start(what.shape[0], N)
    start = vertices(lay, what, state)
    newton(lay, what, start, state)
    # Back to the wrench's own scale; a last correction onto M F = w in the original frame
    # (made in the normalised one, where it is the minimum-norm correction).
    fx, fy = state.fx * s[:, None], state.fy * s[:, None]
    r = np.stack([lay.x * lay.radius + lay.centre[0], lay.y * lay.radius + lay.centre[1]], 1)
    miss = w[live] - _apply(r, fx, fy)
    fx, fy = lay.correct(lay.frame(miss), fx, fy)
    norms = np.sqrt(fx * fx + fy * fy)
    upper = norms.max(axis=1)
    lower = state.lower * s
    out.forces[live, :, 0], out.forces[live, :, 1] = fx, fy
    out.upper[live] = out.value[live] = upper
    out.lower[live] = lower
    out.dual[live] = lay.dual_back(state.lam)
    out.module[live] = np.argmax(norms >= upper[:, None] * (1 - 1e-9), axis=1)
    out.closed[live] = upper - lower <= GAP_RTOL * upper


def _apply(r: Array, fx: Array, fy: Array) -> Array:
    """M F in the original frame: forces (R, N) at positions r (N, 2), shape (R, 3)."""
    tau = rowsum(r[:, 0] * fy - r[:, 1] * fx)
    return np.stack([rowsum(fx), rowsum(fy), tau], axis=1)
