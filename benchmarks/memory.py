"""Peak resident memory of ``swmr plan`` on a straight line of 3,000 and 30,000 steps.

Run: python benchmarks/memory.py [--steps 3000 30000] [--format csv json] [--source DIR]

Each run is a fresh ``swmr plan`` process; its peak RSS is the kernel's ``ru_maxrss`` for that
child (``os.wait4``), so nothing of this script is counted. ``--source DIR`` runs the package
found in DIR (e.g. a ``git worktree`` of an older commit) instead of the installed one.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The CLI's entry point, run the same way for every version of the package.
ENTRY = "import sys; from swmr_cli.cli import main; sys.argv[0] = 'swmr'; main()"
SPEED = 0.5  # m/s along the line


def run(args: list[str], source: Path | None) -> tuple[int, float]:
    """Run ``swmr ARGS`` in a child process: (exit code, peak RSS [MB])."""
    env = dict(os.environ)
    if source is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(source), env.get("PYTHONPATH", "")])
    proc = subprocess.Popen(
        [sys.executable, "-c", ENTRY, *args],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    assert proc.stderr is not None
    err = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    written = "-o" not in args or Path(args[args.index("-o") + 1]).exists()
    if proc.returncode not in (0, 1) or b"Traceback" in err or not written:
        sys.exit(
            f"swmr {' '.join(args)} failed (exit {proc.returncode}, output written: {written}):"
            f"\n{err.decode(errors='replace')}"
        )
    return proc.returncode, usage.ru_maxrss / 1024.0  # Linux reports KiB


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, nargs="+", default=[3000, 30000])
    ap.add_argument("--format", nargs="+", default=["csv", "json"], choices=["csv", "json"])
    ap.add_argument("--layout", type=Path, default=ROOT / "layouts" / "imoro.toml")
    ap.add_argument("--source", type=Path, default=None, help="Package folder to run instead.")
    a = ap.parse_args()
    print(f"# {platform.machine()}, python {platform.python_version()}, layout {a.layout.name}")
    print(f"# swmr ref line --duration STEPS/100 --length {SPEED}*duration; swmr plan -q")
    peaks: dict[tuple[str, int], float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for steps in a.steps:
            duration = steps / 100.0  # the layouts' tau is 0.01 s
            ref = Path(tmp) / f"line{steps}.csv"
            run(
                [
                    "ref",
                    "line",
                    "-o",
                    str(ref),
                    "--duration",
                    repr(duration),
                    "--length",
                    repr(SPEED * duration),
                ],
                a.source,
            )
            for fmt in a.format:
                plan = Path(tmp) / f"plan{steps}.{fmt}"
                code, peak = run(
                    ["plan", str(a.layout), "--ref", str(ref), "-o", str(plan), "-q"], a.source
                )
                size = plan.stat().st_size / 1e6
                peaks[(fmt, steps)] = peak
                print(
                    f"{fmt:4s} {steps:7d} steps: peak RSS {peak:7.1f} MB  "
                    f"(plan {size:.1f} MB, exit {code})",
                    flush=True,
                )
                plan.unlink()
    for fmt in a.format:
        sizes = sorted(s for f, s in peaks if f == fmt)
        if len(sizes) >= 2:
            lo, hi = sizes[0], sizes[-1]
            diff = peaks[(fmt, hi)] - peaks[(fmt, lo)]
            print(f"{fmt}: {hi} steps minus {lo} steps: {diff:+.1f} MB")


if __name__ == "__main__":
    main()
