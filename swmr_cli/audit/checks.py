"""`swmr check`: audit a finished plan against its layout, sharing no formula with the planner."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..errors import PlanError, PluginError
from ..planformat import POSE, REQUIRED, WHEEL_PARTS, WHEEL_SUFFIXES, wheel_column
from ..terms import Array, Trajectory
from .formulas import derive_angles, euler_poses, exact_poses, step_misses, wrap
from .layout_match import _split_name
from .module_force import force_cap, module_forces, row_wrenches
from .planfile import PlanData
from .report import CheckResult, Report, _summarise

if TYPE_CHECKING:  # the audit needs only the model's attributes, not the planner's code
    from ..model.build import Model

#: Alignment tolerance: absolute part [m/s] and relative part (times |z_n|).
ALIGN_ATOL = 1e-9


ALIGN_RTOL = 1e-9


#: Rate-column tolerance, relative to the steering-rate limit (times steer_rate [rad/s]).
RATE_RTOL = 1e-9


#: Pose tolerance per Euler step [m] for x, y and [rad] for psi.
POSE_ATOL = 1e-9


def audit(model: Model, plan: PlanData, tolerance: float = 0.0) -> Report:
    """Check a plan against its layout, from the plan's own columns.

    Checks (per wheel where they are per wheel):

    - ``alignment`` (a wheel with an angle and/or a speed column): the wheel's heading and
      signed speed reproduce z_n = (vx - omega*dy, vy + omega*dx) within
      ``ALIGN_ATOL + ALIGN_RTOL*|z_n|`` [m/s]. With only an angle column the velocity's
      component across the heading is checked; with only a speed column, ``|speed| = |z_n|``.
    - ``rate_column`` (a wheel with a rate column): rows 1.. equal
      (angle_k - angle_(k-1)) / (t_k - t_(k-1)) within ``RATE_RTOL*steer_rate`` [rad/s]; the
      angle is the angle column, else derived (:func:`derive_angles`); row 0 is not checked.
    - ``steering_rate``: |angle_k - angle_(k-1)| / (t_k - t_(k-1)) <= steer_rate*(1 + tolerance)
      for rows 1.. [rad/s], from the angle column, else from derived angles.
    - every constraint term of the layout, through its ``evaluate`` on all rows, row 0
      included: used <= limit*(1 + tolerance) (for limit 0, used <= tolerance). The terms see
      nu from the columns, u_k = nu_k - nu_(k-1) with u_0 = 0 (the velocity before the plan is
      unknown), the pose columns (else poses integrated from 0 by :func:`exact_poses` when
      the JSON header records plant exact, by :func:`euler_poses` otherwise) and
      tau = the mean step of the plan's t.
    - ``pose`` (x, y and psi columns): every pose follows from the previous row within
      ``POSE_ATOL`` [m, rad] (psi compared modulo 2*pi) by the integrator that reproduces the
      poses better, forward Euler or the SE(2) exponential (``Report.integrator`` and a note
      say which); a violation is reported at the ``k`` of the pose that does not follow.

    Args:
        model: The layout's model (``wheel_names``, ``positions``, ``steer_rate``, ``tau``,
            ``constraints`` are used).
        plan: The plan, from :func:`load_plan`.
        tolerance: Relative slack on limit checks (steering rate and constraint terms), >= 0.

    Returns:
        The report; ``report.ok`` is True when no check has a violation.

    Raises:
        ValueError: a negative or non-finite tolerance.
        PlanError: ``plan`` lacks a required column or its columns differ in length.
        PluginError: a constraint term's evaluation has the wrong shape.
    """
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"tolerance must be a finite number >= 0, got {tolerance!r}")
    k, dt, nu = _motion(model, plan)
    notes: list[str] = list(plan.notes)
    wheels = _wheel_checks(model, plan.columns, k, dt, nu, tolerance, notes)
    poses, has_pose = _poses(plan, nu, dt, notes)
    terms = _term_checks(model, plan, k, dt, nu, poses, tolerance, notes)
    pose: list[CheckResult] = []
    integrator: str | None = None
    if has_pose and plan.pose_check:
        integrator, miss = _recognise(poses, nu, dt, notes, plan.header.get("plant"))
        pose.append(_summarise("pose", None, k[1:], miss, POSE_ATOL, POSE_ATOL, "m|rad"))
    return Report(
        plan=plan.path,
        tolerance=float(tolerance),
        checks=[*wheels, *terms, *pose],
        notes=tuple(notes),
        integrator=integrator,
    )


def _motion(model: Model, plan: PlanData) -> tuple[Array, Array, Array]:
    """(k, the steps of t [s], nu per row) of a plan whose required columns are checked.

    A plan on the layout's grid with large absolute times (e.g. epoch seconds) differs from
    tau only by the rounding of its t column: its steps are tau, not the rounding noise.
    """
    cols = plan.columns
    missing = [c for c in REQUIRED if c not in cols]
    if missing:
        raise PlanError(f"missing required column(s) {', '.join(missing)}", source=plan.path)
    T = int(cols["k"].size)
    bad_len = [name for name, v in cols.items() if v.shape != (T,)]
    if bad_len:
        raise PlanError(f"column(s) {', '.join(bad_len)} differ in length from k", source=plan.path)
    t = cols["t"]
    dt = np.diff(t)
    grid = 8 * np.finfo(float).eps * float(np.max(np.abs(t), initial=0.0)) + 1e-12
    if dt.size and np.all(np.abs(dt - model.tau) <= grid):
        dt = np.full(dt.size, float(model.tau))
    return cols["k"], dt, np.column_stack([cols["vx"], cols["vy"], cols["omega"]])


def _wheel_checks(
    model: Model,
    cols: dict[str, Array],
    k: Array,
    dt: Array,
    nu: Array,
    tolerance: float,
    notes: list[str],
) -> list[CheckResult]:
    """Per wheel: alignment of its columns with z_n = H_n nu, its rate column, and its
    steering rate against the limit (from the angle column, else from derived angles)."""
    d = np.asarray(model.positions, dtype=float)
    names = list(model.wheel_names)
    zx = nu[:, 0:1] - nu[:, 2:3] * d[None, :, 1]
    zy = nu[:, 1:2] + nu[:, 2:3] * d[None, :, 0]
    znorm = np.hypot(zx, zy)
    derived = derive_angles(zx, zy)
    limit_rate = float(model.steer_rate)
    align: list[CheckResult] = []
    rate_col: list[CheckResult] = []
    steer: list[CheckResult] = []
    for n, name in enumerate(names):
        a_col, s_col, r_col = (cols.get(wheel_column(name, part)) for part in WHEEL_PARTS)
        angle = derived[:, n] if a_col is None else a_col
        if a_col is None:
            notes.append(f"{name}: no {name}_angle column; steering checked on derived angles")
        if a_col is not None or s_col is not None:
            if a_col is not None and s_col is not None:
                miss = np.hypot(s_col * np.cos(a_col) - zx[:, n], s_col * np.sin(a_col) - zy[:, n])
            elif a_col is not None:
                miss = np.abs(np.cos(a_col) * zy[:, n] - np.sin(a_col) * zx[:, n])
            else:
                assert s_col is not None
                miss = np.abs(np.abs(s_col) - znorm[:, n])
            lim = ALIGN_ATOL + ALIGN_RTOL * znorm[:, n]
            derived_col = a_col is None or s_col is None
            align.append(_summarise("alignment", name, k, miss, lim, lim, "m/s", derived_col))
        rate = np.diff(angle) / dt
        if r_col is not None:
            miss = np.abs(r_col[1:] - rate)
            lim_r = RATE_RTOL * limit_rate
            rate_col.append(
                _summarise("rate_column", name, k[1:], miss, lim_r, lim_r, "rad/s", a_col is None)
            )
        # a 2*pi wrap of an angle column (another tool's convention) is no steering
        used = np.abs(wrap(np.diff(angle), 2 * math.pi)) / dt
        bound = limit_rate * (1.0 + tolerance)
        steer.append(
            _summarise(
                "steering_rate", name, k[1:], used, limit_rate, bound, "rad/s", a_col is None
            )
        )
    wheel_cols = {c[: -len(s)] for c in cols for s in WHEEL_SUFFIXES if c.endswith(s)}
    for stranger in sorted(wheel_cols - set(names)):
        notes.append(f"columns {stranger}_* name no wheel of the layout; ignored")
    return [*align, *rate_col, *steer]


def _poses(plan: PlanData, nu: Array, dt: Array, notes: list[str]) -> tuple[Array, bool]:
    """The plan's poses (its columns, else integrated from 0 with the plant its header records,
    else by Euler), and whether they are columns."""
    cols = plan.columns
    if all(c in cols for c in POSE):
        return np.column_stack([cols[c] for c in POSE]), True
    if any(c in cols for c in POSE):
        notes.append("only some of x, y, psi are columns; pose not checked")
    plant = plan.header.get("plant")
    return (exact_poses(nu, dt) if plant == "exact" else euler_poses(nu, dt)), False


def _term_checks(
    model: Model,
    plan: PlanData,
    k: Array,
    dt: Array,
    nu: Array,
    poses: Array,
    tolerance: float,
    notes: list[str],
) -> list[CheckResult]:
    """Every constraint term of the layout through its own ``evaluate`` on every row: used <=
    limit * (1 + tolerance) (a bound of 0: used <= tolerance). The terms see tau = the mean
    step of t, and u_0 = 0 (the velocity before the plan is unknown)."""
    tau = float(np.mean(dt)) if dt.size else float(model.tau)
    if dt.size and float(np.ptp(dt)) > 1e-6 * tau:
        notes.append(f"steps of t vary ({dt.min():.6g} to {dt.max():.6g} s); terms see mean tau")
    if dt.size and abs(tau - model.tau) > 1e-6 * model.tau:
        notes.append(f"plan step {tau:.6g} s differs from the layout's tau {model.tau:.6g} s")
    u = np.vstack([np.zeros((1, 3)), np.diff(nu, axis=0)])
    d = np.asarray(model.positions, dtype=float)
    traj = Trajectory(nu=nu, u=u, poses=poses, positions=d, tau=tau)
    names = list(model.wheel_names)
    T = int(k.size)
    terms: list[CheckResult] = []
    for index in range(len(model.constraints)):
        if index < len(model.constraint_types) and model.constraint_types[index] == "module_force":
            terms += _force_checks(model, index, (k, nu, u, tau), tolerance, plan, notes)
            continue
        for ev in model.evaluate(index, traj):
            used = np.asarray(ev.used, dtype=float)
            if used.shape != (T,):
                raise PluginError(
                    f"{ev.name}: evaluate returned shape {used.shape} for {T} rows; "
                    "fix the constraint term",
                    source=plan.path,
                )
            limit = float(ev.limit)
            bound = tolerance if limit == 0 else limit + tolerance * abs(limit)
            check, wheel = _split_name(ev.name, names)
            terms.append(_summarise(check, wheel, k, used, limit, bound, ev.unit))
    return terms


def _force_checks(
    model: Model,
    index: int,
    rows: tuple[Array, Array, Array, float],
    tolerance: float,
    plan: PlanData,
    notes: list[str],
) -> list[CheckResult]:
    """``module_force`` by the audit's own test: per row the smallest max module force over
    all splits of the row's wrench, per wheel that split's force, against F_max. Another
    tool's samples (``plan.samples``, a Choreo file) are tested at the samples with their own
    accelerations instead (``k`` is then the sample's index)."""
    k, nu, u, tau = rows
    term = model.constraints[index]
    o = term.options
    mass, moi = float(o.mass), float(o.moi)  # type: ignore[attr-defined]
    d = np.asarray(model.positions, dtype=float)
    cap = force_cap(o, getattr(term, "wheel_radius", None), d.shape[0])
    own = plan.samples
    if own is None:
        k_at, wrench = k, row_wrenches(nu, u, tau, mass, moi)
    else:
        k_at = own["k"]
        wrench = np.column_stack([mass * own["ax"], mass * own["ay"], moi * own["alpha"]])
        notes.append(
            f"module_force tested at the file's {k_at.size} samples with its own ax, ay, alpha "
            "(rotated into the chassis frame; k is the sample's index), where its tool holds "
            "the forces"
        )
        if "fx" in own:
            notes.append(_ready_proof(d, own, wrench, cap))
    sizes = module_forces(d, wrench)
    bound = cap + tolerance * cap
    return [
        _summarise("module_force", name, k_at, sizes[:, n], cap, bound, "N")
        for n, name in enumerate(model.wheel_names)
    ]


def _ready_proof(d: Array, own: dict[str, Array], wrench: Array, cap: float) -> str:
    """What the file's own forces prove: how well they make its wrenches, and their worst
    module force against the cap."""
    fx, fy = own["fx"], own["fy"]
    miss_f = np.hypot(fx.sum(axis=1) - wrench[:, 0], fy.sum(axis=1) - wrench[:, 1])
    miss_t = np.abs(np.sum(d[:, 0] * fy - d[:, 1] * fx, axis=1) - wrench[:, 2])
    top = float(np.max(np.hypot(fx, fy)))
    balanced = float(miss_f.max()) <= 1e-3 * cap and float(miss_t.max()) <= 1e-3 * cap
    verdict = "a ready proof where within the cap" if balanced else "they do not balance"
    return (
        f"the file's own forces make its accelerations to {float(miss_f.max()):.3g} N and "
        f"{float(miss_t.max()):.3g} N m ({verdict}): worst module force {top:.6g} N, "
        f"{100.0 * top / cap:.4g} % of {cap:.6g} N"
    )


def _recognise(
    poses: Array, nu: Array, dt: Array, notes: list[str], recorded: object
) -> tuple[str, Array]:
    """Which integrator the poses follow (the one that reproduces them better), and the
    per-row misses of the pose check under it; says so in ``notes``."""
    by = {name: step_misses(poses, nu, dt, name) for name in ("exact", "euler")}
    worst = {name: float(np.max(m, initial=0.0)) for name, m in by.items()}
    if max(worst.values()) <= POSE_ATOL:  # e.g. no row turns: the two agree
        chosen, said = "either", "poses follow forward Euler and the SE(2) exponential alike"
        miss = np.maximum(by["euler"], by["exact"])
    else:
        name = "exact" if worst["exact"] <= worst["euler"] else "euler"
        other = "euler" if name == "exact" else "exact"
        what = (
            "the SE(2) exponential (plant exact)"
            if name == "exact"
            else ("forward Euler (plant euler, eq. 19)")
        )
        chosen, miss = name, by[name]
        said = (
            f"poses follow {what}: worst step miss {worst[name]:.3g} against "
            f"{worst[other]:.3g} with {other}"
        )
    notes.append(said)
    if recorded in ("exact", "euler") and chosen not in (recorded, "either"):
        notes.append(f"the header records plant {recorded}, but the poses follow {chosen}")
    return chosen, miss
