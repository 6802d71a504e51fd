"""The row assembler: the program's A and b written block by block in cone order, as COO
triplets whose assembly positions are kept, so that the compiled pattern can be refreshed by
position; and the core's own row blocks (the dynamics, the step-1 half-planes, the contracted
steering cones).

Row blocks, in the program's cone order:
  zero    the dynamics e^k = e^(k-1) + tau * Rot(psi_0) nu^(k-1) - (xi_r^k - xi_r^(k-1)), then
          plugin equalities;
  nonneg  the exact step-1 steering half-planes (eq. 12 about each wheel's held heading), then
          plugin inequalities;
  soc     the contracted steering balls of Prop. 1 for k = 2..K (size 5), or the tangent cones
          (size 3), then plugin cones.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..backends import ConeKind, ConeSpec
from ..errors import PluginError
from ..model.build import Model
from ..terms import Array
from .plugin_blocks import Block


@dataclass
class RowAssembler:
    """Rows of A (COO triplets, in assembly order) and of b, with the cones they form.

    Attributes:
        n: Columns of A (the decision vector's length).
        row: The next free row.
        cones: The cones so far, in row order.
        placed: Per constraint term, where each of its blocks went: (block index, first row,
            first assembly position, entries, rows, the block).
    """

    n: int
    row: int = 0
    cones: list[ConeSpec] = field(default_factory=list)
    placed: dict[int, list[tuple[int, int, int, int, int, Block]]] = field(default_factory=dict)
    _rows: list[np.ndarray] = field(default_factory=list)
    _cols: list[np.ndarray] = field(default_factory=list)
    _vals: list[Array] = field(default_factory=list)
    _b: list[Array] = field(default_factory=list)
    _cursor: int = 0  # entries so far

    def add(self, r: np.ndarray, c: np.ndarray, v: Array) -> np.ndarray:
        """Entries at rows ``r`` and columns ``c`` (any shapes that agree); their assembly
        positions, in the same shape flattened."""
        self._rows.append(np.asarray(r, dtype=np.int64).ravel())
        self._cols.append(np.asarray(c, dtype=np.int64).ravel())
        self._vals.append(np.asarray(v, dtype=float).ravel())
        size = self._rows[-1].size
        idx = np.arange(self._cursor, self._cursor + size)
        self._cursor += size
        return idx

    def rows(self, count: int, b: Array | None = None) -> int:
        """Take the next ``count`` rows (their b: ``b``, or zeros); their first row."""
        first = self.row
        self._b.append(np.zeros(count) if b is None else b)
        self.row += count
        return first

    def plugin_blocks(self, term_blocks: list[list[Block]], kind: str) -> int:
        """Every constraint term's blocks of one kind, in term order; the rows they took."""
        count = 0
        for t, blocks in enumerate(term_blocks):
            for j, blk in enumerate(blocks):
                if blk.kind != kind:
                    continue
                start = self._cursor
                self.add(self.row + blk.rows, blk.cols, blk.vals)
                self.placed.setdefault(t, []).append(
                    (j, self.row, start, blk.vals.size, blk.b.size, blk)
                )
                if kind == "soc":
                    self.cones.extend([ConeSpec(ConeKind.SOC, blk.dim)] * (blk.b.size // blk.dim))
                self.rows(blk.b.size, blk.b)
                count += blk.b.size
        return count

    def finish(self) -> tuple[sp.csc_matrix, np.ndarray, Array, np.ndarray, Array]:
        """A in CSC with its pattern (explicit zeros kept), and how assembly maps onto it.

        Returns:
            (A, perm, coo_vals, csc_pos, b): ``A.data == coo_vals[perm]``; ``csc_pos`` maps an
            assembly position to its position in ``A.data``; b the constant right-hand side.

        Raises:
            PluginError: two entries at one position (a term wrote a row twice).
        """
        coo_vals = np.concatenate(self._vals)
        tag = sp.coo_matrix(
            (
                np.arange(1, coo_vals.size + 1, dtype=float),
                (np.concatenate(self._rows), np.concatenate(self._cols)),
            ),
            shape=(self.row, self.n),
        ).tocsc()
        tag.sort_indices()
        if tag.nnz != coo_vals.size:
            raise PluginError("two constraint entries share a position; a term wrote a row twice")
        perm = tag.data.astype(np.int64) - 1
        A = tag.copy()
        A.data = coo_vals[perm]
        csc_pos = np.empty_like(perm)
        csc_pos[perm] = np.arange(perm.size)
        b = np.concatenate(self._b) if self._b else np.zeros(0)
        return A, perm, coo_vals, csc_pos, b


@dataclass(frozen=True)
class DynamicsRows:
    """Where the dynamics' entries that change with the state live (assembly positions).

    Attributes:
        rot: The rotation entries, (K-1, 4).
        omega: With the exact prediction, the x, y rows at omega^(k-1), (K-1, 2); else empty.
        psi: The same at the heading error e^(k-1)_psi.
    """

    rot: np.ndarray
    omega: np.ndarray
    psi: np.ndarray


def dynamics_rows(asm: RowAssembler, model: Model) -> DynamicsRows:
    """The 3K equality rows of the dynamics (eq. 19): +e^k - e^(k-1) - move(nu^(k-1))."""
    K = model.K
    k = np.arange(K)
    eq_rows = 3 * k[:, None] + np.arange(3)[None, :]
    asm.add(eq_rows, 3 * K + eq_rows, np.ones((K, 3)))  # +e^k
    rot = np.zeros((0, 4), dtype=np.int64)
    omega = psi = np.zeros((0, 2), dtype=np.int64)
    if K > 1:
        asm.add(eq_rows[1:], 3 * K + eq_rows[:-1], -np.ones((K - 1, 3)))  # -e^(k-1)
        r = eq_rows[1:]
        nu_prev = 3 * (k[1:, None] - 1)
        rot = asm.add(
            np.stack([r[:, 0], r[:, 0], r[:, 1], r[:, 1]], axis=1),
            np.stack([nu_prev[:, 0], nu_prev[:, 0] + 1, nu_prev[:, 0], nu_prev[:, 0] + 1], 1),
            np.zeros((K - 1, 4)),
        ).reshape(K - 1, 4)
        asm.add(r[:, 2], nu_prev[:, 0] + 2, -model.tau * np.ones(K - 1))
    if K > 1 and model.prediction == "exact":
        # the linearised exact step also moves x, y with omega^(k-1) and e^(k-1)_psi; the
        # entries are in the pattern from the start (values set per iteration)
        xy = eq_rows[1:, :2]
        zeros = np.zeros((K - 1, 2))
        omega = asm.add(xy, np.repeat(nu_prev + 2, 2, axis=1), zeros).reshape(K - 1, 2)
        psi_prev = 3 * K + 3 * (k[1:, None] - 1) + 2
        psi = asm.add(xy, np.repeat(psi_prev, 2, axis=1), zeros).reshape(K - 1, 2)
    asm.rows(3 * K)
    return DynamicsRows(rot, omega, psi)


def step1_rows(asm: RowAssembler, N: int) -> tuple[int, np.ndarray]:
    """The 2N step-1 half-planes (their values set every period): (first row, assembly
    positions of their entries, shape (2N, 3))."""
    r1 = asm.row + np.arange(2 * N)
    idx = asm.add(np.repeat(r1, 3), np.tile(np.arange(3), 2 * N), np.zeros(6 * N))
    return asm.rows(2 * N), idx.reshape(2 * N, 3)


def tangent_rows(asm: RowAssembler, model: Model, RH: Array) -> np.ndarray:
    """The tangent cones of ``contraction = "cone"`` for k = 2..K, 2N(K-1) cones of size 3
    (rows t = e'(a + R_j b), then a - R_j b); assembly positions of each cone's t row, whose
    values are set every iteration, shape (2N(K-1), 6)."""
    K, N, H = model.K, model.N, model.H
    jj, kk, nn = np.meshgrid(np.arange(2), np.arange(2, K + 1), np.arange(N), indexing="ij")
    base = asm.row + 3 * np.arange(jj.size).reshape(jj.shape)
    both = np.concatenate([3 * (kk[..., None] - 2), 3 * (kk[..., None] - 1)], axis=-1)
    cols6 = (both[..., :, None] + np.arange(3)).reshape(*jj.shape, 6)
    idx = asm.add(
        np.broadcast_to(base[..., None], cols6.shape), cols6, np.zeros(cols6.shape)
    ).reshape(-1, 6)
    r = base[..., None, None] + 1 + np.arange(2)[:, None] + np.zeros(3, dtype=int)
    for step, entries in ((kk - 1, -H[nn]), (kk, RH[jj, nn])):
        c = 3 * (step[..., None, None] - 1) + np.arange(3) + np.zeros((2, 1), dtype=int)
        asm.add(r, c, entries)
    asm.rows(3 * jj.size)
    asm.cones.extend([ConeSpec(ConeKind.SOC, 3)] * jj.size)
    return idx


def ball_rows(asm: RowAssembler, model: Model) -> None:
    """The contracted balls of Prop. 1 for k = 2..K, 2N(K-1) cones of size 5 (rows t, a(2),
    b(2)); their A never changes, only b (set every iteration)."""
    K, N, H = model.K, model.N, model.H
    jj, kk, nn = np.meshgrid(np.arange(2), np.arange(2, K + 1), np.arange(N), indexing="ij")
    base = asm.row + 5 * np.arange(jj.size).reshape(jj.shape)
    negH = -H[nn]  # (2, K-1, N, 2, 3)
    for part, step in ((1, kk - 1), (3, kk)):
        r = base[..., None, None] + part + np.arange(2)[:, None] + np.zeros(3, dtype=int)
        c = 3 * (step[..., None, None] - 1) + np.arange(3) + np.zeros((2, 1), dtype=int)
        asm.add(r, c, negH)
    asm.rows(5 * jj.size)
    asm.cones.extend([ConeSpec(ConeKind.SOC, 5)] * jj.size)
