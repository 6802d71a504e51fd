"""Exact SE(2) motion: the first-order and the exact prediction, and IPOPT, on the exact plant.

Run: python benchmarks/exact_motion.py [--repeat 3]

Cases: the paper scenario and a 1.5 m/s line spinning at 6 rad/s (``swmr ref line --length 3
--duration 2 --heading spinning --spin-rate 6``), on ``layouts/imoro.toml`` with
``--start reference``. Every row runs through the same closed loop on the exact plant
(``swmr bench``'s machinery: one untimed run, then ``--repeat`` rounds in a shuffled order);
IPOPT solves P^K with the frozen model of eq. (19). Printed per row: metric (21), max position
error, median step time and executed violations.
"""

from __future__ import annotations

import argparse
import platform
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np

from swmr_cli.baselines.factory import planner_factory
from swmr_cli.bench.measures import evaluate, measure
from swmr_cli.bench.methods import Config
from swmr_cli.closed_loop import Simulation, simulate
from swmr_cli.model.build import build_model
from swmr_cli.model.config import load_config
from swmr_cli.references.generators import generate
from swmr_cli.references.samples import resample

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    model = build_model(load_config(ROOT / "layouts" / "imoro.toml")).with_settings(plant="exact")
    refs = {
        "paper": generate("paper-bezier"),
        "spin": generate("line", length=3.0, duration=2.0, heading="spinning", spin_rate=6.0),
    }
    print(f"# {platform.machine()}, python {platform.python_version()}, repeat {args.repeat}")
    print(f"{'case':6s} {'row':22s} {'metric (21)':>12s} {'max err [mm]':>13s} "
          f"{'median ms':>10s} {'violations':>10s}")  # fmt: skip
    for name, ref in refs.items():
        samples = resample(ref, model.tau)
        runs: dict[Config, Callable[[], Simulation]] = {}
        for prediction in ("first_order", "exact"):
            for it in (1, 3):
                m = model.with_settings(prediction=prediction, max_iterations=it)
                runs[Config(prediction, it)] = partial(simulate, m, samples, "reference")
        make = planner_factory("ipopt")
        runs[Config("ipopt", None)] = partial(
            simulate, model, samples, "reference", make_planner=make
        )
        first, times = measure(runs, args.repeat)
        for config in runs:
            o = evaluate(model, config, first[config], times[config])
            print(
                f"{name:6s} {config.label:22s} {o.metric or float('nan'):12.4f} "
                f"{1e3 * o.max_position_error:13.2f} {float(np.median(o.step_ms)):10.3f} "
                f"{o.violating_steps:10d}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
