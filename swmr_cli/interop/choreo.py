"""Choreo files: ``.traj`` (schema v3) as reference, plan to audit and output; robot configs."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..audit import STOP_SPEED, PlanData, derive_angles
from ..bounds import MAX_STEPS
from ..errors import ConfigError, PlanError, ReferenceFileError, SwmrError
from ..terms import Array

if TYPE_CHECKING:  # only the model's attributes are read; no planner code is imported
    from ..model import Model

#: The ``.traj`` schema version this module reads and writes.
SCHEMA_VERSION = 3
#: Choreo rounds every number it writes to this [s, m, rad, ...].
ROUNDING = 1e-5
#: ChoreoLib's ``sample_at`` returns the later of two samples closer than this [s].
CLOSE = 1e-6
#: A time this close to a sample's time is that sample's time [s].
SNAP = 1e-9
#: Numeric fields of a swerve sample, in the column order of :attr:`ChoreoTrajectory.samples`.
FIELDS: tuple[str, ...] = ("t", "x", "y", "heading", "vx", "vy", "omega", "ax", "ay", "alpha")
#: Standard gravity [m/s^2].
G = 9.80665
#: Choreo's default robot (150 lb, 2 in wheels, 6000 RPM, ...), for numbers a layout lacks.
CHOREO_DEFAULTS: dict[str, float] = {
    "mass": 68.0388555,
    "inertia": 6.0,
    "gearing": 6.5,
    "radius": 0.0508,
    "vmax": 628.3185307179587,
    "tmax": 1.2,
    "cof": 1.5,
}


@dataclass(frozen=True)
class ChoreoTrajectory:
    """The swerve samples of a ``.traj`` file.

    Attributes:
        name: The file's ``name``.
        samples: One row per sample, columns :data:`FIELDS` (t [s], x, y [m], heading [rad],
            vx, vy [m/s, field frame], omega [rad/s], ax, ay [m/s^2], alpha [rad/s^2]); the
            heading is unwrapped (continuous), t does not decrease.
        config: ``trajectory.config`` as read (numbers), or None.
        source: The file it came from.
    """

    name: str
    samples: Array
    config: dict[str, Any] | None
    source: str

    def column(self, name: str) -> Array:
        """One of :data:`FIELDS` as an array."""
        return np.asarray(self.samples[:, FIELDS.index(name)], dtype=float)


def _read_json(path: Path, error: type[SwmrError]) -> dict[str, Any]:
    src = str(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise error("file not found; check the path", source=src) from None
    except (OSError, UnicodeDecodeError) as err:
        raise error(f"cannot read: {err}", source=src) from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise error(f"malformed JSON: {err.msg}", source=src, field=f"line {err.lineno}") from None
    except (RecursionError, ValueError) as err:
        raise error(f"unusable JSON: {err}", source=src) from None
    if not isinstance(doc, dict):
        raise error("the top level must be a JSON object", source=src)
    return doc


def _finite(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def _check_version(doc: dict[str, Any], src: str, error: type[SwmrError]) -> None:
    version = doc.get("version")
    if isinstance(version, bool) or version != SCHEMA_VERSION:
        raise error(
            f"version is {version!r}; swmr reads Choreo .traj schema version {SCHEMA_VERSION}: "
            "open and save the file in a current Choreo",
            source=src,
            field="version",
        )


def read_traj(path: str | Path, error: type[SwmrError] = ReferenceFileError) -> ChoreoTrajectory:
    """Read a Choreo swerve trajectory (``.traj``, schema version 3).

    Args:
        path: The ``.traj`` file.
        error: The error class to raise (the caller's kind of input).

    Raises:
        SwmrError: of class ``error``: unreadable or malformed file, another schema version, a
            differential trajectory, no samples, a missing or non-finite sample field, or
            decreasing times; naming the file and the field.
    """
    p = Path(path)
    src = str(p)
    doc = _read_json(p, error)
    _check_version(doc, src, error)
    traj = doc.get("trajectory")
    if not isinstance(traj, dict):
        raise error("trajectory must be an object", source=src, field="trajectory")
    kind = traj.get("sampleType")
    if kind == "Differential":
        raise error(
            "a Differential (tank drive) trajectory; swmr reads Swerve trajectories only",
            source=src,
            field="trajectory.sampleType",
        )
    samples = traj.get("samples")
    if not isinstance(samples, list) or not samples:
        raise error(
            "no samples; generate the trajectory in Choreo first",
            source=src,
            field="trajectory.samples",
        )
    if kind not in ("Swerve", None):
        raise error(
            f'sampleType {kind!r}; expected "Swerve"', source=src, field="trajectory.sampleType"
        )
    data = np.empty((len(samples), len(FIELDS)))
    for i, sample in enumerate(samples):
        where = f"trajectory.samples[{i}]"
        if not isinstance(sample, dict):
            raise error("each sample must be an object", source=src, field=where)
        if "vl" in sample and "vx" not in sample:
            raise error(
                "a differential sample (vl, vr); swmr reads Swerve trajectories only",
                source=src,
                field=where,
            )
        for j, name in enumerate(FIELDS):
            v = _finite(sample.get(name))
            if v is None:
                raise error(
                    f"{name} is {sample.get(name)!r}; every sample needs a finite number {name}",
                    source=src,
                    field=f"{where}.{name}",
                )
            data[i, j] = v
        if i and data[i, 0] < data[i - 1, 0]:
            raise error(
                f"t = {float(data[i, 0])!r} follows t = {float(data[i - 1, 0])!r}; sample times "
                "must not decrease",
                source=src,
                field=f"{where}.t",
            )
    data[:, 3] = np.unwrap(data[:, 3])
    title = doc.get("name")
    config = traj.get("config")
    return ChoreoTrajectory(
        name=title if isinstance(title, str) else p.stem,
        samples=data,
        config=config if isinstance(config, dict) else None,
        source=src,
    )


def sample_at(traj: ChoreoTrajectory, times: Array, own_samples: bool = False) -> Array:
    """The trajectory at ``times``, interpolated as ChoreoLib's ``sample_at`` does.

    Before the first sample or after the last the sample itself is held; otherwise the state
    moves from the sample before t with its own acceleration (x + v tau + a tau^2 / 2,
    v + a tau), except that of two samples closer than :data:`CLOSE` the later is returned.
    At a sample's own time ChoreoLib moves there from the previous sample (the state at the
    end of the previous period); with ``own_samples`` the sample itself is taken there (and
    within :data:`SNAP` after it), the state just after that time. The two agree for a
    trajectory whose velocity is continuous (Choreo's, up to rounding); for a plan whose
    velocity steps at its samples, the sample is what a robot runs in that period.

    Args:
        traj: The trajectory.
        times: Times [s], any shape (flattened).
        own_samples: Take a sample itself at its own time (see above).

    Returns:
        Array of shape (len(times), 7): t, x, y, heading (unwrapped), vx, vy, omega (field
        frame) [s, m, m, rad, m/s, m/s, rad/s].
    """
    t = np.asarray(times, dtype=float).ravel()
    s = traj.samples
    ts = s[:, 0]
    out = np.empty((t.size, 7))
    out[:, 0] = t
    if own_samples:
        behind = np.clip(np.searchsorted(ts, t + SNAP, side="right") - 1, 0, ts.size - 1)
        h = np.where((t < ts[0]) | (t >= ts[-1] - SNAP), 0.0, np.maximum(t - ts[behind], 0.0))
        moving = np.ones(t.size, dtype=bool)
    else:
        low = np.searchsorted(ts, t, side="left")  # first sample at or after t
        ahead = np.minimum(low, ts.size - 1)
        behind = np.maximum(low - 1, 0)
        # the sample itself before the start, at the start, after the end, and when too close
        pick = np.where(t > ts[-1], ts.size - 1, np.where(low == 0, 0, ahead))
        out[:, 1:7] = s[pick][:, 1:7]
        gap = ts[ahead] - ts[behind]
        moving = (low > 0) & (t <= ts[-1]) & (gap >= CLOSE) & (ts.size > 1)
        h = t - ts[behind]
    b = s[behind[moving]]
    hh = h[moving][:, None]
    pos, vel, acc = b[:, 1:4], b[:, 4:7], b[:, 7:10]
    out[moving, 1:4] = pos + vel * hh + 0.5 * acc * hh * hh
    out[moving, 4:7] = vel + acc * hh
    return out


def grid(traj: ChoreoTrajectory, tau: float, error: type[SwmrError]) -> Array:
    """Times t_0 + k*tau from the first sample to the last (the last at or before it) [s]."""
    t0, t1 = float(traj.samples[0, 0]), float(traj.samples[-1, 0])
    steps = (t1 - t0) / tau
    if not steps <= MAX_STEPS:
        raise error(
            f"spans {steps:.3g} steps of planner.tau; at most {MAX_STEPS} per run",
            source=traj.source,
        )
    return np.asarray(t0 + tau * np.arange(math.floor(steps + 1e-9) + 1), dtype=float)


def reference_samples(path: str | Path, tau: float) -> Array:
    """A ``.traj`` as a reference for ``swmr plan``: (t, x, y, psi) every tau.

    The heading is unwrapped; samples of any spacing are interpolated at t_0 + k*tau as
    ChoreoLib's ``sample_at`` does (with each sample's acceleration).

    Returns:
        Array of shape (T+1, 4) [s, m, m, rad].

    Raises:
        ReferenceFileError: see :func:`read_traj`.
    """
    traj = read_traj(path, ReferenceFileError)
    state = sample_at(traj, grid(traj, tau, ReferenceFileError), own_samples=True)
    return np.asarray(state[:, 0:4], dtype=float)


def _own_motion_note(traj: ChoreoTrajectory) -> str:
    """How well each sample follows from the previous one by the file's own motion model."""
    s = traj.samples
    h = np.diff(s[:, 0])
    keep = h >= CLOSE
    if not np.any(keep):
        return "pose: fewer than two distinct sample times; the file's motion is not checked"
    h = h[keep][:, None]
    a, b = s[:-1][keep], s[1:][keep]
    miss = a[:, 1:4] + a[:, 4:7] * h + 0.5 * a[:, 7:10] * h * h - b[:, 1:4]
    lin = np.hypot(miss[:, 0], miss[:, 1])
    ang = np.abs(np.mod(miss[:, 2] + math.pi, 2 * math.pi) - math.pi)
    # one rounding of each of x_k, v_k, a_k and x_(k+1)
    allow = float(np.max(ROUNDING * (1 + h[:, 0] + h[:, 0] ** 2 / 2)))
    i = int(np.argmax(np.maximum(lin, ang)))
    worst = max(float(lin.max()), float(ang.max()))
    text = (
        f"pose: the file's own motion (x + v t + a t^2/2 from each sample) reaches the next "
        f"sample within {float(lin.max()):.3g} m and {float(ang.max()):.3g} rad"
    )
    if worst > 2 * allow:
        t_bad = float(b[i, 0])
        text += (
            f", more than rounding to {ROUNDING:g} explains (worst at the sample at "
            f"t = {t_bad:.6g} s)"
        )
    else:
        text += f" (rounding to {ROUNDING:g} allows {2 * allow:.3g})"
    return text + "; information only: a foreign file is not held to swmr's Euler step"


