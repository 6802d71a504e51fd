"""The interior point of the planner's module-force split, and its second-order-cone algebra.

min t s.t. (t, F0_i + Z_i y) in SOC(3) for every module i, per row, in the scaled units of
:mod:`swmr_cli.planner.forces` (the minimum-norm split's max force 1): a primal-dual
interior-point method with Nesterov-Todd scaling and Mehrotra's predictor-corrector
(:func:`interior_point`), the dual certificate that bounds a split's gap from a dual guess
(:func:`certificate`, also the active-set polish's), and the cone algebra of cones of
dimension 3 held component first, (3, R, N).

The null-space basis enters as ``Zc`` (2, N, m), Z's rows of the x parts and of the y parts,
and ``ZcT`` (2, m, N), their transposes (``ForceModel._Zc`` and ``ForceModel._ZcT``).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..terms import Array

#: The interior point in full stops when its complementarity s'z is at most GAP_RTOL times t
#: (its gap is then proven by a repaired dual point, see certificate).
GAP_RTOL = 1e-10

#: Interior-point iterations of optimal_split at most (a dozen is typical).
MAX_ITERATIONS = 50

#: Fraction of the step to the cone's boundary an iteration takes.
STEP_FRACTION = 0.99


@dataclass(frozen=True)
class InteriorPath:
    """The interior point's last iterates per row (scaled units): y (R, m), t (R,), z
    (3, R, N), the gap s'z where it met its tolerance (else inf), and iterations (R,)."""

    y: Array
    t: Array
    z: Array
    gap: Array
    iterations: NDArray[np.int64]


@dataclass(frozen=True)
class _Newton:
    """One interior-point iteration's Newton system: A = W^-1 E (R, 3N, n), A', A'A, and
    the scaling (w, eta)."""

    A: Array
    At: Array
    H: Array
    w: Array
    eta: Array
    ZcT: Array

    def direction(self, q: Array, rd: Array) -> tuple[Array, Array, Array, Array]:
        """(dx, ds, dz, W dz) of  ds - E dx = 0,  E'dz = -rd,  W^-1 ds + W dz = q:
        (A'A) dx = A'q + rd, W dz = q - A dx, ds = E dx."""
        R, N = q.shape[1], q.shape[2]
        u = (self.At @ q.transpose(1, 0, 2).reshape(R, 3 * N, 1))[..., 0] + rd
        dx = solve(self.H, u)
        dzt = q - (self.A @ dx[..., None]).reshape(R, 3, N).transpose(1, 0, 2)
        ds = np.empty_like(q)
        ds[0] = dx[:, 0:1]
        ds[1:] = dx[:, 1:] @ self.ZcT
        return dx, ds, _apply_winv(self.w, self.eta, dzt), dzt


def interior_point(
    Zc: Array, ZcT: Array, f0: Array, max_iterations: int, gap_rtol: float
) -> InteriorPath:
    """min t s.t. (t, F0_i + Z_i y) in SOC(3), per row, from the minimum-norm split y = 0,
    in the scaled units of f0 (2, R, N) (max_i ||F0_i|| = 1).

    Primal-dual path following in the standard form s = h + E x, x = (t, y), s in K,
    dual z in K with E'z = (1, 0): Nesterov-Todd scaling, Mehrotra's predictor-corrector,
    one step length for s and z, the Newton systems by the normal equations of
    A = W^-1 E (formed from A, so that the scaling's large and small parts do not cancel)
    and an LU solve (backward stable: the dual residual E'z - c stays at rounding). s is
    kept h + E x exactly and z starts dual feasible, z_i = (1/N, 0, 0), so every iterate
    is a split and a dual point. Cone vectors are held component first, (3, R, N). A row
    stops when s'z <= gap_rtol * t. Why: robust from any start on any layout (inactive
    modules, collinear modules, flat optima) with no case analysis, and its dual tells
    which modules end at the max; it warm-starts poorly, which the polish does well.

    ``Zc`` (2, N, m) and ``ZcT`` (2, m, N) are the null-space basis (see the module docstring).
    """
    N, R = Zc.shape[1], f0.shape[1]
    n = 2 * N - 2
    x = np.zeros((R, n))
    x[:, 0] = 1.0 + 1.0 / N  # the minimum-norm split (y = 0) inside every cone
    s = _slacks(ZcT, f0, x)
    z = np.zeros((3, R, N))
    z[0] = 1.0 / N
    idx = np.arange(R)  # the rows still iterating
    xs, zs, f0_all = x.copy(), z.copy(), f0
    count = np.zeros(R, dtype=np.int64)
    for it in range(max_iterations + 1):
        rd = _dual_map(Zc, z)
        rd[:, 0] -= 1.0
        sz = rowsum(s[0] * z[0] + s[1] * z[1] + s[2] * z[2])
        # converged: s'z small, the dual residual small or not (the certificate below
        # repairs it, at its cost)
        stop = (sz <= gap_rtol * x[:, 0]) | (it == max_iterations)
        if np.any(stop):
            xs[idx[stop]], zs[:, idx[stop]] = x[stop], z[:, stop]
            keep = ~stop
            idx, x, rd, sz, f0 = idx[keep], x[keep], rd[keep], sz[keep], f0[:, keep]
            s, z = s[:, keep], z[:, keep]
            if idx.size == 0:
                break
        Ra = idx.size
        mu = sz / N
        w, eta = _nt_scaling(s, z)
        lam = eta * _apply_w(w, z)  # = W z = W^-1 s
        A = _scaled(Zc, w, eta).reshape(Ra, 3 * N, n)
        At = np.swapaxes(A, 1, 2)
        H = At @ A

        system = _Newton(A=A, At=At, H=H, w=w, eta=eta, ZcT=ZcT)

        # predictor (affine scaling): q = -lambda
        _, ds_a, dz_a, dzt_a = system.direction(-lam, rd)
        a = _max_step(s, z, ds_a, dz_a, 1.0)[:, None]
        sa, za = s + a * ds_a, z + a * dz_a
        rho = rowsum(sa[0] * za[0] + sa[1] * za[1] + sa[2] * za[2]) / sz
        sigma = np.clip(rho, 0.0, 1.0) ** 3
        # corrector: lambda o q = -lambda o lambda - (W^-1 ds_a) o (W dz_a) + sigma mu e
        d = -_jordan(lam, lam) - _jordan(-lam - dzt_a, dzt_a)
        d[0] += (sigma * mu)[:, None]
        dx, ds, dz, _ = system.direction(_arrow_solve(lam, d), rd * (1 - sigma)[:, None])
        alpha = _max_step(s, z, ds, dz, STEP_FRACTION)
        x = x + alpha[:, None] * dx
        z = z + alpha[:, None] * dz
        s = _slacks(ZcT, f0, x)
        count[idx] += 1
    F = f0_all + xs[:, 1:] @ ZcT
    gaps = certificate(Zc, ZcT, f0_all, zs, np.sqrt(F[0] ** 2 + F[1] ** 2).max(axis=1))
    return InteriorPath(y=xs[:, 1:], t=xs[:, 0], z=zs, gap=gaps, iterations=count)


