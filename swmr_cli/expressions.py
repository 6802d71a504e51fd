"""Affine handles on the planner's quantities (nu^k, u^k, xi^k, z_n^k) that terms write cones on."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from . import motion
from .errors import Inputs

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Affine:
    """An affine expression ``M @ x + c`` of the core's decision vector x.

    Terms never see x itself: they combine the handles a :class:`Horizon` gives them, so the core
    may change its formulation without breaking a plugin.

    Attributes:
        M: Sparse coefficient matrix, shape (m, n).
        c: Constant part, shape (m,).
    """

    M: sp.csr_array
    c: Array

    # Make ``ndarray @ Affine`` call __rmatmul__ instead of numpy's own matmul.
    __array_ufunc__ = None

    @property
    def size(self) -> int:
        """Number of rows m."""
        return int(self.c.shape[0])

    def __add__(self, other: Affine | Array | float) -> Affine:
        if isinstance(other, Affine):
            return Affine(sp.csr_array(self.M + other.M), self.c + other.c)
        return Affine(self.M, self.c + np.broadcast_to(np.asarray(other, float), self.c.shape))

    def __sub__(self, other: Affine | Array | float) -> Affine:
        return self + (-1.0) * other if isinstance(other, Affine) else self + (-np.asarray(other))

    def __radd__(self, other: Array | float) -> Affine:
        return self + other

    def __rsub__(self, other: Array | float) -> Affine:
        return (-1.0) * self + other

    def __rmul__(self, scale: float) -> Affine:
        return Affine(sp.csr_array(self.M * float(scale)), self.c * float(scale))

    def __neg__(self) -> Affine:
        return (-1.0) * self

    def __rmatmul__(self, G: Array) -> Affine:
        G = np.atleast_2d(np.asarray(G, float))
        return Affine(sp.csr_array(sp.csr_array(G) @ self.M), G @ self.c)

    def __getitem__(self, rows: int | slice | Sequence[int]) -> Affine:
        idx = np.arange(self.size)[rows]
        idx = np.atleast_1d(idx)
        return Affine(sp.csr_array(self.M[idx]), self.c[idx])

    def value(self, x: Array) -> Array:
        """Evaluate at a decision vector x."""
        return np.asarray(self.M @ x + self.c)

    @staticmethod
    def constant(c: Array, n: int) -> Affine:
        """An expression that does not depend on x."""
        c = np.atleast_1d(np.asarray(c, float))
        return Affine(sp.csr_array((c.shape[0], n)), c.copy())

    @staticmethod
    def vstack(parts: Sequence[Affine]) -> Affine:
        """Stack rows of several expressions."""
        return Affine(
            sp.csr_array(sp.vstack([p.M for p in parts], format="csr")),
            np.concatenate([p.c for p in parts]),
        )


@dataclass(frozen=True)
class Cone:
    """Rows of a convex cone constraint ``expr in K``.

    Attributes:
        kind: ``"zero"`` (expr == 0), ``"nonneg"`` (expr >= 0) or ``"soc"`` (second-order cones).
        expr: The stacked expression.
        dim: Size of each second-order cone (rows ``t, v_1..v_{dim-1}`` meaning ``||v|| <= t``);
            1 for the other kinds.
    """

    kind: str
    expr: Affine
    dim: int = 1

    def __post_init__(self) -> None:
        if self.kind not in ("zero", "nonneg", "soc"):
            raise ValueError(f"unknown cone kind {self.kind!r}")
        if self.kind == "soc" and (self.dim < 2 or self.expr.size % self.dim):
            raise ValueError("soc rows must be a multiple of dim >= 2")

    @property
    def count(self) -> int:
        """Number of cones of size ``dim`` in this block."""
        return self.expr.size // self.dim


def zero(expr: Affine) -> Cone:
    """``expr == 0``."""
    return Cone("zero", expr)


def nonneg(expr: Affine) -> Cone:
    """``expr >= 0`` element-wise."""
    return Cone("nonneg", expr)


def soc(t: Affine, v: Affine) -> Cone:
    """One second-order cone ``||v|| <= t`` (t a single row)."""
    if t.size != 1:
        raise ValueError("t must be a single row")
    return Cone("soc", Affine.vstack([t, v]), dim=1 + v.size)


def soc_batch(cones: Sequence[Cone]) -> Cone:
    """Merge second-order cones of one size into a single block."""
    dims = {c.dim for c in cones}
    if len(dims) != 1 or any(c.kind != "soc" for c in cones):
        raise ValueError("soc_batch needs second-order cones of one size")
    return Cone("soc", Affine.vstack([c.expr for c in cones]), dim=dims.pop())


@dataclass(frozen=True)
class Square:
    """A convex quadratic cost term ``sum_i w_i * expr_i^2`` (w_i >= 0).

    Attributes:
        expr: The expression being penalised.
        weights: Non-negative weights, shape (expr.size,).
    """

    expr: Affine
    weights: Array

    def __post_init__(self) -> None:
        w = self.weights
        # written so that NaN fails too
        if w.shape != self.expr.c.shape or not (w >= 0.0).all():
            raise ValueError("weights must be non-negative, one per row")


@dataclass
class Horizon:
    """The quantities of one planning horizon as affine handles (eq. 8, 9 and 19).

    The decision vector stacks nu^1..nu^K and the tracking errors e^1..e^K; terms reach it only
    through the methods below. A plugin receives a guarded copy (:meth:`guarded`): read-only
    copies of the arrays, and handles whose matrices are shared read-only with every caller
    (the planner compiles them once), all compared byte for byte after the call.

    Attributes:
        K: Horizon length (steps).
        tau: Step [s].
        positions: Wheel positions d_n, shape (N, 2) [m].
        nu0: Current chassis velocity nu^0, shape (3,) [m/s, m/s, rad/s].
        pose0: Current pose xi(t_0) in the world frame, shape (3,) [m, m, rad].
        reference: Reference poses xi_r^0..xi_r^K, shape (K+1, 3) [m, m, rad].
        turn_rates: Angular velocities omega-hat^l, l = 0..K-1, that schedule the headings at
            which nu^l moves the robot in the pose handles (see :meth:`headings`); None holds
            psi_0 throughout, as eq. (19) does [rad/s].
        plant: The integrator the pose handles follow (:data:`swmr_cli.motion.PLANTS`):
            ``euler`` (eq. 19's step along the scheduled heading) or ``exact`` (the SE(2)
            exponential at the scheduled heading and turn rate).
    """

    K: int
    tau: float
    positions: Array
    nu0: Array
    pose0: Array
    reference: Array
    turn_rates: Array | None = None
    plant: str = "euler"
    #: For a guarded copy: where the shared matrices it hands out are recorded, and the
    #: horizon it copies (whose cached pose handles it shares).
    _inputs: Inputs | None = field(default=None, repr=False, compare=False)
    _source: Horizon | None = field(default=None, repr=False, compare=False)

    def guarded(self, inputs: Inputs) -> Horizon:
        """A copy for one call of plugin code (``cones()``, ``squares()``): its arrays are
        read-only copies (made when the plugin or a handle first reads each) and the
        matrices of its handles are shared read-only, all recorded in ``inputs`` for the
        check after the call."""
        return _GuardedHorizon(self, inputs)

    def _shared(self, name: str, entry: tuple[sp.csr_array, tuple[Array, ...]]) -> sp.csr_array:
        """A cached read-only matrix, recorded in the guarded copy's inputs."""
        M, pristine = entry
        if self._inputs is not None:
            for part, own in zip((M.data, M.indices, M.indptr), pristine, strict=True):
                self._inputs.share(name, part, own)
        return M

    @property
    def n(self) -> int:
        """Length of the decision vector."""
        return 6 * self.K

    @property
    def N(self) -> int:
        """Number of wheels."""
        return int(self.positions.shape[0])

    def _select(self, start: int) -> sp.csr_array:
        return self._shared("a handle's matrix", _selector(self.K, start, 3))

    def nus(self) -> Affine:
        """nu^1..nu^K stacked, shape (3K,)."""
        M = self._shared("h.nus().M", _selector(self.K, 0, 3 * self.K))
        return Affine(M, np.zeros(3 * self.K))

    def increments(self) -> Affine:
        """u^1..u^K stacked (eq. 9), shape (3K,)."""
        c = np.zeros(3 * self.K)
        c[:3] = -self.nu0
        return Affine(self._shared("h.increments().M", _difference(self.K)), c)

    def errors(self) -> Affine:
        """e^1..e^K stacked (eq. 19), shape (3K,)."""
        M = self._shared("h.errors().M", _selector(self.K, 3 * self.K, 3 * self.K))
        return Affine(M, np.zeros(3 * self.K))

    def poses(self) -> Affine:
        """Predicted world poses xi^1..xi^K stacked, shape (3K,) [m, m, rad].

        xi^k = xi_0 + tau * sum_{l<k} Rot(psi-hat^l) nu^l, with the headings of :meth:`headings`
        (the planner schedules them from its current plan; for k <= 2 this is exactly the
        motion of the plant's integrator, since nu^0 and omega^0 are known; with the ``exact``
        plant each step is the SE(2) exponential's map at the scheduled turn rate, so xi^1 is
        exact and xi^2 is exact when omega^1 is the scheduled one). With ``turn_rates`` None
        this is eq. (19).
        The tracking cost keeps eq. (19) through :meth:`errors`.
        """
        if self._source is not None:  # a guarded copy: the source's handles, shared read-only
            entry, (c, pristine) = self._source._poses_entry()
            assert self._inputs is not None
            self._inputs.share("h.poses().c", c, pristine)
            return Affine(self._shared("h.poses().M", entry), c)
        (M, _), (c, _) = self._poses_entry()
        return Affine(M, c)

    def _poses_entry(
        self,
    ) -> tuple[tuple[sp.csr_array, tuple[Array, ...]], tuple[Array, Array]]:
        """The pose handles' matrix and constant, read-only, with their pristine copies."""
        cached: tuple[tuple[sp.csr_array, tuple[Array, ...]], tuple[Array, Array]] | None
        cached = self.__dict__.get("_poses")
        if cached is None:
            built = self._build_poses()
            c = built.c
            c.flags.writeable = False
            cached = (_read_only(sp.csr_array(built.M)), (c, c.copy()))
            self.__dict__["_poses"] = cached
        return cached

    def headings(self) -> Array:
        """psi-hat^l = psi_0 + tau * sum_{j<l} omega-hat^j for l = 0..K-1, shape (K,) [rad]."""
        return motion.scheduled_headings(float(self.pose0[2]), self.turn_rates, self.K, self.tau)

    def pose_steps(self) -> Array:
        """tau * Rot(psi-hat^l) (times V(omega-hat^l tau) with the exact plant) for
        l = 0..K-1, shape (K, 3, 3) (see :meth:`poses`)."""
        if self._source is not None:
            steps = self._source.pose_steps()
            assert self._inputs is not None
            self._inputs.share("h.pose_steps()", steps, self._source.__dict__["_pose_steps"][1])
            return steps
        cached: tuple[Array, Array] | None = self.__dict__.get("_pose_steps")
        if cached is None:
            steps = motion.step_maps(self.headings(), self.tau, self.turn_rates, self.plant)
            steps.flags.writeable = False
            cached = (steps, steps.copy())
            self.__dict__["_pose_steps"] = cached
        return cached[0]

    def _build_poses(self) -> Affine:
        K = self.K
        steps = self.pose_steps()
        M = np.zeros((3 * K, self.n))
        for j in range(1, K):  # nu^j moves every pose after step j
            M[3 * j :, 3 * (j - 1) : 3 * j] = np.tile(steps[j], (K - j, 1))
        c = np.tile(self.pose0 + steps[0] @ self.nu0, K)
        return Affine(sp.csr_array(M), c)

    def nu(self, k: int) -> Affine:
        """Chassis velocity nu^k, k = 0..K (nu^0 is a constant) [m/s, m/s, rad/s]."""
        self._check(k, 0)
        if k == 0:
            return Affine.constant(self.nu0, self.n)
        return Affine(self._select(3 * (k - 1)), np.zeros(3))

    def u(self, k: int) -> Affine:
        """Increment u^k = nu^k - nu^(k-1), k = 1..K (eq. 9)."""
        self._check(k, 1)
        return self.nu(k) - self.nu(k - 1)

    def error(self, k: int) -> Affine:
        """Tracking error e^k = xi^k - xi_r^k of eq. (19), k = 1..K [m, m, rad]."""
        self._check(k, 1)
        return Affine(self._select(3 * self.K + 3 * (k - 1)), np.zeros(3))

    def pose(self, k: int) -> Affine:
        """Predicted world pose xi^k, k = 0..K (see :meth:`poses`) [m, m, rad]."""
        self._check(k, 0)
        if k == 0:
            return Affine.constant(self.pose0, self.n)
        return self.poses()[slice(3 * (k - 1), 3 * k)]

    def wheel(self, n: int, k: int) -> Affine:
        """Wheel velocity z_n^k = H_n nu^k in the chassis frame [m/s]."""
        dx, dy = self.positions[n]
        H = np.array([[1.0, 0.0, -dy], [0.0, 1.0, dx]])
        return self.nu(k).__rmatmul__(H)

    def _check(self, k: int, lo: int) -> None:
        if not lo <= k <= self.K:
            raise IndexError(f"step {k} outside {lo}..{self.K}")