def _angles(z: Array, initial: Array | None) -> Array:
    """Wheel angles along wheel velocities z (T, N, 2), starting from ``initial`` or, when it
    is None, from each wheel's first moving sample (held before it)."""
    T, N = z.shape[0], z.shape[1]
    out = np.zeros((T, N))
    for n in range(N):
        zx, zy = z[:, n, 0], z[:, n, 1]
        if initial is not None:
            a0 = float(initial[n])
            # a virtual moving row along a0 makes the audit's own rule start from a0
            ax = derive_angles(
                np.concatenate([[math.cos(a0)], zx])[:, None],
                np.concatenate([[math.sin(a0)], zy])[:, None],
            )[:, 0]
            out[:, n] = ax[1:] + (a0 - ax[0])
            continue
        moving = np.flatnonzero(np.hypot(zx, zy) > STOP_SPEED)
        if moving.size == 0:
            continue
        f = int(moving[0])
        tail = derive_angles(zx[f:, None], zy[f:, None])[:, 0]
        out[f:, n] = tail
        out[:f, n] = tail[0]
    return out


def _steering_notes(names: Sequence[str], t: Array, angles: Array, steer_rate: float) -> list[str]:
    """Per wheel that steers faster than the limit: when, how often and by how much."""
    notes: list[str] = []
    if t.size < 2:
        return notes
    rate = np.abs(np.diff(angles, axis=0)) / np.diff(t)[:, None]
    for n, name in enumerate(names):
        over = np.flatnonzero(rate[:, n] > steer_rate)
        if over.size == 0:
            continue
        w = int(np.argmax(rate[:, n]))
        notes.append(
            f"{name}: steers faster than {steer_rate:.6g} rad/s in {over.size} of "
            f"{rate.shape[0]} periods, first in the period ending at t = {t[over[0] + 1]:.6g} s, "
            f"worst {rate[w, n]:.6g} rad/s ({rate[w, n] / steer_rate:.3g}x the limit) in the "
            f"period ending at t = {t[w + 1]:.6g} s"
        )
    return notes