def _scaled(Zc: Array, w: Array, eta: Array) -> Array:
    """A = W^-1 E stacked component first, shape (R, 3, N, n): W^-1 = J Wbar J / eta
    applied to E_i's columns e_0 and (0, Z_i[:, j])."""
    R, N = eta.shape
    inv = 1.0 / eta
    Z0, Z1 = Zc[0], Zc[1]  # (N, m)
    p = w[1][..., None] * Z0 + w[2][..., None] * Z1  # (R, N, m): w1'Z_i
    k = p / (1 + w[0])[..., None]
    A = np.empty((R, 3, N, 2 * N - 2))
    A[:, :, :, 0] = (w * inv).transpose(1, 0, 2)
    A[:, 1:, :, 0] *= -1
    A[:, 0, :, 1:] = -p
    A[:, 1, :, 1:] = Z0 + w[1][..., None] * k
    A[:, 2, :, 1:] = Z1 + w[2][..., None] * k
    A[:, :, :, 1:] *= inv[:, None, :, None]
    return A


def _slacks(ZcT: Array, f0: Array, x: Array) -> Array:
    """s_i = (t, F0_i + Z_i y), component first: shape (3, R, N)."""
    s = np.empty((3, x.shape[0], ZcT.shape[2]))
    s[0] = x[:, 0:1]
    s[1:] = f0 + x[:, 1:] @ ZcT
    return s


def _dual_map(Zc: Array, z: Array) -> Array:
    """E'z = (sum_i z_i0, sum_i Z_i' z_i1) for z (3, R, N), shape (R, n)."""
    out = np.empty((z.shape[1], 2 * Zc.shape[1] - 2))
    out[:, 0] = rowsum(z[0])
    zz = z[1:] @ Zc
    out[:, 1:] = zz[0] + zz[1]
    return out


def certificate(Zc: Array, ZcT: Array, f0: Array, z: Array, top: Array) -> Array:
    """An upper bound on top - value from a dual guess z (3, R, N) (z_i0 >= 0), for a split
    whose max force is top (R,): z's equality residual (the force parts' E'z, which
    should be 0) removed by subtracting Z r from the force parts (Z orthonormal), each z_i0
    raised to keep z_i in its cone, and z scaled to sum_i z_i0 = 1 make a dual feasible
    point; then the value is at least -h'z = -sum_i F0_i'z_i1 (weak duality). Inf where z
    is 0."""
    r = z[1] @ Zc[0] + z[2] @ Zc[1]  # (R, m)
    fix = r @ ZcT  # (2, R, N)
    zx, zy = z[1] - fix[0], z[2] - fix[1]
    z0 = np.maximum(z[0], np.sqrt(zx * zx + zy * zy))
    total = rowsum(z0)
    lower = -rowsum(f0[0] * zx + f0[1] * zy) / np.where(total > 0, total, 1.0)
    return np.asarray(np.where(total > 0, top - lower, np.inf))


