"""Convergence per period: proposed at 1, 2 and 3 iterations against IPOPT on P^K, same closed loop.

Run: python benchmarks/convergence.py [--repeat 2] [--cases paper,rover6-square] [--markdown FILE]

Every case starts on its reference (``--start reference``) and runs every row through the same
closed loop (``swmr bench``'s machinery: one untimed run per row, then ``--repeat`` timed rounds
in a shuffled order). Rows: ``proposed`` (the defaults) at 1, 2, 3 iterations, ``paper`` (the
paper's Algorithm 1, as the planner was before issue 12) and ``cone`` (the tangent-cone
contraction) at 1 and 3, and ``ipopt`` on P^K. Printed per row: metric (21), max position
error, median step time, executed violations (the audit of ``swmr check``; IPOPT's plans break
limits on sharp corners, where its metric is then no reference), and the ratios to IPOPT.
"""

from __future__ import annotations

import argparse
import platform
import sys
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from swmr_cli.baselines.factory import planner_factory
from swmr_cli.bench.measures import evaluate, measure
from swmr_cli.bench.methods import Config
from swmr_cli.bench.run import MethodResult
from swmr_cli.closed_loop import Simulation, simulate
from swmr_cli.model.build import Model, build_model
from swmr_cli.model.config import load_config
from swmr_cli.references.generators import generate
from swmr_cli.references.samples import resample

ROOT = Path(__file__).resolve().parents[1]


def layout(name: str, **planner: object) -> Model:
    """A shipped layout with some ``[planner]`` / ``[limits]`` settings replaced, only its
    wheel_speed constraints (the IPOPT baseline honours no other term), the Euler plant and
    the first-order prediction."""
    cfg = load_config(ROOT / "layouts" / f"{name}.toml")
    data = cfg.model_dump(exclude_none=True)
    data["constraints"] = [c for c in data.get("constraints", []) if c["type"] == "wheel_speed"]
    limits = {k: planner.pop(k) for k in ("steer_rate",) if k in planner}
    data["planner"].update(planner)
    data["limits"].update(limits)
    from swmr_cli.model.config import parse_config

    # P^K as the paper and IPOPT's baseline state it: eq. (19) on the Euler plant
    model = build_model(parse_config(data, name), name)
    return model.with_settings(plant="euler", prediction="first_order")


@dataclass(frozen=True)
class Case:
    """One scenario: a model and a reference sampled at its period."""

    name: str
    make_model: Callable[[], Model]
    reference: Callable[[], np.ndarray]


SQUARE = "0,0;1,0;1,1;0,1;0,0"
ZIGZAG = "0,0;0.5,0.3;1,0;1.5,0.3;2,0"
DOUBLE_BACK = "0,0;0.8,0;0.8,0.05;0,0.05"


def cases() -> list[Case]:
    """The scenarios: the paper's, the issue's square rover, sharp polylines, smooth curves."""
    return [
        Case("paper", lambda: layout("imoro"), lambda: generate("paper-bezier")),
        Case(
            "rover6-square",
            # the rover: wheel limit 1 m/s, steering 2 pi rad/s, K = 10
            lambda: layout("rover6", horizon=10, steer_rate=2 * np.pi),
            lambda: generate("polyline", waypoints=SQUARE, heading="fixed"),
        ),
        Case(
            "rover6-square-fast",
            lambda: layout("rover6", horizon=10, steer_rate=2 * np.pi),
            lambda: generate("polyline", waypoints=SQUARE, heading="fixed", speed=0.9),
        ),
        Case(
            "rover6-square-tangent",
            # the heading turns by pi/2 at every corner at once (IPOPT's plans break limits)
            lambda: layout("rover6", horizon=10, steer_rate=2 * np.pi),
            lambda: generate("polyline", waypoints=SQUARE),
        ),
        Case(
            "imoro-zigzag",
            lambda: layout("imoro"),
            lambda: generate("polyline", waypoints=ZIGZAG, speed=1.0),
        ),
        Case(
            "tri-square",
            lambda: layout("tri"),
            lambda: generate("polyline", waypoints=SQUARE, speed=0.5),
        ),
        Case(
            "asym4-zigzag",
            lambda: layout("asym4"),
            lambda: generate("polyline", waypoints=ZIGZAG, speed=0.5),
        ),
        Case(
            "octo8-lemniscate",
            lambda: layout("octo8"),
            lambda: generate("lemniscate", duration=8.0),
        ),
        Case(
            "rover6-double-back",
            lambda: layout("rover6"),
            lambda: generate("polyline", waypoints=DOUBLE_BACK, speed=0.5),
        ),
    ]