def parse_angles(text: str, count: int) -> Array:
    """``--initial-angles "a,b,..."`` [rad], one per wheel in layout order.

    Raises:
        ConfigError: not ``count`` finite numbers.
    """
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise ConfigError(
            f"give {count} comma-separated angles in rad, one per wheel in layout order",
            field="--initial-angles",
        )
    return np.array(values)


def load_traj_plan(path: str | Path, model: Model, initial_angles: Array | None = None) -> PlanData:
    """A ``.traj`` as a plan for ``swmr check``, as a robot at the layout's tau would run it.

    Each period t_0 + k*tau is sampled as ChoreoLib's ``sample_at`` does (a sample itself at
    its own time, see :func:`sample_at`); the field-frame
    velocity is rotated into the chassis frame by the sampled heading; wheel angles follow the
    audit's rule (heading modulo pi nearest the previous one, held while stopped) from
    ``initial_angles`` or, without them, from each wheel's first moving sample. The audit's
    Euler pose check is replaced by a note on the file's own motion (x + v t + a t^2/2).

    Raises:
        PlanError: see :func:`read_traj`.
    """
    traj = read_traj(path, PlanError)
    state = sample_at(traj, grid(traj, model.tau, PlanError), own_samples=True)
    t, psi = state[:, 0], state[:, 3]
    c, s = np.cos(psi), np.sin(psi)
    vx = c * state[:, 4] + s * state[:, 5]
    vy = -s * state[:, 4] + c * state[:, 5]
    om = state[:, 6]
    d = np.asarray(model.positions, dtype=float)
    zx = vx[:, None] - om[:, None] * d[None, :, 1]
    zy = vy[:, None] + om[:, None] * d[None, :, 0]
    angles = _angles(np.stack([zx, zy], axis=2), initial_angles)
    cols: dict[str, Array] = {
        "k": np.arange(t.size, dtype=float),
        "t": t,
        "x": state[:, 1],
        "y": state[:, 2],
        "psi": psi,
        "vx": vx,
        "vy": vy,
        "omega": om,
    }
    for n, name in enumerate(model.wheel_names):
        cols[f"{name}_angle"] = angles[:, n]
    start = (
        "from --initial-angles"
        if initial_angles is not None
        else "at t = 0 from each wheel's first moving sample"
    )
    notes = [
        f"{Path(path).name}: {traj.samples.shape[0]} Choreo samples read every tau = "
        f"{model.tau:g} s as ChoreoLib's sample_at interpolates them, a sample itself at its "
        f"own time ({t.size} rows)",
        "wheel angles derived from the field-frame velocities rotated into the chassis frame, "
        f"starting {start}",
        *_steering_notes(model.wheel_names, t, angles, model.steer_rate),
        _own_motion_note(traj),
    ]
    return PlanData(
        path=str(path),
        columns=cols,
        header={"choreo": traj.name},
        notes=tuple(notes),
        pose_check=False,
    )


