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
  stage does not certify gets the interior point in full (the interior point and its cone
  algebra: :mod:`swmr_cli.planner.force_ipm`; the Newton stage:
  :mod:`swmr_cli.planner.force_polish`). The audit
  (``swmr_cli/audit/forces.py``) maximises the dual over the rigid motions instead, so that
  the two cannot share a mistake.
* :meth:`ForceModel.certified_split` is the cheap certificate: the better, per step, of a
  hint corrected onto M F = w by the minimum-norm correction and the minimum-norm split; only
  the steps above a threshold get a few Newton iterations of the polish started from it.

Per step the wrench is scaled so that the minimum-norm split's max force is 1 (the value is
positively homogeneous), so that the tolerances are relative.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..terms import Array
from .force_ipm import GAP_RTOL as GAP_RTOL
from .force_ipm import MAX_ITERATIONS as MAX_ITERATIONS
from .force_ipm import STEP_FRACTION as STEP_FRACTION
from .force_ipm import interior_point
from .force_polish import ACTIVE_RESIDUAL as ACTIVE_RESIDUAL
from .force_polish import ACTIVE_ROUNDS as ACTIVE_ROUNDS
from .force_polish import CERTIFY_RTOL as CERTIFY_RTOL
from .force_polish import POLISH_ITERATIONS as POLISH_ITERATIONS
from .force_polish import POLISH_RESIDUAL as POLISH_RESIDUAL
from .force_polish import active_set

#: Cold optimal_split runs the interior point to this relative gap, then the active-set Newton
#: polish (which needs the right active modules, clear by then, and converges quadratically).
CROSSOVER_RTOL = 1e-5

#: The polish starts with the interior point's modules active whose multiplier is above this
#: fraction of the largest.
ACTIVE_MU = 1e-3

#: Newton iterations of the polish certified_split spends on a step above its threshold.
CERTIFY_ITERATIONS = 3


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

    def lower_bound(self, wrench: Array) -> Array:
        """A lower bound on the smallest max module force of wrenches (K, 3), shape (K,) [N]:
        the dual point z = (M M')^-1 w of the minimum-norm split F0 = M' z (weak duality:
        z'w = sum_i (M_i' z)'F_i <= max_i ||F_i|| sum_i ||M_i' z|| for every split F), so
        sum_i ||F0_i||^2 / sum_i ||F0_i||; exact where the minimum-norm split loads every
        module alike. Rounded down by 1e-12 relative, so that it never rejects a wrench that
        rounding alone puts over a limit."""
        F0 = self.minimum_norm(_wrenches(wrench))
        size = np.hypot(F0[..., 0], F0[..., 1])
        total = size.sum(axis=1)
        bound = (size * size).sum(axis=1) / np.where(total > 0.0, total, 1.0)
        return np.asarray(bound * (1.0 - 1e-12))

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
            kkt = active_set(self._Zc, self._ZcT, f0, y, active=active)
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
        ip = interior_point(self._Zc, self._ZcT, f0, MAX_ITERATIONS, CROSSOVER_RTOL)
        mu = ip.z[0] / ip.t[:, None]
        active = mu > ACTIVE_MU * mu.max(axis=1, keepdims=True)
        kkt = active_set(self._Zc, self._ZcT, f0, ip.y, ip.t, mu, active)
        y, gap = kkt.y, np.where(kkt.certified, kkt.gap, np.inf)
        spent = ip.iterations + kkt.iterations
        bad = np.flatnonzero(~kkt.certified)
        if bad.size:
            full = interior_point(self._Zc, self._ZcT, f0[:, bad], MAX_ITERATIONS, GAP_RTOL)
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
        ``iterations`` Newton iterations of the polish (:func:`.force_polish.active_set`)
        started from it, with the hint's modules at its max taken as active: every iterate is a
        split (F0 + Z y), the better one is kept, and where the polish converges it is the
        optimum.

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
                kkt = active_set(
                    self._Zc, self._ZcT, f0, y0, active=active[over], max_iterations=iterations
                )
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


# -- helpers ----------------------------------------------------------------------------------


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
