"""The benchmarks' emulator of a busy robot computer leaves nothing running behind it."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(
    not (sys.platform.startswith("linux") and shutil.which("taskset")),
    reason="the contend condition needs Linux and taskset",
)

#: A benchmark under ``contend`` that says it is ready, then waits to be stopped.
_BENCH = f"""
import sys, time
sys.path.insert(0, {str(ROOT / "benchmarks")!r})
from emulate import condition
with condition("contend", busy=1):
    print("ready", flush=True)
    time.sleep(600)
"""


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        # the command may hold spaces and parentheses: the fields follow the last ")"
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _gone_within(pids: list[int], seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if not any(_alive(p) for p in pids):
            return True
        time.sleep(0.05)
    return not any(_alive(p) for p in pids)


@pytest.mark.parametrize("how", [signal.SIGTERM, signal.SIGKILL])
def test_the_busy_process_does_not_outlive_a_stopped_benchmark(how: signal.Signals) -> None:
    bench = subprocess.Popen(
        [sys.executable, "-c", _BENCH], stdout=subprocess.PIPE, text=True, cwd=ROOT
    )
    busy: list[int] = []
    try:
        assert bench.stdout is not None and bench.stdout.readline().strip() == "ready"
        busy = _children(bench.pid)
        assert busy, "the contend condition started no busy process"
        assert all(_alive(p) for p in busy)
        bench.send_signal(how)
        code = bench.wait(timeout=60)
        # SIGTERM leaves through the clean-up (exit 143); SIGKILL leaves no chance to
        assert code == (143 if how == signal.SIGTERM else -signal.SIGKILL)
        assert _gone_within(busy, 30.0), f"busy processes {busy} outlived the benchmark"
    finally:
        bench.kill()
        for p in busy:
            if _alive(p):
                os.kill(p, signal.SIGKILL)