# -- second-order-cone algebra: cones of dimension 3, component first (3, R, N) ----------------


def rowsum(a: Array) -> Array:
    """Sum over the last axis (modules) by adding columns: numpy's reduction over a short
    trailing axis costs several times more."""
    total = a[..., 0].copy()
    for j in range(1, a.shape[-1]):
        total += a[..., j]
    return total


def _jnorm2(v: Array) -> Array:
    """v0^2 - ||v1||^2 (the squared Lorentz norm), accurate near the cone's boundary."""
    r = np.sqrt(v[1] * v[1] + v[2] * v[2])
    return np.asarray(np.maximum((v[0] - r) * (v[0] + r), 0.0))


def _jordan(u: Array, v: Array) -> Array:
    """The Jordan product u o v = (u'v, u0 v1 + v0 u1)."""
    out = u[0] * v + v[0] * u
    out[0] = u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
    return np.asarray(out)


def _arrow_solve(lam: Array, d: Array) -> Array:
    """x with lam o x = d (lam in the interior)."""
    x0 = (lam[0] * d[0] - lam[1] * d[1] - lam[2] * d[2]) / _jnorm2(lam)
    out = np.asarray((d - x0 * lam) / lam[0])
    out[0] = x0
    return out


def _nt_scaling(s: Array, z: Array) -> tuple[Array, Array]:
    """The Nesterov-Todd scaling point: W = eta Wbar with Wbar = [[w0, w1'], [w1, I +
    w1 w1' / (1 + w0)]] maps z to W z = W^-1 s, for the unit hyperbolic w = (s/|s| + J z/|z|)
    / (2 gamma) and eta = sqrt(|s| / |z|) (|.| the Lorentz norm)."""
    sn, zn = np.sqrt(_jnorm2(s)), np.sqrt(_jnorm2(z))
    sb, zb = s / sn, z / zn
    gamma = np.sqrt((1 + sb[0] * zb[0] + sb[1] * zb[1] + sb[2] * zb[2]) / 2)
    w = sb - zb
    w[0] = sb[0] + zb[0]
    w /= 2 * gamma
    return w, np.sqrt(sn / zn)


def _apply_w(w: Array, v: Array) -> Array:
    """Wbar v."""
    dot = w[1] * v[1] + w[2] * v[2]
    k = v[0] + dot / (1 + w[0])
    out = np.asarray(v + w * k)
    out[0] = w[0] * v[0] + dot
    return out


def _apply_winv(w: Array, eta: Array, v: Array) -> Array:
    """W^-1 v = J Wbar J v / eta."""
    dot = w[1] * v[1] + w[2] * v[2]
    k = v[0] - dot / (1 + w[0])
    out = np.asarray(v - w * k)
    out[0] = w[0] * v[0] - dot
    return np.asarray(out / eta)


def _max_step(s: Array, z: Array, ds: Array, dz: Array, fraction: float) -> Array:
    """min(1, fraction * the largest alpha keeping s + alpha ds and z + alpha dz in every
    cone), per row."""
    top = _cone_step(np.concatenate([s, z], axis=2), np.concatenate([ds, dz], axis=2))
    top = top.min(axis=1)
    return np.asarray(np.minimum(1.0, fraction * top))


def _cone_step(v: Array, d: Array) -> Array:
    """sup alpha with v + alpha d in SOC(3), for v in the interior (inf if unbounded).

    The boundary is the smallest positive root of a alpha^2 + 2 b alpha + c = 0 (a = d'J d,
    b = v'J d, c = v'J v > 0); one exists iff a < 0, or b < 0 with a real root; it is
    c / (-b + sqrt(b^2 - a c)) in both cases (without cancellation).
    """
    a = d[0] * d[0] - d[1] * d[1] - d[2] * d[2]
    b = v[0] * d[0] - v[1] * d[1] - v[2] * d[2]
    c = _jnorm2(v)
    disc = b * b - a * c
    den = -b + np.sqrt(np.maximum(disc, 0.0))
    ok = ((a < 0) | ((b < 0) & (disc >= 0))) & (den > 0)
    step = np.where(ok, c / np.where(ok, den, 1.0), np.inf)
    # and v0 + alpha d0 >= 0: through the apex the root is double, and rounding may hide it
    down = d[0] < 0
    return np.where(down, np.minimum(step, v[0] / np.where(down, -d[0], 1.0)), step)


# -- batched helpers -------------------------------------------------------------------------


def solve(A: Array, b: Array) -> Array:
    """Batched A x = b for b (R, n); rows whose A is singular get NaN (not an exception for
    the whole batch)."""
    try:
        return np.asarray(np.linalg.solve(A, b[..., None])[..., 0])
    except np.linalg.LinAlgError:
        out = np.full(b.shape, np.nan)
        for k in range(b.shape[0]):
            with contextlib.suppress(np.linalg.LinAlgError):
                out[k] = np.linalg.solve(A[k], b[k])
        return out