#: The planner's variants, as ``[planner]`` settings: today's defaults, the paper's Algorithm 1
#: (Prop. 1's ball, no step extension, no cost tolerance) and the tangent-cone contraction.
VARIANTS: dict[str, dict[str, object]] = {
    "proposed": {},
    "paper": {"contraction": "ball", "step_extension": 1.0, "cost_tolerance": 0.0},
    "cone": {"contraction": "cone"},
}


def configurations(iterations: list[int]) -> list[tuple[Config, dict[str, object]]]:
    """(bench row, planner settings) of every row of a case, IPOPT last."""
    out: list[tuple[Config, dict[str, object]]] = []
    for name, settings in VARIANTS.items():
        for it in iterations if name == "proposed" else [1, 3]:
            out.append((Config(name, it), {**settings, "max_iterations": it}))
    out.append((Config("ipopt", None), {}))
    return out


def run_case(case: Case, iterations: list[int], repeat: int) -> list[MethodResult]:
    """Every row of one case through the same closed loop, timed in shuffled rounds."""
    model = case.make_model()
    samples = resample(case.reference(), model.tau)
    rows = configurations(iterations)
    runs: dict[Config, Callable[[], Simulation]] = {}
    for config, settings in rows:
        if config.method == "ipopt":
            make = planner_factory("ipopt")
            runs[config] = partial(simulate, model, samples, "reference", make_planner=make)
        else:
            variant = model.with_settings(**settings)
            runs[config] = partial(simulate, variant, samples, "reference")
    first, times = measure(runs, repeat)
    return [evaluate(model, c, first[c], times[c]) for c, _ in rows]


def rows(name: str, outcomes: list[MethodResult]) -> list[list[str]]:
    ipopt = next(o for o in outcomes if o.config.method == "ipopt")
    base_ms = float(np.median(ipopt.step_ms))
    out = []
    for o in outcomes:
        ms = float(np.median(o.step_ms))
        metric = o.metric if o.metric is not None else float("nan")
        ratio = metric / ipopt.metric if ipopt.metric else float("nan")
        out.append(
            [
                name,
                o.config.label,
                f"{metric:.4f}",
                f"{100 * (ratio - 1):+.2f} %",
                f"{1e3 * o.max_position_error:.2f}",
                f"{ms:.3f}",
                f"{base_ms / ms:.1f}x",
                str(o.violating_steps),
            ]
        )
    return out


HEADER = [
    "case",
    "method",
    "metric (21)",
    "vs IPOPT",
    "max err [mm]",
    "median ms",
    "faster than IPOPT",
    "violations",
]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--iterations", default="1,2,3")
    ap.add_argument("--cases", default="", help="comma-separated case names (default: all)")
    ap.add_argument("--markdown", type=Path, default=None)
    args = ap.parse_args(argv)
    iterations = [int(v) for v in args.iterations.split(",")]
    chosen = [c for c in cases() if not args.cases or c.name in args.cases.split(",")]
    table: list[list[str]] = []
    for case in chosen:
        print(f"# {case.name}", file=sys.stderr, flush=True)
        table.extend(rows(case.name, run_case(case, iterations, args.repeat)))
    widths = [max(len(r[i]) for r in [HEADER, *table]) for i in range(len(HEADER))]
    lines = [
        "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in [HEADER, *table]
    ]
    print(f"# {platform.machine()}, python {platform.python_version()}, repeat {args.repeat}")
    print("\n".join(lines))
    if args.markdown is not None:
        md = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
        md += ["| " + " | ".join(r) + " |" for r in table]
        args.markdown.write_text("\n".join(md) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