# --------------------------------------------------------------------------------------------
# Robot configs (.traj trajectory.config, .chor config)
# --------------------------------------------------------------------------------------------

#: Numbers of a Choreo robot config that swmr reads, besides the module positions.
CONFIG_NUMBERS: tuple[str, ...] = ("mass", "inertia", "gearing", "radius", "vmax", "tmax", "cof")


@dataclass(frozen=True)
class ChoreoRobot:
    """A Choreo robot config, in SI units.

    Attributes:
        front_left: Front-left module (x, y) [m]; the right side is its mirror.
        back_left: Back-left module (x, y) [m].
        numbers: ``mass`` [kg], ``inertia`` [kg m^2], ``gearing``, ``radius`` [m], ``vmax``
            (motor) [rad/s], ``tmax`` (motor) [N m], ``cof``.
        exprs: Choreo's expression of each number as the user typed it (``.chor`` files and
            ``params``), e.g. ``{"vmax": "6000 RPM"}``; empty where the file holds numbers.
        source: The file and the field the config came from.
    """

    front_left: tuple[float, float]
    back_left: tuple[float, float]
    numbers: dict[str, float]
    exprs: dict[str, str]
    source: str

    @property
    def wheel_speed(self) -> float:
        """Largest wheel ground speed, vmax / gearing * radius [m/s]."""
        n = self.numbers
        return n["vmax"] / n["gearing"] * n["radius"]

    @property
    def module_force(self) -> tuple[float, float, float]:
        """(force, motor limit tmax*gearing/radius, friction limit cof*mass*g/4) per module [N]."""
        n = self.numbers
        motor = n["tmax"] * n["gearing"] / n["radius"]
        grip = n["cof"] * n["mass"] * G / 4
        return min(motor, grip), motor, grip

    @property
    def acceleration(self) -> float:
        """Chassis acceleration of four modules pushing alike, 4 * force / mass [m/s^2]."""
        return 4 * self.module_force[0] / self.numbers["mass"]

    def as_traj_config(self) -> dict[str, Any]:
        """The config as a ``.traj`` file's ``trajectory.config`` holds it (plain numbers)."""
        fl, bl = self.front_left, self.back_left
        side = max(abs(fl[1]), abs(bl[1]))
        return {
            "frontLeft": {"x": fl[0], "y": fl[1]},
            "backLeft": {"x": bl[0], "y": bl[1]},
            **{k: self.numbers[k] for k in CONFIG_NUMBERS},
            "bumper": {"front": fl[0], "side": side, "back": -bl[0]},
            "differentialTrackWidth": 2 * side,
        }


