"""Round trips of ``swmr serve``: process start to the ready line, the first reply against the
median, and the round trip paced at 100 Hz (a request every 10 ms, as a robot's loop sends
them) and back to back.

Starts ``swmr serve layouts/imoro.toml --ref examples/paper_bezier.csv`` (the default budget:
half of tau) as a child process, reads its ready line on stderr, then sends ``--requests``
requests along the reference (the pose integrated from each reply's command) and times each
from the write to the reply's line. ``--condition`` runs the server and the client under an
emulated robot computer (``benchmarks/emulate.py``; the child inherits the core and the
cgroup).

Run: python benchmarks/serve_rtt.py [--requests 2000] [--period 10] [--condition contend]
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from emulate import condition, describe

import swmr_cli as swmr

ROOT = Path(__file__).resolve().parents[1]


def session(requests: int, period_s: float) -> dict[str, float]:
    """One server process: its start-up and its round trips [ms]."""
    started = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "swmr_cli", "serve", str(ROOT / "layouts" / "imoro.toml"),
         "--ref", str(ROOT / "examples" / "paper_bezier.csv")],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        bufsize=1,
    )  # fmt: skip
    assert proc.stdin is not None and proc.stdout is not None and proc.stderr is not None
    line = proc.stderr.readline()
    warned = []
    while line.startswith("warning:"):  # the warm-up's warning comes before the ready line
        warned.append(line.strip())
        line = proc.stderr.readline()
    ready = time.perf_counter()
    if "ready" not in line:
        raise SystemExit(f"no ready line: {line!r}")
    for text in warned:
        print(f"# {text}")
    tau = 0.01
    pose = np.zeros(3)
    rtt: list[float] = []
    solve: list[float] = []
    due = time.perf_counter()
    for k in range(requests):
        t = (k % 100) * tau
        if k % 100 == 0:
            pose = np.zeros(3)
        request = json.dumps({"t": t, "pose": pose.tolist()})
        sent = time.perf_counter()
        proc.stdin.write(request + "\n")
        proc.stdin.flush()
        reply = json.loads(proc.stdout.readline())
        rtt.append(1e3 * (time.perf_counter() - sent))
        solve.append(reply["solve_ms"])
        pose = swmr.integrate(pose, np.array(reply["command"]), tau)
        if period_s:
            due += period_s
            left = due - time.perf_counter()
            if left > 0:
                time.sleep(left)
    proc.stdin.close()
    proc.wait(timeout=30)
    a = np.array(rtt[1:])
    return {
        "ready_s": ready - started,
        "first": rtt[0],
        "p50": float(np.median(a)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
        "solve_p50": float(np.median(solve[1:])),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--requests", type=int, default=2000)
    ap.add_argument("--sessions", type=int, default=3, help="server processes per pacing")
    ap.add_argument("--period", type=float, default=10.0, help="ms between requests (0: none)")
    ap.add_argument("--condition", default="quiet", help="quiet, contend or share:F")
    ap.add_argument("--busy", type=int, default=1)
    args = ap.parse_args()
    rows = []
    with condition(args.condition, args.busy):
        for pacing in (args.period, 0.0):
            for _ in range(args.sessions):
                rows.append((pacing, session(args.requests, 1e-3 * pacing)))
    print(f"# {platform.machine()}, python {platform.python_version()}, swmr {swmr.__version__}")
    print(f"# {describe(args.condition, args.busy)}")
    print("| pacing | ready [s] | first [ms] | p50 | p99 | max | first / p50 | step p50 |")
    print("|---|---|---|---|---|---|---|---|")
    for pacing, r in rows:
        label = f"every {pacing:g} ms" if pacing else "back to back"
        print(
            f"| {label} | {r['ready_s']:.2f} | {r['first']:.2f} | {r['p50']:.2f} | "
            f"{r['p99']:.2f} | {r['max']:.2f} | {r['first'] / r['p50']:.2f} | "
            f"{r['solve_p50']:.2f} |"
        )


if __name__ == "__main__":
    main()
