"""``swmr plot``: a figure of a plan (path, steering, wheel speeds, tracking) or of a bench."""

from __future__ import annotations

import json
import math
import re
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeGuard, cast

import numpy as np

from .audit import (
    PlanData,
    Report,
    audit,
    check_layout,
    derive_angles,
    euler_poses,
    load_plan,
    wrap,
)
from .config import parse_config
from .errors import ConfigError, OutputError, PlanError, SwmrError
from .model import Model, build_model
from .planio import replacing
from .terms import Array

if TYPE_CHECKING:  # matplotlib is optional (the ``plot`` extra) and imported on first use
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: How to get matplotlib.
INSTALL = 'pip install "swmr[plot]"'
#: Figure formats, by file extension.
FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}
#: Plan figure: size [in] and resolution [dots per inch] (1500 x 900 pixels as PNG).
PLAN_SIZE = (15.0, 9.0)
#: Bench figure: size [in] (1200 x 500 pixels as PNG).
BENCH_SIZE = (12.0, 5.0)
DPI = 100
#: Footprints drawn along the path (at most).
FOOTPRINTS = 8


def _pyplot() -> Any:
    """matplotlib.pyplot on the file-only Agg backend, or a one-line install hint."""
    try:
        import matplotlib
    except ImportError:
        raise SwmrError(
            f"matplotlib is not installed; install the plot extra: {INSTALL}", field="swmr plot"
        ) from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# --------------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------------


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


def read_bench(path: Path) -> dict[str, Any] | None:
    """The document of a ``swmr bench`` JSON file, or None for any other file.

    Raises:
        PlanError: a bench file whose ``results`` are not a list of method results.
    """
    if path.suffix.lower() != ".json":
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8-sig"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None  # load_plan reports the problem with its own message
    if not isinstance(doc, dict) or "swmr_bench" not in doc:
        return None
    src = str(path)
    results = doc.get("results")
    if not isinstance(results, list) or not results:
        raise PlanError("results must be a non-empty list", source=src, field="results")
    for i, res in enumerate(results):
        if not isinstance(res, dict) or not isinstance(res.get("method"), str):
            raise PlanError("each result needs a method name", source=src, field=f"results[{i}]")
        for key in ("median_ms", "p90_ms", "max_ms"):
            if not _is_number(res.get(key)):
                raise PlanError(
                    f"{key} must be a number [ms]", source=src, field=f"results[{i}].{key}"
                )
        steps = res.get("step_ms")
        if steps is not None and (
            not isinstance(steps, list) or not steps or not all(_is_number(v) for v in steps)
        ):
            raise PlanError(
                "step_ms must be a non-empty list of numbers [ms]",
                source=src,
                field=f"results[{i}].step_ms",
            )
    return doc


def _is_number(v: object) -> TypeGuard[float]:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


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
        a = c.get(f"{name}_angle")
        angles[:, n] = derived[:, n] if a is None else a
        s = c.get(f"{name}_speed")
        ca, sa = np.cos(angles[:, n]), np.sin(angles[:, n])
        speeds[:, n] = ca * zx[:, n] + sa * zy[:, n] if s is None else s
        if n_rows > 1:  # from the angles, as swmr check does (a 2*pi wrap is no steering)
            rates[1:, n] = wrap(np.diff(angles[:, n]), 2 * math.pi) / np.diff(t)
    if all(p in c for p in ("x", "y", "psi")):
        poses = np.column_stack([c["x"], c["y"], c["psi"]])
    else:
        poses = euler_poses(np.column_stack([vx, vy, om]), np.diff(t))
    ref = None
    if all(p in c for p in ("ref_x", "ref_y", "ref_psi")):
        ref = np.column_stack([c["ref_x"], c["ref_y"], c["ref_psi"]])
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


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------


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


def _label(res: dict[str, Any]) -> str:
    it = res.get("iterations")
    return res["method"] if it is None else f"{res['method']} ({it} it.)"