def _value(node: object) -> tuple[float | None, str | None]:
    """A number, or a ``{exp, val}`` object: (value, expression)."""
    if isinstance(node, dict):
        exp = node.get("exp")
        return _finite(node.get("val")), exp if isinstance(exp, str) else None
    return _finite(node), None


def read_robot(path: str | Path) -> ChoreoRobot:
    """The robot config of a ``.traj`` (``trajectory.config``) or ``.chor`` (``config``) file.

    ``.chor`` files hold ``{exp, val}`` objects (``val`` in SI units) and their own version
    numbering; ``.traj`` files must be schema version 3.

    Raises:
        ConfigError: unreadable file, no config, a missing, non-finite or non-positive number,
            modules not on the left (y > 0) or the front module not ahead of the back one.
    """
    p = Path(path)
    src = str(p)
    doc = _read_json(p, ConfigError)
    if p.suffix.lower() == ".chor":
        if doc.get("type") == "Differential":
            raise ConfigError(
                "a Differential (tank drive) project; swmr needs a Swerve robot",
                source=src,
                field="type",
            )
        config, where = doc.get("config"), "config"
    else:
        _check_version(doc, src, ConfigError)
        traj = doc.get("trajectory")
        if isinstance(traj, dict) and traj.get("sampleType") == "Differential":
            raise ConfigError(
                "a Differential (tank drive) trajectory; swmr needs a Swerve robot",
                source=src,
                field="trajectory.sampleType",
            )
        config = traj.get("config") if isinstance(traj, dict) else None
        where = "trajectory.config"
    if not isinstance(config, dict):
        raise ConfigError(
            "no robot config; save the file in Choreo with a robot config",
            source=src,
            field=where,
        )
    numbers: dict[str, float] = {}
    exprs: dict[str, str] = {}
    for key in CONFIG_NUMBERS:
        v, e = _value(config.get(key))
        if v is None or v <= 0:
            raise ConfigError(
                f"{config.get(key)!r}; {key} must be a positive number",
                source=src,
                field=f"{where}.{key}",
            )
        numbers[key] = v
        if e:
            exprs[key] = e
    corners: list[tuple[float, float]] = []
    for key in ("frontLeft", "backLeft"):
        module = config.get(key)
        xy = [_value(module.get(c)) if isinstance(module, dict) else (None, None) for c in "xy"]
        x, y = xy[0][0], xy[1][0]
        if x is None or y is None:
            raise ConfigError("needs finite x and y [m]", source=src, field=f"{where}.{key}")
        if not y > 0:
            raise ConfigError(
                f"y = {y!r}; a left module has y > 0 (y left)", source=src, field=f"{where}.{key}.y"
            )
        for c, (_, e) in zip("xy", xy, strict=True):
            if e:
                exprs[f"{key}.{c}"] = e
        corners.append((x, y))
    if not corners[0][0] > corners[1][0]:
        raise ConfigError(
            f"frontLeft.x = {float(corners[0][0])!r} is not ahead of backLeft.x = "
            f"{float(corners[1][0])!r}",
            source=src,
            field=f"{where}.frontLeft.x",
        )
    return ChoreoRobot(corners[0], corners[1], numbers, exprs, f"{src} ({where})")


