"""How long each test tier takes, and what dominates it.

    python benchmarks/suite_times.py [--tier fast|rest|all] [--top 8]

Runs the suite's tiers one after the other, as a developer would (a warm numba cache is
assumed: run the tests once first), and prints each tier's wall time, test count and its
slowest tests. Tiers:
  fast  pytest -m "not slow and not browser" -n 2   (after each change; issue 10 asks <= 60 s)
  rest  pytest -m "slow or browser"            (load test, real-browser tests, long flights)
  all   both, i.e. what CI runs                (issue 10 asks <= 4 min of tests)
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
TIERS = {"fast": "not slow and not browser", "rest": "slow or browser"}
#: Extra options per tier, as the README runs them (the fast tier on two processes).
OPTIONS = {"fast": ["-n", "2"], "rest": []}


def run(marker: str, top: int, options: list[str]) -> tuple[float, str, list[str]]:
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", marker,
               f"--durations={top}", "--durations-min=0.5", *options]  # fmt: skip
    start = time.monotonic()
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, check=False)
    wall = time.monotonic() - start
    lines = done.stdout.splitlines()
    summary = next((ln for ln in reversed(lines) if re.search(r"\d+ (passed|failed)", ln)), "?")
    slowest = [ln for ln in lines if re.match(r"\s*\d+\.\d+s (call|setup|teardown)", ln)]
    if done.returncode != 0:
        print(done.stdout[-3000:], file=sys.stderr)
    return wall, summary.strip("= "), slowest[:top]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tier", choices=["fast", "rest", "all"], default="all")
    parser.add_argument("--top", type=int, default=8)
    args = parser.parse_args()
    tiers = ["fast", "rest"] if args.tier == "all" else [args.tier]
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores, "
          f"python {sys.version.split()[0]}")  # fmt: skip
    total = 0.0
    for tier in tiers:
        wall, summary, slowest = run(TIERS[tier], args.top, OPTIONS[tier])
        total += wall
        print(f'\n{tier:>5}: {wall:6.1f} s wall  ({summary})  -m "{TIERS[tier]}"')
        for line in slowest:
            print(f"       {line.strip()}")
    if len(tiers) > 1:
        print(f"\n  all: {total:6.1f} s wall")


if __name__ == "__main__":
    main()
