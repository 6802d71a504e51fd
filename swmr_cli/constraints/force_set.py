"""``module_force``'s sets for the solver: the linearisation about the held state (the period's
cones) and the contracted inner set about a feasible iterate (Algorithm 1's, every iteration).

Both are written on one pattern (docs/theory.md, "Module forces"): per wrench k (steps 1..K,
then the braking profile's A and A + C) and module i the second-order cone
(t_ki, F_ki(x)) with F_ki = o_ki + S_i lin_k(x; p_k), lin_k the wrench with omega-bar J v-bar
(omega J v at nu^K for A + C) linearised about a point p_k and S_i module i's rows of the
minimum-norm map; per bilinear wrench (the K steps and A + C) the trust-region cone
(rho_k, c (omega-bar - p_omega), (v-bar - p_v) / c), c = sqrt(max_i ||r_i||) [m^(1/2)].

* About the held state (:meth:`ForceSet.held`): p_k = nu^0, o = 0, t = F_max and the
  trust regions inactive (``INACTIVE``): the minimum-norm split of the linearised wrench, not
  an inner set.
* About an iterate nu-hat with a split F-hat of its wrenches w-hat (:meth:`ForceSet.inner`):
  p_k the iterate's own means, o_ki = F-hat_ki - S_i w-hat_k, so every point's forces
  F-hat_i + S_i (w - w-hat) - S_i R make its wrench w, R = m d-omega J d-v the bilinear rest,
  ||R|| <= m rho_k^2 / 2 on the trust region (AM-GM). With t_ki = L_k - sigma_i m rho_k^2 / 2
  (sigma_i = ||S_i[:, :2]||_2) every point of the set has a split within L_k, and with
  rho_k^2 = theta min_i 2 (L_k - ||F-hat_ki||) / (sigma_i m) the iterate is in it.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from ..expressions import Affine, Cone, Horizon
from ..terms import Array

#: Radius [m^(1/2)/s] of the trust regions in the held-state cones, where nothing bounds the
#: rest (the small problems' sets): large enough never to bind.
INACTIVE = 1e4

#: The share of an anchor's slack the inner set gives to the bilinear rest (the rest goes to
#: the linear part of the step).
THETA = 0.5


class ForceSet:
    """The fixed pieces of one horizon: the wrench rows as maps of (x, nu^0, 1).

    Args:
        h: Any horizon of the length (its matrices are used, not its state).
        mass, moi: [kg], [kg m^2].
        lstsq: The minimum-norm map M^+, shape (2N, 3).
        brake_steps: J, the braking profile's steps.
    """

    def __init__(self, h: Horizon, mass: float, moi: float, lstsq: Array, brake_steps: int):
        K, tau = h.K, h.tau
        N = lstsq.shape[0] // 2
        S = K + 2
        self.K, self.N, self.S, self.mass = K, N, S, mass
        n = h.n
        self.n = n
        # maps of e = (x, nu^0, 1): the increments and the means of every step, nu^K
        inc = np.zeros((3 * K, n + 4))
        inc[:, :n] = h.increments().M.toarray()
        inc[:3, n : n + 3] = -np.eye(3)
        nus = np.zeros((3 * K, n + 4))
        nus[:, :n] = h.nus().M.toarray()
        bar = nus - 0.5 * inc
        last = nus[3 * (K - 1) : 3 * K]
        self.bar = bar.reshape(K, 3, n + 4)
        self.last = last
        brake = 1.0 / (brake_steps * tau)
        z = np.zeros((1, n + 4))
        zk = np.zeros((K, n + 4))
        sx, sy, sw = inc[0::3], inc[1::3], inc[2::3]
        bx, by, bw = bar[0::3], bar[1::3], bar[2::3]
        lx, ly, lw = last[0:1], last[1:2], last[2:3]
        ax, ay, aw = -mass * brake * lx, -mass * brake * ly, -moi * brake * lw

        def rows(step: Array, a: Array, b: Array) -> Array:
            return np.vstack([step, a, b])

        m = mass
        self.R0 = np.vstack(
            [
                rows((m / tau) * sx, ax, ax),
                rows((m / tau) * sy, ay, ay),
                rows((moi / tau) * sw, aw, aw),
            ]
        )
        # times p_omega, p_vy, p_vx of each wrench's linearisation point
        self.R1 = np.vstack([rows(-m * by, z, -m * ly), rows(m * bx, z, m * lx), rows(zk, z, z)])
        self.R2 = np.vstack([rows(-m * bw, z, -m * lw), rows(zk, z, z), rows(zk, z, z)])
        self.R3 = np.vstack([rows(zk, z, z), rows(m * bw, z, m * lw), rows(zk, z, z)])
        Q = np.zeros((2 * N * S, 3 * S))
        for k in range(S):
            for j in range(3):
                Q[2 * N * k : 2 * N * (k + 1), j * S + k] = lstsq[:, j]
        self.Q = Q
        self.bilinear = np.r_[np.ones(K, dtype=bool), False, True]  # no rest in A
        self.sigma = np.linalg.norm(lstsq.reshape(N, 2, 3)[:, :, :2], ord=2, axis=(1, 2))
        self.c = math.sqrt(float(np.max(np.hypot(h.positions[:, 0], h.positions[:, 1]))))
        order = []
        for cone in range(N * S):
            order += [cone, N * S + 2 * cone, N * S + 2 * cone + 1]
        self.order = np.array(order)
        # the trust regions' rows (c omega, v_x / c, v_y / c) of the K means, then of nu^K
        pts = np.concatenate([self.bar, last[None]])  # (K + 1, 3, n + 4)
        scale = np.array([1.0 / self.c, 1.0 / self.c, self.c])
        self.trust = pts[:, [2, 0, 1]] * scale[[2, 0, 1], None]  # (K + 1, 3, n + 4)
        self.trust_scale = scale[[2, 0, 1]]
        # the matrices' patterns, fixed (so each call fills values only): the trust regions'
        # matrix is constant; the force rows' entries are those of any linearisation point
        M = np.concatenate([np.zeros((K + 1, 1, n)), self.trust[:, :, :n]], axis=1)
        self.trust_matrix = sp.csr_array(M.reshape(-1, n))
        some = np.abs(self.R0) + np.abs(self.R1) + np.abs(self.R2) + np.abs(self.R3)
        mask = np.vstack([np.zeros((N * S, n)), np.abs(Q) @ some[:, :n]])[self.order] > 0.0
        pattern = sp.csr_array(mask.astype(float))
        self.force_pattern = (pattern.indices.copy(), pattern.indptr.copy(), mask.shape)
        self.force_at = np.flatnonzero(mask.ravel())

    def forces(self, points: Array) -> Array:
        """Every module force of every wrench as a map of e = (x, nu^0, 1), linearised about
        ``points`` (S, 3) (one (v_x, v_y, omega) per wrench), shape (2 N S, n + 4)."""
        S = self.S
        pvx, pvy, pw = (np.tile(points[:, j], 3)[:, None] for j in range(3))
        W = self.R0 + pw * self.R1 + pvy * self.R2 + pvx * self.R3
        # the linearisation's constant, - m p_omega J p_v, in the bilinear wrenches
        rest = np.where(self.bilinear, self.mass * points[:, 2], 0.0)
        W[:S, -1] += rest * points[:, 1]
        W[S : 2 * S, -1] -= rest * points[:, 0]
        return np.asarray(self.Q @ W)

    def cones(
        self, nu0: Array, F: Array, offset: Array, t: Array, points: Array, radii: Array
    ) -> list[Cone]:
        """The two cone blocks: module forces ``F`` (2 N S, n + 4) plus ``offset`` (2 N S,)
        within ``t`` (N S,); the trust regions about ``points`` (their rows of the K means and
        nu^K) within ``radii`` (K + 1,)."""
        n, e = self.n, np.r_[nu0, 1.0]
        c = F[:, n:] @ e + offset
        rows = np.vstack([np.zeros((t.size, n)), F[:, :n]])[self.order]
        indices, indptr, shape = self.force_pattern
        values = rows.ravel()[self.force_at]
        matrix = sp.csr_array((values, indices, indptr), shape=shape)
        force = Affine(matrix, np.concatenate([t, c])[self.order])
        centre = np.concatenate([points[: self.K], points[-1:]])[:, [2, 0, 1]]
        tc = self.trust[:, :, n:] @ e - centre * self.trust_scale  # (K + 1, 3)
        b = np.concatenate([radii[:, None], tc], axis=1)
        trust = Affine(self.trust_matrix, b.ravel())
        return [Cone("soc", force, 3), Cone("soc", trust, 4)]

    def held(self, nu0: Array, limit: float) -> list[Cone]:
        """The cones linearised about nu^0 held, t = ``limit``, trust regions inactive."""
        points = np.tile(nu0, (self.S, 1))
        F = self.forces(points)
        t = np.full(self.N * self.S, limit)
        radii = np.full(self.K + 1, INACTIVE)
        return self.cones(nu0, F, np.zeros(F.shape[0]), t, points, radii)

    def points(self, nu0: Array, nu_hat: Array) -> Array:
        """The linearisation points of the wrenches about an iterate: each step's mean, then
        nu-hat^K for A and A + C, shape (S, 3)."""
        prev = np.vstack([nu0[None], nu_hat[:-1]])
        return np.vstack([0.5 * (prev + nu_hat), nu_hat[-1:], nu_hat[-1:]])

    def inner(self, nu0: Array, nu_hat: Array, F_hat: Array, limit: float) -> list[Cone]:
        """The inner set about ``nu_hat`` (K, 3) with ``F_hat`` (S, N, 2) a split of its S
        wrenches whose max force is at most ``limit`` where it can be (a wrench above it
        keeps its own max as its limit, so that the iterate stays inside)."""
        points = self.points(nu0, nu_hat)
        F = self.forces(points)
        n = self.n
        e_hat = np.concatenate([nu_hat.ravel(), np.zeros(n - nu_hat.size), nu0, [1.0]])
        offset = F_hat.reshape(-1) - F @ e_hat  # o = F-hat - S w-hat (at the iterate: F-hat)
        size = np.hypot(F_hat[..., 0], F_hat[..., 1])  # (S, N)
        L = np.maximum(limit, size.max(axis=1))
        slack = np.maximum(L[:, None] - size, 0.0)
        rho2 = THETA * np.min(2.0 * slack / (self.sigma * self.mass), axis=1)
        rho2 = np.where(self.bilinear, rho2, 0.0)
        t = (L[:, None] - 0.5 * self.mass * rho2[:, None] * self.sigma).ravel()
        radii = np.sqrt(np.concatenate([rho2[: self.K], rho2[-1:]]))
        return self.cones(nu0, F, offset, t, points, radii)
