"""How long each test tier takes, and what dominates it.

    python benchmarks/suite_times.py [--tier fast|whole|both] [--top 8]

Runs the README's test commands one after the other, as a developer would (a warm numba cache
is assumed: run the tests once first), and prints each one's wall time, test count and its
slowest tests. Tiers:
  fast   pytest -m "not slow and not browser" -n 2   (after each change: about a minute)
  whole  pytest -n 2                                  (what CI runs)
Under -n 2 the tests marked ``alone`` (they measure rates) run while no other test does, so a
time here is not the sum of the tests' durations.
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
#: pytest's options per tier, as the README runs them.
TIERS = {"fast": ["-m", "not slow and not browser", "-n", "2"], "whole": ["-n", "2"]}


def run(options: list[str], top: int) -> tuple[float, str, list[str]]:
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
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
    parser.add_argument("--tier", choices=["fast", "whole", "both"], default="both")
    parser.add_argument("--top", type=int, default=8)
    args = parser.parse_args()
    tiers = list(TIERS) if args.tier == "both" else [args.tier]
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores, "
          f"python {sys.version.split()[0]}")  # fmt: skip
    for tier in tiers:
        wall, summary, slowest = run(TIERS[tier], args.top)
        print(f"\n{tier:>5}: {wall:6.1f} s wall  ({summary})  pytest {' '.join(TIERS[tier])}")
        for line in slowest:
            print(f"       {line.strip()}")


if __name__ == "__main__":
    main()
