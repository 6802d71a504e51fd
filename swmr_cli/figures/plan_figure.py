"""The plan figure, in the manner of the paper's Fig. 3 and 5: path, steering, wheel speeds,
errors."""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..audit.formulas import derive_angles, euler_poses, wrap
from ..audit.planfile import PlanData
from ..audit.report import Report
from ..errors import PlanError, SwmrError
from ..model.build import Model, build_model
from ..model.config import parse_config
from ..planformat import POSE, REFERENCE, wheel_column
from ..terms import Array
from .canvas import DPI, FOOTPRINTS, PLAN_SIZE, _pyplot

if TYPE_CHECKING:  # matplotlib is optional (the ``plot`` extra) and imported on first use
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def model_from_header(header: dict[str, object], src: str) -> Model:
    """The layout a JSON plan's header records (robot, limits, planner, cost, constraints).

    Raises:
        PlanError: the header does not hold a layout (``--layout`` is needed then).
    """
    if not isinstance(header.get("robot"), dict) or not isinstance(header.get("limits"), dict):
        raise PlanError(
            "the header holds no layout (robot, limits); pass --layout LAYOUT.toml",
            source=src,
            field="header",
        )
    planner = header.get("planner")
    doc: dict[str, Any] = {"robot": header["robot"], "limits": header["limits"]}
    if isinstance(planner, dict):
        doc["planner"] = {k: v for k, v in planner.items() if v is not None}
    for key in ("cost", "constraints"):
        if header.get(key) is not None:
            doc[key] = header[key]
    try:
        return build_model(parse_config(doc, src), src)
    except SwmrError as e:
        raise PlanError(
            f"the header's layout is unusable ({e.message}); pass --layout LAYOUT.toml",
            source=src,
            field=f"header.{e.field}" if e.field else "header",
        ) from None


@dataclass(frozen=True)
class PlanSeries:
    """What the plan figure draws, one row per step of the plan.

    Attributes:
        k: Step numbers.
        t: Times [s].
        poses: (x, y, psi) [m, m, rad] from the pose columns, else integrated from 0.
        reference: (ref_x, ref_y, ref_psi), or None without those columns.
        angles: Steering angle per wheel [rad], shape (T, N) (derived when not a column).
        speeds: Signed speed per wheel along its heading [m/s].
        rates: Steering rate per wheel from the angles [rad/s] (row 0: 0), as the audit
            computes it (the plan's rate column is not used).
    """

    k: Array
    t: Array
    poses: Array
    reference: Array | None
    angles: Array
    speeds: Array
    rates: Array


def plan_series(model: Model, plan: PlanData) -> PlanSeries:
    """The plan's columns, with what a plan from another tool lacks derived as ``swmr check``
    derives it."""
    c = plan.columns
    vx, vy, om = c["vx"], c["vy"], c["omega"]
    d = np.asarray(model.positions, dtype=float)
    zx = vx[:, None] - om[:, None] * d[None, :, 1]
    zy = vy[:, None] + om[:, None] * d[None, :, 0]
    derived = derive_angles(zx, zy)
    t = c["t"]
    n_rows = t.size
    angles = np.empty((n_rows, len(model.wheel_names)))
    speeds = np.empty_like(angles)
    rates = np.zeros_like(angles)
    for n, name in enumerate(model.wheel_names):
        a = c.get(wheel_column(name, "angle"))
        angles[:, n] = derived[:, n] if a is None else a
        s = c.get(wheel_column(name, "speed"))
        ca, sa = np.cos(angles[:, n]), np.sin(angles[:, n])
        speeds[:, n] = ca * zx[:, n] + sa * zy[:, n] if s is None else s
        if n_rows > 1:  # from the angles, as swmr check does (a 2*pi wrap is no steering)
            rates[1:, n] = wrap(np.diff(angles[:, n]), 2 * math.pi) / np.diff(t)
    if all(p in c for p in POSE):
        poses = np.column_stack([c[p] for p in POSE])
    else:
        poses = euler_poses(np.column_stack([vx, vy, om]), np.diff(t))
    ref = None
    if all(p in c for p in REFERENCE):
        ref = np.column_stack([c[p] for p in REFERENCE])
    return PlanSeries(c["k"], t, poses, ref, angles, speeds, rates)


def _hull(points: Array) -> Array:
    """Convex hull of 2-D points, counter-clockwise (monotone chain); the footprint."""
    pts = sorted({(float(x), float(y)) for x, y in points})
    if len(pts) < 3:
        return np.array(pts)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def _flag_times(ax: Axes, times: Array) -> None:
    """Mark the steps ``swmr check`` flags on a time axis."""
    if times.size:
        ax.vlines(times, 0, 1, transform=ax.get_xaxis_transform(), colors="red", lw=0.8, alpha=0.5)


