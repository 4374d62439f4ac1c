"""What the playground's server guard does with tabs that misbehave, measured.

    python benchmarks/server_guard.py

On one Playground of paper-social (devtools/hostile_clients.py's tabs):

- a tab that floods GUI messages for 10 s (connecting again when closed): another tab's frame
  rate before and during the flood, the slowest answer of /_status.json meanwhile, how long
  the flooder's first connection lasted and how it was closed, and how many of its slider
  values were applied a second;
- a tab that stops reading: seconds until it is dropped and its session freed, with a small
  receive buffer (4 kB) and with the system's own.
"""

from __future__ import annotations

import argparse

import _devtools  # noqa: F401  (devtools/ on sys.path)
from hostile_clients import measure_flood, measure_silent_drop

from formation_playground import load_preset
from formation_playground.app.server.playground import Playground


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--flood-s", type=float, default=10.0, help="how long the flooder floods")
    args = p.parse_args()
    pg = Playground(load_preset("paper-social"), port=0)
    try:
        f = measure_flood(pg, flood_s=args.flood_s)
        first = f.connections[0]
        span = f.applied[-1] - f.applied[0] if len(f.applied) > 1 else float("nan")
        print(f"flood of {args.flood_s:g} s ({sum(c['sent'] for c in f.connections)} messages "
              f"over {len(f.connections)} connections):")  # fmt: skip
        print(f"  other tab: {f.baseline_hz:.1f} messages/s before, {f.flood_hz:.1f} during "
              f"({100 * f.flood_hz / f.baseline_hz:.0f} %)")  # fmt: skip
        print(f"  /_status.json: slowest answer {1e3 * max(f.status_s):.0f} ms")
        print(f"  flooder's first connection: {first['s']:.1f} s, {first['sent']} messages, "
              f"closed {first['code']} ({first['reason']})")  # fmt: skip
        print(f"  its slider values applied: {(len(f.applied) - 1) / span:.1f} a second")
        for rcvbuf in (4096, None):
            seconds = measure_silent_drop(pg, rcvbuf)
            size = "the system's receive buffer" if rcvbuf is None else f"a {rcvbuf} B buffer"
            print(f"a tab that stops reading, {size}: dropped after {seconds:.1f} s")
    finally:
        pg.close()


if __name__ == "__main__":
    main()