def _num(v: float) -> str:
    return repr(float(v))


def layout_from_robot(name: str, robot: ChoreoRobot, steer_rate: float) -> str:
    """A commented layout TOML for a Choreo robot: wheels fl, fr, bl, br, its limits.

    Args:
        name: Robot name.
        robot: The Choreo config.
        steer_rate: omega_max [rad/s] (Choreo does not know it).
    """
    n = robot.numbers
    fl, bl = robot.front_left, robot.back_left

    def said(key: str) -> str:
        e = robot.exprs.get(key)
        return f" ({e})" if e else ""

    _, motor, grip = robot.module_force
    wheels = [
        ("fl", fl, "Choreo frontLeft" + said("frontLeft.x")),
        ("fr", (fl[0], -fl[1]), "frontLeft mirrored (y -> -y)"),
        ("bl", bl, "Choreo backLeft" + said("backLeft.x")),
        ("br", (bl[0], -bl[1]), "backLeft mirrored (y -> -y)"),
    ]
    lines = [
        f"# swmr layout for {name!r}, from the Choreo robot config in {robot.source}.",
        f"# Plan with: swmr plan {name}.toml --ref PATH.traj -o plan.traj",
        "# Frames: x forward, y left, angles counter-clockwise (REP-103, WPILib).",
        "",
        "[robot]",
        f"name = {json.dumps(name)}",
        f"wheel_radius = {_num(n['radius'])}  # m: Choreo radius{said('radius')}",
        "",
    ]
    for wheel, (x, y), why in wheels:
        lines += [
            "[[robot.wheels]]",
            f'name = "{wheel}"',
            f"position = [{_num(x)}, {_num(y)}]  # m: {why}",
            "",
        ]
    lines += [
        "[limits]",
        f"steer_rate = {_num(steer_rate)}  # rad/s: --steer-rate (Choreo has no steering limit)",
        "",
        "[planner]",
        "tau = 0.01  # s: swmr's default control period",
        "horizon = 6",
        "max_iterations = 3",
        "",
        "[cost]",
        'type = "tracking"',
        "q = [30.0, 30.0, 1.0]",
        "r = [0.3, 0.3, 0.3]",
        "",
        "# Wheel speed: Choreo vmax / gearing * radius = "
        f"{n['vmax']:.6g} rad/s{said('vmax')} / {n['gearing']:.6g} * {n['radius']:.6g} m.",
        "[[constraints]]",
        'type = "wheel_speed"',
        f"max = {_num(robot.wheel_speed)}  # m/s",
        "",
        "# Acceleration (approximation): 4 modules each pushing with min(tmax * gearing / radius,",
        f"# cof * mass * g / 4) = min({motor:.6g}, {grip:.6g}) N, over mass "
        f"{n['mass']:.6g} kg{said('mass')}. swmr bounds",
        "# ||(ax, ay, alpha)|| with it (mixed units): rotation shares the same budget, and the",
        "# motor's torque falling with speed and the inertia are not modelled.",
        "[[constraints]]",
        'type = "acceleration"',
        f"max = {_num(robot.acceleration)}  # m/s^2",
        "",
    ]
    text = "\n".join(lines)
    import tomllib

    from ..config import parse_config
    from ..model import build_model

    try:  # what we write must load
        build_model(parse_config(tomllib.loads(text), "<from-choreo>"))
    except ConfigError as e:
        if e.field == "limits.steer_rate":
            e.source, e.field = None, "--steer-rate"
        raise
    return text