def bench_figure(doc: dict[str, Any], title: str) -> Figure:
    """The bench figure: time per step per method as box plots (quartiles and whiskers from
    ``step_ms``; median, p90 and max where a result has no per-step times) and metric (21)
    against iterations. Two axes."""
    plt = _pyplot()
    from matplotlib.cbook import boxplot_stats

    results: list[dict[str, Any]] = doc["results"]
    made = plt.subplots(1, 2, figsize=BENCH_SIZE, dpi=DPI)
    fig, (ax_t, ax_m) = cast("Figure", made[0]), made[1]
    stats = []
    partial = False
    for res in results:
        steps = res.get("step_ms")
        if steps:
            st = boxplot_stats(np.asarray(steps, dtype=float), whis=(0, 100))[0]
            st["fliers"] = np.array([])
        else:
            partial = True
            med, p90, top = (float(res[k]) for k in ("median_ms", "p90_ms", "max_ms"))
            st = {"med": med, "q1": med, "q3": p90, "whislo": med, "whishi": top, "fliers": []}
        st["label"] = _label(res)
        stats.append(st)
    ax_t.bxp(stats, showfliers=False)
    ax_t.set_yscale("log")
    ax_t.set_ylabel("planner time per step [ms]")
    how = "box: quartiles, whiskers: min-max"
    if partial:
        how += "; median-p90 box, max whisker where no step_ms"
    ax_t.set_title(f"time per step ({how})", fontsize="small")
    ax_t.tick_params(axis="x", labelrotation=30)
    ax_t.grid(True, axis="y", alpha=0.3)

    series: dict[str, list[tuple[float, float]]] = {}
    flat: list[tuple[str, float]] = []
    for res in results:
        metric = res.get("metric")
        if not _is_number(metric):
            continue
        it = res.get("iterations")
        if _is_number(it):  # elmpc (1 SQP step) and elmpc2 (2) are one method's series
            family = re.sub(r"\d+$", "", res["method"]) or res["method"]
            series.setdefault(family, []).append((float(it), float(metric)))
        else:
            flat.append((res["method"], float(metric)))
    for method, pts in series.items():
        pts.sort()
        ax_m.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=method)
    for i, (method, metric) in enumerate(flat):
        ax_m.axhline(metric, ls="--", lw=1, color=f"C{(len(series) + i) % 10}", label=method)
    if series:
        ticks = sorted({p[0] for pts in series.values() for p in pts})
        ax_m.set_xticks(ticks)
    ax_m.set_xlabel("iterations")
    ax_m.set_ylabel("metric (21)")
    ax_m.set_title(
        "metric (21) against iterations (dashed: methods without iterations)", fontsize="small"
    )
    if series or flat:
        ax_m.legend(loc="best", fontsize="small")
    ax_m.grid(True, alpha=0.3)
    fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    return fig


def _save(fig: Figure, output: Path, replace_read_only: bool = False) -> None:
    """Write the figure atomically (planio's temporary file beside it, then its place)."""
    plt = _pyplot()
    fmt = FORMATS[output.suffix.lower()]
    try:
        with replacing(output, replace_read_only) as fh:
            fig.savefig(fh, format=fmt, dpi=DPI)
    finally:
        plt.close(fig)


def plot(path: Path, output: Path, layout: Model | None, replace_read_only: bool = False) -> str:
    """Draw a plan or bench file into ``output`` (.png, .svg or .pdf).

    Args:
        path: A plan (CSV, JSON or a Choreo ``.traj``) or a ``swmr bench`` JSON file.
        output: The figure file to write.
        layout: The plan's layout; required for CSV and .traj plans, else taken from a JSON
            plan's header (when given for a JSON plan, it must match the header's wheels).

    Returns:
        What was drawn, for the command's one-line report.

    Raises:
        SwmrError: matplotlib missing, unusable input, wrong extension or folder.
    """
    if output.suffix.lower() not in FORMATS:
        raise ConfigError(
            "unknown figure extension; use .png, .svg or .pdf", source=str(output), field="-o"
        )
    if not output.parent.exists():
        raise ConfigError(
            "folder does not exist; create it or choose another -o",
            source=str(output.parent),
            field="-o",
        )
    if output.is_dir():
        raise OutputError("is a folder; give a file name", source=str(output))
    _pyplot()
    bench = read_bench(path)
    if bench is not None:
        n = len(bench["results"])
        _save(bench_figure(bench, f"swmr bench: {path.name}"), output, replace_read_only)
        return f"{n} results, 2 panels"
    if path.suffix.lower() == ".traj":  # a Choreo trajectory, sampled as swmr check reads it
        if layout is None:
            raise ConfigError(
                "a .traj carries no steering limits; pass --layout LAYOUT.toml",
                source=str(path),
                field="--layout",
            )
        from .interop.choreo import load_traj_plan

        plan = load_traj_plan(path, layout)
    else:
        plan = load_plan(path)
    if layout is None:
        if not plan.header:
            raise ConfigError(
                "a CSV plan carries no wheel positions or limits; pass --layout LAYOUT.toml",
                source=str(path),
                field="--layout",
            )
        model = model_from_header(plan.header, str(path))
    else:
        model = layout
        check_layout(model, plan)
    report = audit(model, plan)
    _save(
        plan_figure(model, plan, report, f"{model.name}: {path.name}"), output, replace_read_only
    )
    return f"{plan.n_rows} rows, 6 panels, {len(report.flagged_k())} flagged steps"
