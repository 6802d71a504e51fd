"""The planner's own module-force split: per step, the split of a wrench among the modules with
the smallest max module force, and cheap certified splits.

A chassis with N modules at positions r_i = (x_i, y_i) [m] makes the wrench
w = (f_x, f_y, tau_z) [N, N, N m] from module forces F_i [N] (chassis frame):
M F = w with M = [I_2 ... I_2; (J r_1)' ... (J r_N)'], J r = (-y, x), F = (F_1x, F_1y, ...).
Every split is F = F_mn + Z y with F_mn = M^+ w the minimum-norm split and Z an orthonormal
basis of M's null space (2N x (2N - 3)), so M F = w holds by construction whatever y.

* :meth:`ForceModel.optimal_split` minimises max_i ||F_i|| over y, the second-order-cone
  program min t s.t. (t, F_mn,i + Z_i y) in SOC(3) for every module, in two stages written
  here. A primal-dual interior-point method (Nesterov-Todd scaling, Mehrotra's
  predictor-corrector) takes it to a 1e-5 gap: robust on every layout and wrench (inactive
  modules, collinear modules, flat optima) with no case analysis, and its dual tells which
  modules end at the max. Newton's method on the optimality conditions with those modules
  active (an active-set method in (y, t, multipliers)) then converges quadratically to
  rounding, where the interior point's Newton systems grow ill-conditioned; its multipliers
  give the dual certificate. A warm start (the last iterate's split, whose modules at the max
  are the active set) goes to the Newton stage directly: 2-3 iterations. A row the Newton
  stage does not certify gets the interior point in full. The audit
  (``swmr_cli/audit/forces.py``) maximises the dual over the rigid motions instead, so that
  the two cannot share a mistake.
* :meth:`ForceModel.certified_split` is the cheap certificate: the better, per step, of a
  hint corrected onto M F = w by the minimum-norm correction and the minimum-norm split; only
  the steps above a threshold get a few Newton iterations of the polish started from it.

Per step the wrench is scaled so that the minimum-norm split's max force is 1 (the value is
positively homogeneous), so that the tolerances are relative.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..terms import Array

#: The interior point in full stops when its complementarity s'z is at most GAP_RTOL times t
#: (its gap is then proven by a repaired dual point, see ForceModel._certificate).
GAP_RTOL = 1e-10

#: Interior-point iterations of optimal_split at most (a dozen is typical).
MAX_ITERATIONS = 50

#: Cold optimal_split runs the interior point to this relative gap, then the active-set Newton
#: polish (which needs the right active modules, clear by then, and converges quadratically).
CROSSOVER_RTOL = 1e-5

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

#: The polish starts with the interior point's modules active whose multiplier is above this
#: fraction of the largest.
ACTIVE_MU = 1e-3

#: Newton iterations of the polish certified_split spends on a step above its threshold.
CERTIFY_ITERATIONS = 3

#: Fraction of the step to the cone's boundary an iteration takes.
STEP_FRACTION = 0.99


@dataclass(frozen=True)
class Split:
    """Splits of K wrenches.

    Attributes:
        forces: Module forces, shape (K, N, 2) [N], with M F = w to rounding.
        max_force: max_i ||F_i|| per step, shape (K,) [N].
        gap: An upper bound on max_force minus the smallest achievable max force, shape (K,)
            [N]: a duality gap (of the Newton stage's multipliers, or the interior point's
            s'z); inf where no optimality is certified.
        iterations: Iterations spent per step (interior-point and Newton), shape (K,).
    """

    forces: Array
    max_force: Array
    gap: Array
    iterations: NDArray[np.int64]


@dataclass(frozen=True)
class _Path:
    """The interior point's last iterates per row (scaled units): y (R, m), t (R,), z
    (3, R, N), the gap s'z where it met its tolerance (else inf), and iterations (R,)."""

    y: Array
    t: Array
    z: Array
    gap: Array
    iterations: NDArray[np.int64]


@dataclass(frozen=True)
class _Polish:
    """The active-set Newton's result per row (scaled units): y, t, mu (R, N), the gap of
    its dual certificate, whether that certifies CERTIFY_RTOL, and iterations."""

    y: Array
    t: Array
    mu: Array
    gap: Array
    certified: NDArray[np.bool_]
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
        dx = _solve(self.H, u)
        dzt = q - (self.A @ dx[..., None]).reshape(R, 3, N).transpose(1, 0, 2)
        ds = np.empty_like(q)
        ds[0] = dx[:, 0:1]
        ds[1:] = dx[:, 1:] @ self.ZcT
        return dx, ds, _apply_winv(self.w, self.eta, dzt), dzt


class ForceModel:
    """The precomputable pieces of one layout's force split.

    Args:
        positions: Module positions r_i in the chassis frame, shape (N, 2) [m], N >= 2.

    Raises:
        ConfigError: If the shape is wrong, a position is not finite, or the modules all stand
            at one point (then M has rank 2 and no split makes a torque other than r x f).

    Attributes:
        positions: The positions, shape (N, 2) [m].
        M: The wrench map, shape (3, 2N): M F = (sum F_i, sum (J r_i)'F_i).
        lstsq: The minimum-norm (least-squares) map M^+ = M'(M M')^-1, shape (2N, 3): F =
            lstsq @ w is the minimum-norm split, and lstsq @ e the minimum-norm correction of a
            wrench error e.
        Z: An orthonormal basis of M's null space, shape (2N, 2N - 3): every split is
            lstsq @ w + Z y.
        force_gain: Per module, the operator norm of the minimum-norm correction from a force
            error to that module's force, shape (N,) [N/N]: a correction of the force part of
            the wrench by df changes module i's force by at most force_gain[i] ||df||.
        torque_gain: Per module, the same for a torque error, shape (N,) [N/(N m)]: a
            correction of the torque by dtau changes module i's force by at most
            torque_gain[i] |dtau|.
    """

    def __init__(self, positions: Array) -> None:
        r = np.array(positions, dtype=float)
        if r.ndim != 2 or r.shape[1] != 2 or r.shape[0] < 2:
            raise ConfigError(f"module positions must have shape (N, 2), N >= 2, not {r.shape}")
        if not np.all(np.isfinite(r)):
            raise ConfigError("module positions must be finite")
        if np.all(r == r[0]):
            raise ConfigError(
                "the modules all stand at one point: they cannot make a torque about it"
            )
        r.setflags(write=False)
        self.positions = r
        self.N = N = r.shape[0]
        M = np.zeros((3, 2 * N))
        M[0, 0::2] = 1.0
        M[1, 1::2] = 1.0
        M[2, 0::2] = -r[:, 1]
        M[2, 1::2] = r[:, 0]
        self.M = M
        # The null space and the minimum-norm map from the centred, scaled frame (M_c = T M
        # with T invertible has the same null space; M_c M_c' = N I is perfectly conditioned)
        centre = r.mean(axis=0)
        d = r - centre
        radius = float(np.sqrt(np.mean(np.sum(d * d, axis=1))))
        Mc = M.copy()
        Mc[2, 0::2] = -d[:, 1] / radius
        Mc[2, 1::2] = d[:, 0] / radius
        Q, _ = np.linalg.qr(Mc.T, mode="complete")
        self.Z = np.ascontiguousarray(Q[:, 3:])
        self.lstsq = np.linalg.pinv(M)
        blocks = self.lstsq.reshape(N, 2, 3)
        self.force_gain = np.linalg.norm(blocks[:, :, :2], ord=2, axis=(1, 2))
        self.torque_gain = np.linalg.norm(blocks[:, :, 2], axis=1)
        # the interior point's constant pieces: Z's rows of the x parts and of the y parts
        # (2, N, m), and their transposes (2, m, N)
        self._Zc = np.ascontiguousarray(np.stack([self.Z[0::2], self.Z[1::2]]))
        self._ZcT = np.ascontiguousarray(np.swapaxes(self._Zc, 1, 2))

    # -- cheap pieces ---------------------------------------------------------------------------

    def wrench(self, forces: Array) -> Array:
        """M F: the wrenches of forces (K, N, 2) [N], shape (K, 3) [N, N, N m]."""
        return np.asarray(forces.reshape(forces.shape[0], -1) @ self.M.T)

    def minimum_norm(self, wrench: Array) -> Array:
        """The minimum-norm split of wrenches (K, 3) [N, N, N m], shape (K, N, 2) [N]: the
        least-squares forces, which make the wrench exactly but are no optimum (on an FRC
        rectangle their max is up to about 25 % above it)."""
        return np.asarray(wrench @ self.lstsq.T).reshape(-1, self.N, 2)

    def corrected(self, wrench: Array, forces: Array) -> Array:
        """Forces (K, N, 2) [N] plus the minimum-norm correction onto M F = w (wrenches (K, 3)
        [N, N, N m]): the smallest change of the forces that makes them make the wrench."""
        miss = wrench - self.wrench(forces)
        return forces + self.minimum_norm(miss)

    # -- the two routines -----------------------------------------------------------------------

    def optimal_split(self, wrench: Array, warm: Array | None = None) -> Split:
        """The split with the smallest max module force, per step, to CERTIFY_RTOL relative.

        Cold: the interior point to CROSSOVER_RTOL, then the active-set Newton polish (the
        interior point's active modules and multipliers) to CERTIFY_RTOL; warm: the polish from
        the warm split directly. A row the polish does not certify gets the full interior
        point.

        Args:
            wrench: Wrenches (f_x, f_y, tau_z), shape (K, 3) [N, N, N m].
            warm: A previous split, shape (K, N, 2) [N] (any forces: they are corrected onto
                M F = w first), e.g. the last iterate's optimal split.

        Returns:
            The :class:`Split`; its gap is at most CERTIFY_RTOL * max_force where certified (inf
            where not: only if MAX_ITERATIONS interior-point iterations did not do).
        """
        w = _wrenches(wrench)
        F0 = self.minimum_norm(w)
        K, N = w.shape[0], self.N
        scale = _max_norm(F0)  # >= the optimum; 0 only for a zero wrench
        live = np.flatnonzero(scale > 0)
        out = Split(
            forces=np.zeros((K, N, 2)),
            max_force=np.zeros(K),
            gap=np.zeros(K),
            iterations=np.zeros(K, dtype=np.int64),
        )
        if live.size == 0:
            return out
        f0 = (F0[live] / scale[live, None, None]).transpose(2, 0, 1)  # (2, R, N), max 1
        if warm is None:
            y, gap, spent = self._cold(f0)
        else:
            Fw = _forces(warm, K, N)[live]
            active = _at_max(Fw)
            y = self._null_coordinates(w[live], F0[live], Fw) / scale[live, None]
            kkt = self._active_set(f0, y, active=active)
            y, gap, spent = kkt.y, np.where(kkt.certified, kkt.gap, np.inf), kkt.iterations
            bad = np.flatnonzero(~kkt.certified)
            if bad.size:
                yb, gb, sb = self._cold(f0[:, bad])
                y[bad], gap[bad], spent[bad] = yb, gb, spent[bad] + sb
        F = (f0 + y @ self._ZcT).transpose(1, 2, 0) * scale[live, None, None]
        out.forces[live] = F
        out.max_force[live] = _max_norm(F)
        out.gap[live] = gap * scale[live]
        out.iterations[live] = spent
        return out

    def _cold(self, f0: Array) -> tuple[Array, Array, NDArray[np.int64]]:
        """The interior point to CROSSOVER_RTOL, the polish from its iterate (active modules
        and multipliers from its dual), and the full interior point where the polish does not
        certify: (y, gap, iterations) in the scaled units of f0."""
        ip = self._interior_point(f0, MAX_ITERATIONS, CROSSOVER_RTOL)
        mu = ip.z[0] / ip.t[:, None]
        kkt = self._active_set(f0, ip.y, ip.t, mu, mu > ACTIVE_MU * mu.max(axis=1, keepdims=True))
        y, gap = kkt.y, np.where(kkt.certified, kkt.gap, np.inf)
        spent = ip.iterations + kkt.iterations
        bad = np.flatnonzero(~kkt.certified)
        if bad.size:
            full = self._interior_point(f0[:, bad], MAX_ITERATIONS, GAP_RTOL)
            y[bad], gap[bad] = full.y, full.gap
            spent[bad] += full.iterations
        return y, gap, spent

    def certified_split(
        self,
        wrench: Array,
        hint: Array | None = None,
        threshold: float | None = None,
        iterations: int = CERTIFY_ITERATIONS,
    ) -> Split:
        """A split with M F = w to rounding and its max module force, cheaply.

        Per step the better of the hint corrected onto M F = w by the minimum-norm correction
        and the minimum-norm split; the steps whose max force still exceeds ``threshold`` get
        ``iterations`` Newton iterations of the polish (:meth:`_active_set`) started from it,
        with the hint's modules at its max taken as active: every iterate is a split (F0 + Z
        y), the better one is kept, and where the polish converges it is the optimum.

        Args:
            wrench: Wrenches, shape (K, 3) [N, N, N m].
            hint: A split to correct, shape (K, N, 2) [N] (e.g. the last optimal split).
            threshold: Max module force [N] above which a step gets the polish; None (the
                default) never.
            iterations: Newton iterations for those steps.

        Returns:
            The :class:`Split` (gap inf except where the polish certified it).
        """
        w = _wrenches(wrench)
        K, N = w.shape[0], self.N
        best = self.minimum_norm(w)
        top = _max_norm(best)
        if hint is not None:
            Fh = _forces(hint, K, N)
            fixed = self.corrected(w, Fh)
            fixed_top = _max_norm(fixed)
            better = fixed_top < top
            best = np.where(better[:, None, None], fixed, best)
            top = np.where(better, fixed_top, top)
        gap = np.full(K, np.inf)
        spent = np.zeros(K, dtype=np.int64)
        if threshold is not None and iterations > 0:
            over = np.flatnonzero((top > threshold) & (top > 0))
            if over.size:
                active = np.ones((K, N), dtype=bool) if hint is None else _at_max(Fh)
                F0 = self.minimum_norm(w[over])
                scale = _max_norm(F0)[:, None]
                f0 = (F0 / scale[..., None]).transpose(2, 0, 1)
                y0 = self._null_coordinates(w[over], F0, best[over]) / scale
                kkt = self._active_set(f0, y0, active=active[over], max_iterations=iterations)
                F = (f0 + kkt.y @ self._ZcT).transpose(1, 2, 0) * scale[..., None]
                Ftop = _max_norm(F)
                better = Ftop < top[over]
                best[over[better]] = F[better]
                top[over[better]] = Ftop[better]
                gap[over] = np.where(better & kkt.certified, kkt.gap * scale[:, 0], np.inf)
                spent[over] = kkt.iterations
        return Split(forces=best, max_force=top, gap=gap, iterations=spent)

    def _null_coordinates(self, w: Array, F0: Array, F: Array) -> Array:
        """y with F0 + Z y the split F corrected onto M F = w (Z'(F - F0), Z orthonormal)."""
        return np.asarray((F - F0).reshape(F.shape[0], -1) @ self.Z)

    # -- the active-set Newton polish ----------------------------------------------------------

    def _active_set(
        self,
        f0: Array,
        y: Array,
        t: Array | None = None,
        mu: Array | None = None,
        active: NDArray[np.bool_] | None = None,
        max_iterations: int = POLISH_ITERATIONS,
    ) -> _Polish:
        """Newton's method on the optimality conditions of min t s.t. ||F_i(y)|| <= t with a
        guessed set of active modules (those at the max), in the scaled units of f0.

        Unknowns y (m), t, mu (N); equations sum_i mu_i Z_i'F_i = 0 (m), t sum_i mu_i = 1, and
        per module (||F_i||^2 - t^2) / 2 = 0 if active, mu_i = 0 if not. A solution with
        mu >= 0 and every ||F_i|| <= t is optimal, and z_i = (mu_i t, -mu_i F_i) is then a
        dual point (:meth:`_certificate` bounds the gap from it; a row is certified when
        that bound is at most CERTIFY_RTOL). Where a multiplier comes out negative its
        module is dropped, where an inactive module exceeds t it is added, and Newton goes on
        (ACTIVE_ROUNDS times at most). Why: from a start near the optimum (a warm split, or
        the interior point at CROSSOVER_RTOL) it converges quadratically, in 2-3 iterations,
        to rounding.

        Args:
            f0: The scaled minimum-norm split, (2, R, N).
            y: Start, (R, m).
            t: Start max force, (R,), else the start's max force.
            mu: Start multipliers, (R, N), else least squares at the start.
            active: The modules taken to be at the max, (R, N), else all.
            max_iterations: Newton iterations at most.
        """
        R, N = y.shape[0], self.N
        m = 2 * N - 3
        y = y.copy()
        F = f0 + y @ self._ZcT
        norm = np.sqrt(F[0] ** 2 + F[1] ** 2)
        t = norm.max(axis=1) if t is None else t.copy()
        active = np.ones((R, N), dtype=bool) if active is None else active.copy()
        if mu is None:
            mu = np.maximum(self._multipliers(F, t, active), 0.0)
            mu = np.where(active & (mu <= 0), 1e-3 / (N * t[:, None]), mu)
            mu /= (t * _rowsum(mu))[:, None]
        else:
            mu = np.where(active, mu, 0.0)
        ZxT, ZyT = self._ZcT[0], self._ZcT[1]  # (m, N)
        iterations = np.zeros(R, dtype=np.int64)
        certified = np.zeros(R, dtype=bool)
        gap = np.full(R, np.inf)
        rounds = np.zeros(R, dtype=np.int64)
        rows = np.arange(R)
        eye = np.arange(N)
        for it in range(max_iterations + 1):
            Fr, tr, mr, ar = F[:, rows], t[rows], mu[rows], active[rows]
            Ra = rows.size
            gx = ZxT * Fr[0][:, None, :] + ZyT * Fr[1][:, None, :]  # (Ra, m, N): Z_i'F_i
            n2 = Fr[0] ** 2 + Fr[1] ** 2
            res = np.empty((Ra, m + 1 + N))
            res[:, :m] = (gx @ mr[..., None])[..., 0]
            res[:, m] = tr * _rowsum(mr) - 1
            res[:, m + 1 :] = np.where(ar, 0.5 * (n2 - tr[:, None] ** 2), mr)
            # the certificate of this iterate, where it is near a solution: z_i = (mu_i T,
            # -mu_i F_i), mu clipped at 0 and T = max_i ||F_i|| (see _certificate)
            resmax = np.abs(res).max(axis=1)
            ok = np.zeros(Ra, dtype=bool)
            near = np.flatnonzero(resmax <= ACTIVE_RESIDUAL)
            if near.size:
                top = np.sqrt(n2[near].max(axis=1))
                mc = np.maximum(mr[near], 0.0)
                Fn = Fr[:, near]
                z = np.stack([mc * top[:, None], -mc * Fn[0], -mc * Fn[1]])
                bound = self._certificate(f0[:, rows[near]], z, top)
                ok[near] = bound <= CERTIFY_RTOL * top
                gap[rows[near[ok[near]]]] = bound[ok[near]]
                certified[rows[ok]] = True
            # converged on the wrong active set: drop the most negative multiplier, else add
            # the module most over the max
            small = ~ok & (resmax <= ACTIVE_RESIDUAL)
            negative = ar & (mr < 0)
            over = ~ar & (n2 > tr[:, None] ** 2)
            wrong = small & (negative.any(axis=1) | over.any(axis=1))
            change = wrong & (rounds[rows] < ACTIVE_ROUNDS)
            if np.any(change):
                rc = rows[change]
                has_neg = negative[change].any(axis=1)
                drop = np.where(negative[change], mr[change], np.inf).argmin(axis=1)
                add = np.where(over[change], n2[change], -np.inf).argmax(axis=1)
                active[rc[has_neg], drop[has_neg]] = False
                mu[rc[has_neg], drop[has_neg]] = 0.0
                active[rc[~has_neg], add[~has_neg]] = True
                rounds[rc] += 1
                res[change, m + 1 :] = np.where(
                    active[rc], 0.5 * (n2[change] - tr[change, None] ** 2), mu[rc]
                )
            # stuck: the wrong active set with no changes left, or converged uncertified
            stuck = (wrong & ~change) | (~ok & ~wrong & (resmax <= POLISH_RESIDUAL))
            go = ~ok & ~stuck & np.all(np.isfinite(res), axis=1)
            if it == max_iterations or not np.any(go):
                break
            rows, gx, res = rows[go], gx[go], res[go]
            Fr, tr, mr, ar = F[:, rows], t[rows], mu[rows], active[rows]
            Ra = rows.size
            J = np.zeros((Ra, m + 1 + N, m + 1 + N))
            Zx, Zy = self._Zc[0], self._Zc[1]
            J[:, :m, :m] = (ZxT * mr[:, None, :]) @ Zx + (ZyT * mr[:, None, :]) @ Zy
            J[:, :m, m + 1 :] = gx
            J[:, m, m] = _rowsum(mr)
            J[:, m, m + 1 :] = tr[:, None]
            J[:, m + 1 :, :m] = np.where(ar[..., None], np.swapaxes(gx, 1, 2), 0.0)
            J[:, m + 1 :, m] = np.where(ar, -tr[:, None], 0.0)
            J[:, m + 1 + eye, m + 1 + eye] = np.where(ar, 0.0, 1.0)
            step = _solve(J, -res)
            y[rows] += step[:, :m]
            t[rows] += step[:, m]
            mu[rows] += step[:, m + 1 :]
            iterations[rows] += 1
            F[:, rows] = f0[:, rows] + y[rows] @ self._ZcT
        return _Polish(y=y, t=t, mu=mu, gap=gap, certified=certified, iterations=iterations)

    def _certificate(self, f0: Array, z: Array, top: Array) -> Array:
        """An upper bound on top - value from a dual guess z (3, R, N) (z_i0 >= 0), for a split
        whose max force is top (R,): z's equality residual (the force parts' E'z, which
        should be 0) removed by subtracting Z r from the force parts (Z orthonormal), each z_i0
        raised to keep z_i in its cone, and z scaled to sum_i z_i0 = 1 make a dual feasible
        point; then the value is at least -h'z = -sum_i F0_i'z_i1 (weak duality). Inf where z
        is 0."""
        r = z[1] @ self._Zc[0] + z[2] @ self._Zc[1]  # (R, m)
        fix = r @ self._ZcT  # (2, R, N)
        zx, zy = z[1] - fix[0], z[2] - fix[1]
        z0 = np.maximum(z[0], np.sqrt(zx * zx + zy * zy))
        total = _rowsum(z0)
        lower = -_rowsum(f0[0] * zx + f0[1] * zy) / np.where(total > 0, total, 1.0)
        return np.asarray(np.where(total > 0, top - lower, np.inf))

    def _multipliers(self, F: Array, t: Array, active: NDArray[np.bool_]) -> Array:
        """Least-squares multipliers at a split: min ||sum_i mu_i Z_i'F_i||^2 +
        (t sum_i mu_i - 1)^2 over the active mu_i (the others 0)."""
        R, N = t.shape[0], self.N
        gx = self._ZcT[0] * F[0][:, None, :] + self._ZcT[1] * F[1][:, None, :]  # (R, m, N)
        G = np.swapaxes(gx, 1, 2) @ gx + (t**2)[:, None, None]
        rhs = np.broadcast_to(t[:, None], (R, N)).copy()
        eye = np.eye(N, dtype=bool)[None]
        both = active[:, :, None] & active[:, None, :]
        G = np.where(both, G, np.where(eye, 1.0, 0.0))
        rhs = np.where(active, rhs, 0.0)
        return _solve(G, rhs)

    # -- the interior point ---------------------------------------------------------------------

    def _interior_point(self, f0: Array, max_iterations: int, gap_rtol: float) -> _Path:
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
        """
        N, R = self.N, f0.shape[1]
        n = 2 * N - 2
        x = np.zeros((R, n))
        x[:, 0] = 1.0 + 1.0 / N  # the minimum-norm split (y = 0) inside every cone
        s = self._slacks(f0, x)
        z = np.zeros((3, R, N))
        z[0] = 1.0 / N
        idx = np.arange(R)  # the rows still iterating
        xs, zs, f0_all = x.copy(), z.copy(), f0
        count = np.zeros(R, dtype=np.int64)
        for it in range(max_iterations + 1):
            rd = self._dual_map(z)
            rd[:, 0] -= 1.0
            sz = _rowsum(s[0] * z[0] + s[1] * z[1] + s[2] * z[2])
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
            A = self._scaled(w, eta).reshape(Ra, 3 * N, n)
            At = np.swapaxes(A, 1, 2)
            H = At @ A

            system = _Newton(A=A, At=At, H=H, w=w, eta=eta, ZcT=self._ZcT)

            # predictor (affine scaling): q = -lambda
            _, ds_a, dz_a, dzt_a = system.direction(-lam, rd)
            a = _max_step(s, z, ds_a, dz_a, 1.0)[:, None]
            sa, za = s + a * ds_a, z + a * dz_a
            rho = _rowsum(sa[0] * za[0] + sa[1] * za[1] + sa[2] * za[2]) / sz
            sigma = np.clip(rho, 0.0, 1.0) ** 3
            # corrector: lambda o q = -lambda o lambda - (W^-1 ds_a) o (W dz_a) + sigma mu e
            d = -_jordan(lam, lam) - _jordan(-lam - dzt_a, dzt_a)
            d[0] += (sigma * mu)[:, None]
            dx, ds, dz, _ = system.direction(_arrow_solve(lam, d), rd * (1 - sigma)[:, None])
            alpha = _max_step(s, z, ds, dz, STEP_FRACTION)
            x = x + alpha[:, None] * dx
            z = z + alpha[:, None] * dz
            s = self._slacks(f0, x)
            count[idx] += 1
        F = f0_all + xs[:, 1:] @ self._ZcT
        gaps = self._certificate(f0_all, zs, np.sqrt(F[0] ** 2 + F[1] ** 2).max(axis=1))
        return _Path(y=xs[:, 1:], t=xs[:, 0], z=zs, gap=gaps, iterations=count)

    def _scaled(self, w: Array, eta: Array) -> Array:
        """A = W^-1 E stacked component first, shape (R, 3, N, n): W^-1 = J Wbar J / eta
        applied to E_i's columns e_0 and (0, Z_i[:, j])."""
        R, N = eta.shape
        inv = 1.0 / eta
        Z0, Z1 = self._Zc[0], self._Zc[1]  # (N, m)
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

    def _slacks(self, f0: Array, x: Array) -> Array:
        """s_i = (t, F0_i + Z_i y), component first: shape (3, R, N)."""
        s = np.empty((3, x.shape[0], self.N))
        s[0] = x[:, 0:1]
        s[1:] = f0 + x[:, 1:] @ self._ZcT
        return s

    def _dual_map(self, z: Array) -> Array:
        """E'z = (sum_i z_i0, sum_i Z_i' z_i1) for z (3, R, N), shape (R, n)."""
        out = np.empty((z.shape[1], 2 * self.N - 2))
        out[:, 0] = _rowsum(z[0])
        zz = z[1:] @ self._Zc
        out[:, 1:] = zz[0] + zz[1]
        return out


# -- second-order-cone algebra: cones of dimension 3, component first (3, R, N) ----------------


def _rowsum(a: Array) -> Array:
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


# -- helpers ---------------------------------------------------------------------------------


def _solve(A: Array, b: Array) -> Array:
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


def _wrenches(wrench: Array) -> Array:
    w = np.asarray(wrench, dtype=float)
    if w.ndim != 2 or w.shape[1] != 3:
        raise ValueError(f"wrench must have shape (K, 3), not {w.shape}")
    return w


def _forces(forces: Array, K: int, N: int) -> Array:
    F = np.asarray(forces, dtype=float)
    if F.shape != (K, N, 2):
        raise ValueError(f"forces must have shape ({K}, {N}, 2), not {F.shape}")
    return F


def _at_max(F: Array) -> NDArray[np.bool_]:
    """The modules at a split's max (within 1e-6), (K, N): an optimal split's active modules;
    all of them where that leaves two or more below the max (no optimum: modules not all at
    one point leave at most one below it)."""
    n = np.sqrt(F[..., 0] ** 2 + F[..., 1] ** 2)
    active = n >= (1 - 1e-6) * n.max(axis=1, keepdims=True)
    active[active.sum(axis=1) < F.shape[1] - 1] = True
    return np.asarray(active)


def _max_norm(F: Array) -> Array:
    """max_i ||F_i|| per step of forces (K, N, 2)."""
    return np.asarray(np.sqrt(F[..., 0] ** 2 + F[..., 1] ** 2).max(axis=1))


@lru_cache(maxsize=32)
def _model(key: bytes, N: int) -> ForceModel:
    return ForceModel(np.frombuffer(key).reshape(N, 2))


def force_model(positions: Array | ForceModel) -> ForceModel:
    """The ForceModel of a layout, built once per distinct positions (cached)."""
    if isinstance(positions, ForceModel):
        return positions
    r = np.ascontiguousarray(positions, dtype=float)
    if r.ndim != 2 or r.shape[1] != 2:
        raise ConfigError(f"module positions must have shape (N, 2), not {r.shape}")
    return _model(r.tobytes(), r.shape[0])


def optimal_split(
    positions: Array | ForceModel, wrench: Array, warm: Array | None = None
) -> tuple[Array, Array]:
    """The split with the smallest max module force per step (see
    :meth:`ForceModel.optimal_split`): forces (K, N, 2) [N] and their max (K,) [N]."""
    split = force_model(positions).optimal_split(wrench, warm)
    return split.forces, split.max_force


def certified_split(
    positions: Array | ForceModel,
    wrench: Array,
    hint: Array | None = None,
    threshold: float | None = None,
) -> tuple[Array, Array]:
    """A cheap split with M F = w and its max force per step (see
    :meth:`ForceModel.certified_split`): forces (K, N, 2) [N] and their max (K,) [N]."""
    split = force_model(positions).certified_split(wrench, hint, threshold)
    return split.forces, split.max_force