# --------------------------------------------------------------------------------------------
# Writing a plan as a .traj
# --------------------------------------------------------------------------------------------


def modules_by_position(positions: Array) -> dict[str, int] | None:
    """Wheel index of each Choreo module (FL: x > 0, y > 0; FR: x > 0, y < 0; BL: x < 0,
    y > 0; BR: x < 0, y < 0), or None unless exactly one wheel sits in each quadrant."""
    d = np.asarray(positions, dtype=float)
    quadrants = {
        "FL": (d[:, 0] > 0) & (d[:, 1] > 0),
        "FR": (d[:, 0] > 0) & (d[:, 1] < 0),
        "BL": (d[:, 0] < 0) & (d[:, 1] > 0),
        "BR": (d[:, 0] < 0) & (d[:, 1] < 0),
    }
    if d.shape[0] != 4 or any(int(m.sum()) != 1 for m in quadrants.values()):
        return None
    return {k: int(np.flatnonzero(m)[0]) for k, m in quadrants.items()}


def config_from_layout(
    positions: Array, wheel_speed: float | None, wheel_radius: float | None
) -> dict[str, Any]:
    """A ``trajectory.config`` block for a layout.

    frontLeft/backLeft are the FL and BL wheels' positions for a 4-wheel layout with one wheel
    per quadrant, else the wheels' extents ((largest x, largest y), (smallest x, largest y)).
    ``radius`` is ``wheel_radius`` and ``vmax`` = ``wheel_speed`` * gearing / radius when
    given; every other number is Choreo's default robot; bumpers sit at the wheel extents.
    """
    d = np.asarray(positions, dtype=float)
    modules = modules_by_position(d)
    if modules is not None:
        fl = (float(d[modules["FL"], 0]), float(d[modules["FL"], 1]))
        bl = (float(d[modules["BL"], 0]), float(d[modules["BL"], 1]))
    else:
        side = float(np.max(np.abs(d[:, 1])))
        fl, bl = (float(d[:, 0].max()), side), (float(d[:, 0].min()), side)
    numbers = dict(CHOREO_DEFAULTS)
    if wheel_radius is not None:
        numbers["radius"] = float(wheel_radius)
    if wheel_speed is not None:
        numbers["vmax"] = float(wheel_speed) * numbers["gearing"] / numbers["radius"]
    return ChoreoRobot(fl, bl, numbers, {}, "layout").as_traj_config()