class _GuardedHorizon(Horizon):
    """:meth:`Horizon.guarded`'s copy: each array is given (a read-only copy recorded in the
    call's :class:`~swmr_cli.errors.Inputs`) on its first read, and the same copy on every
    later one; the handles' cached matrices are the source's, shared read-only. Assigning
    an array attribute rebinds it on this copy only."""

    def __init__(self, source: Horizon, inputs: Inputs):  # not the dataclass's: no copies yet
        self.K = source.K
        self.tau = float(source.tau)
        self.plant = source.plant
        self._inputs = inputs
        self._source = source
        self._given: dict[str, Array | None] = {}

    def _get(self, name: str) -> Array | None:
        given = self._given
        if name not in given:
            ours = getattr(self._source, name)
            assert self._inputs is not None
            given[name] = None if ours is None else self._inputs.give("h." + name, ours)
        return given[name]

    def _required(self, name: str) -> Array:
        out = self._get(name)
        assert out is not None
        return out

    @property
    def positions(self) -> Array:
        return self._required("positions")

    @positions.setter
    def positions(self, value: Array) -> None:
        self._given["positions"] = value

    @property
    def nu0(self) -> Array:
        return self._required("nu0")

    @nu0.setter
    def nu0(self, value: Array) -> None:
        self._given["nu0"] = value

    @property
    def pose0(self) -> Array:
        return self._required("pose0")

    @pose0.setter
    def pose0(self, value: Array) -> None:
        self._given["pose0"] = value

    @property
    def reference(self) -> Array:
        return self._required("reference")

    @reference.setter
    def reference(self, value: Array) -> None:
        self._given["reference"] = value

    @property
    def turn_rates(self) -> Array | None:
        return self._get("turn_rates")

    @turn_rates.setter
    def turn_rates(self, value: Array | None) -> None:
        self._given["turn_rates"] = value


def _read_only(M: sp.csr_array) -> tuple[sp.csr_array, tuple[Array, ...]]:
    """A matrix shared by every caller: its arrays made read-only, with pristine copies for
    the check after a plugin's call (:class:`swmr_cli.errors.Inputs`)."""
    parts = (M.data, M.indices, M.indptr)
    for part in parts:
        part.flags.writeable = False
    return M, tuple(part.copy() for part in parts)


@lru_cache(maxsize=64)
def _selector(K: int, start: int, size: int) -> tuple[sp.csr_array, tuple[Array, ...]]:
    rows = np.arange(size)
    return _read_only(sp.csr_array((np.ones(size), (rows, start + rows)), shape=(size, 6 * K)))


@lru_cache(maxsize=16)
def _difference(K: int) -> tuple[sp.csr_array, tuple[Array, ...]]:
    """Rows u^k = nu^k - nu^(k-1) over the nu block (nu^0 enters through the constant)."""
    n = 3 * K
    main = sp.eye_array(n, 6 * K, format="csr")
    sub = sp.eye_array(n, 6 * K, k=-3, format="csr")
    return _read_only(sp.csr_array(main - sub))
