"""`swmr init`'s commented starter layouts."""

from __future__ import annotations

import math
from typing import Any

import tomli_w

from .build import build_model
from .config import parse_config


def _table(comment: str, data: dict[str, Any]) -> str:
    lines = [f"# {line}" if line else "#" for line in comment.splitlines()]
    return "\n".join(lines) + "\n" + tomli_w.dumps(data) + "\n"


def starter_layout(name: str, layout: str, **dims: float) -> str:
    """A commented, valid layout file for ``layout`` (explicit, rectangle, regular_polygon).

    Args:
        name: Robot name.
        layout: Which wheel layout to start from.
        dims: ``length``, ``width`` [m] (rectangle, explicit); ``count``, ``radius`` [m],
            ``phase`` [rad] (regular_polygon).
    """
    length, width = float(dims.get("length", 0.6)), float(dims.get("width", 0.4))
    if layout == "explicit":
        hx, hy = length / 2, width / 2
        corners = {"fl": (hx, hy), "rl": (-hx, hy), "fr": (hx, -hy), "rr": (-hx, -hy)}
        robot: dict[str, Any] = {
            "robot": {
                "name": name,
                "wheels": [{"name": n, "position": list(p)} for n, p in corners.items()],
            }
        }
        robot_comment = (
            "The robot. One [[robot.wheels]] table per wheel, in plan column order;\n"
            "position is the steering axis in the chassis frame [m]: x forward, y left."
        )
    elif layout == "rectangle":
        robot = {
            "robot": {
                "name": name,
                "layout": {"type": "rectangle", "length": length, "width": width},
            }
        }
        robot_comment = (
            "The robot. A layout plugin places the wheels: rectangle puts fl, rl, fr, rr at\n"
            "the corners of length (x, forward) by width (y, left) [m]. `swmr plugins` lists\n"
            "the others; or write one [[robot.wheels]] table per wheel instead."
        )
    elif layout == "regular_polygon":
        robot = {
            "robot": {
                "name": name,
                "layout": {
                    "type": "regular_polygon",
                    "count": int(dims.get("count", 3)),
                    "radius": float(dims.get("radius", 0.3)),
                    "phase": float(dims.get("phase", 0.0)),
                },
            }
        }
        robot_comment = (
            "The robot. regular_polygon puts wheels w0.. on a circle of radius [m], the first\n"
            "at angle phase [rad] counter-clockwise from x (forward)."
        )
    else:
        raise ValueError(f"unknown layout {layout!r}")
    parts = [
        f"# swmr layout for {name!r}. Plan with: swmr plan {name}.toml --ref REF.csv -o plan.csv\n"
        "# Frames follow ROS REP-103: x forward, y left, angles counter-clockwise.\n\n",
        _table(robot_comment, robot),
        _table(
            "Actuator limits the core enforces. steer_rate is omega_max [rad/s];\n"
            "steer_rate * planner.tau must stay below pi/2.",
            {"limits": {"steer_rate": 5 * math.pi}},
        ),
        _table(
            "Algorithm 1: tau [s] is the control period, horizon K the steps planned ahead,\n"
            "rho the proximal weight of eq. (17). Add time_budget_ms for an anytime budget.",
            {"planner": {"tau": 0.01, "horizon": 6, "max_iterations": 3, "rho": 0.01}},
        ),
        _table(
            "Cost: tracking follows the reference (eq. 18): q weighs the pose error (x, y, psi),\n"
            "r the velocity increments.",
            {"cost": {"type": "tracking", "q": [30.0, 30.0, 1.0], "r": [0.3, 0.3, 0.3]}},
        ),
        "# Convex constraints (plugins of swmr.constraints), one [[constraints]] table each:\n"
        "# wheel_speed bounds every wheel's ground speed [m/s]; `swmr plugins` lists\n"
        "# chassis_velocity, acceleration, velocity_direction and any installed plugin.\n"
        "[[constraints]]\n" + tomli_w.dumps({"type": "wheel_speed", "max": 3.0}) + "\n",
        "# wheel_acceleration bounds every wheel's change of velocity [m/s^2]: the wheels\n"
        "# may reverse their drives instead of steering through pi ([robot] reversible, on\n"
        "# by default), and this bounds how fast (+3 to -3 m/s in 0.2 s).\n"
        "[[constraints]]\n" + tomli_w.dumps({"type": "wheel_acceleration", "max": 30.0}),
    ]
    text = "".join(parts)
    import tomllib

    build_model(parse_config(tomllib.loads(text), "<starter>"))  # what we write must load
    return text