def traj_text(name: str, t: Array, poses: Array, nu: Array, config: dict[str, Any]) -> str:
    """A plan as a Choreo ``.traj`` (schema version 3) that ChoreoLib loads and follows.

    One sample per plan row, t from 0; (vx, vy) is the chassis velocity nu^k rotated into the
    field frame by psi_k; the accelerations are chosen so that ChoreoLib's x + v tau + a
    tau^2 / 2 from each sample reaches the next plan pose (the plan holds nu^k over the period,
    so they are zero up to rounding); headings are wrapped to (-pi, pi] as Choreo writes them.
    fx/fy are four zeros (``forcesAvailable`` false: swmr computes no module forces);
    ``splits`` is [0] and ``events`` is empty.

    Args:
        name: Trajectory name.
        t: Times, shape (T+1,) [s].
        poses: World poses (x, y, psi), shape (T+1, 3) [m, m, rad].
        nu: Chassis velocities, shape (T+1, 3) [m/s, m/s, rad/s].
        config: The ``trajectory.config`` block.
    """
    t = np.asarray(t, dtype=float) - float(t[0])
    p = np.asarray(poses, dtype=float)
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    v = np.column_stack([c * nu[:, 0] - s * nu[:, 1], s * nu[:, 0] + c * nu[:, 1], nu[:, 2]])
    acc = np.zeros_like(v)
    if t.size > 1:
        h = np.diff(t)[:, None]
        acc[:-1] = 2 * (np.diff(p, axis=0) - v[:-1] * h) / (h * h)
    heading = np.remainder(p[:, 2] + math.pi, 2 * math.pi) - math.pi
    samples = [
        {
            "t": float(t[k]),
            "x": float(p[k, 0]),
            "y": float(p[k, 1]),
            "heading": float(heading[k]),
            "vx": float(v[k, 0]),
            "vy": float(v[k, 1]),
            "omega": float(v[k, 2]),
            "ax": float(acc[k, 0]),
            "ay": float(acc[k, 1]),
            "alpha": float(acc[k, 2]),
            "fx": [0.0, 0.0, 0.0, 0.0],
            "fy": [0.0, 0.0, 0.0, 0.0],
        }
        for k in range(t.size)
    ]

    def waypoint(k: int, expr: bool) -> dict[str, Any]:
        def num(v: float, unit: str) -> object:
            return {"exp": f"{float(v)!r} {unit}", "val": float(v)} if expr else float(v)

        return {
            "x": num(p[k, 0], "m"),
            "y": num(p[k, 1], "m"),
            "heading": num(heading[k], "rad"),
            "intervals": max(t.size - 1, 1),
            "split": False,
            "fixTranslation": True,
            "fixHeading": True,
            "overrideIntervals": False,
        }

    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    ends = [0, t.size - 1]
    doc = {
        "name": name,
        "version": SCHEMA_VERSION,
        "snapshot": {
            "waypoints": [waypoint(k, False) for k in ends],
            "constraints": [],
            "targetDt": dt,
        },
        "params": {
            "waypoints": [waypoint(k, True) for k in ends],
            "constraints": [],
            "targetDt": {"exp": f"{dt!r} s", "val": dt},
        },
        "trajectory": {
            "config": config,
            "sampleType": "Swerve",
            "waypoints": [float(t[k]) for k in ends],
            "samples": samples,
            "splits": [0],
            "forcesAvailable": False,
        },
        "events": [],
    }
    return json.dumps(doc, indent=1, allow_nan=False) + "\n"