def plan_figure(model: Model, plan: PlanData, report: Report, title: str) -> Figure:
    """The plan figure: path against the reference with footprints and wheel headings, steering
    angle, steering rate against +-omega_max, wheel speed against its limit, position and
    heading error; steps the audit flags in red. Six axes."""
    plt = _pyplot()
    s = plan_series(model, plan)
    names = list(model.wheel_names)
    row_of = {int(k): i for i, k in enumerate(s.k)}
    flagged = np.array([row_of[k] for k in report.flagged_k() if k in row_of], dtype=int)
    made = plt.subplots(2, 3, figsize=PLAN_SIZE, dpi=DPI)
    fig, axes = cast("Figure", made[0]), made[1]
    ax_path, ax_angle, ax_rate = axes[0]
    ax_speed, ax_pos, ax_head = axes[1]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]

    # path, footprint, wheel headings
    d = np.asarray(model.positions, dtype=float)
    hull = _hull(d)
    size = float(np.max(np.ptp(d, axis=0))) if d.shape[0] > 1 else 0.3
    if s.reference is not None:
        ax_path.plot(s.reference[:, 0], s.reference[:, 1], "--", color="0.4", label="reference")
    ax_path.plot(s.poses[:, 0], s.poses[:, 1], color=colors[0], lw=2, zorder=3, label="path")
    stride = max(1, (s.t.size - 1) // FOOTPRINTS)
    for i in range(0, s.t.size, stride):
        x, y, psi = s.poses[i]
        rot = np.array([[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]])
        world = d @ rot.T + (x, y)
        if hull.shape[0] >= 3:
            ring = np.vstack([hull, hull[:1]]) @ rot.T + (x, y)
            ax_path.fill(ring[:, 0], ring[:, 1], facecolor="0.5", alpha=0.08)
            ax_path.plot(ring[:, 0], ring[:, 1], color="0.55", lw=0.7)
            nose = np.array([x, y]) + 0.5 * size * np.array([math.cos(psi), math.sin(psi)])
            ax_path.plot([x, nose[0]], [y, nose[1]], color="0.55", lw=0.7)
        for n in range(d.shape[0]):
            a = psi + s.angles[i, n]
            half = 0.07 * size * np.array([math.cos(a), math.sin(a)])
            seg = np.array([world[n] - half, world[n] + half])
            ax_path.plot(seg[:, 0], seg[:, 1], color=colors[1], lw=1.5)
    if flagged.size:
        ax_path.plot(
            s.poses[flagged, 0], s.poses[flagged, 1], "x", color="red", label="flagged by check"
        )
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_xlabel("x [m]")
    ax_path.set_ylabel("y [m]")
    ax_path.set_title("path (footprint, heading line and wheel headings)")
    ax_path.legend(loc="best", fontsize="small")

    flag_t = s.t[flagged]
    legend = len(names) <= 8
    for n, name in enumerate(names):
        ax_angle.plot(s.t, s.angles[:, n], label=name)
        ax_rate.plot(s.t[1:], s.rates[1:, n], label=name)
        ax_speed.plot(s.t, s.speeds[:, n], label=name)
    omega = float(model.steer_rate)
    for sign in (1, -1):
        ax_rate.axhline(sign * omega, color="black", ls="--", lw=1)
    speed_limits = {c.limit for c in report.checks if c.check == "wheel_speed" and c.limit}
    for lim in speed_limits:
        for sign in (1, -1):
            ax_speed.axhline(sign * lim, color="black", ls="--", lw=1)
    for c in report.checks:  # the offending values themselves
        if not c.violating_k or c.wheel not in names:
            continue
        n = names.index(c.wheel)
        rows = np.array([row_of[k] for k in c.violating_k if k in row_of], dtype=int)
        target = {"steering_rate": (ax_rate, s.rates), "wheel_speed": (ax_speed, s.speeds)}
        if c.check in target:
            ax, values = target[c.check]
            ax.plot(s.t[rows], values[rows, n], "o", color="red", ms=3)
    ax_angle.set_title("steering angle")
    ax_angle.set_ylabel("angle [rad]")
    ax_rate.set_title(f"steering rate (limit ±{omega:.4g} rad/s)")
    ax_rate.set_ylabel("rate [rad/s]")
    limit_text = ", ".join(f"±{v:.4g}" for v in sorted(speed_limits)) or "no wheel_speed limit"
    ax_speed.set_title(f"wheel speed ({limit_text} m/s)")
    ax_speed.set_ylabel("signed speed [m/s]")

    if s.reference is not None:
        e = s.poses - s.reference
        ax_pos.plot(s.t, np.hypot(e[:, 0], e[:, 1]), color=colors[0])
        ax_head.plot(s.t, np.mod(e[:, 2] + math.pi, 2 * math.pi) - math.pi, color=colors[0])
    else:
        for ax in (ax_pos, ax_head):
            ax.text(
                0.5,
                0.5,
                "no reference in this plan (ref_x, ref_y, ref_psi)",
                ha="center",
                transform=ax.transAxes,
            )
    ax_pos.set_title("position error")
    ax_pos.set_ylabel("||(x, y) - reference|| [m]")
    ax_head.set_title("heading error")
    ax_head.set_ylabel("psi - reference, wrapped [rad]")
    for ax in (ax_angle, ax_rate, ax_speed, ax_pos, ax_head):
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        _flag_times(ax, flag_t)
    if legend:
        ax_angle.legend(loc="best", fontsize="small", ncol=2)
    verdict = textwrap.fill(f"swmr check: {report.summary()}", 160)
    fig.suptitle(f"{title}\n{verdict}", fontsize="medium")
    fig.tight_layout()
    return fig
