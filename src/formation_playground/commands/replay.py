"""formation-playground replay RESULT.npz --out replay.html"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .. import arguments

NAME = "replay"
HELP = "write a standalone HTML 3D replay of a headless run (an npz from 'run --out')"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("result", metavar="RESULT.npz", help="a run saved by 'run --out'")
    p.add_argument("--out", metavar="FILE.html", default="replay.html", help="output file")
    p.add_argument(
        "--fps",
        type=arguments.finite(0.0, 120.0, open_lo=True),
        default=20.0,
        help="frames per simulated second",
    )


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if not out.parent.exists():
        print(f"error: --out: folder {out.parent} does not exist", file=sys.stderr)
        return 2
    if not 0 < args.fps <= 120:
        print("error: --fps must be in (0, 120]", file=sys.stderr)
        return 2
    from ..app.replay import load_run, replay_html

    try:
        scenario, arrays = load_run(args.result)
    except (OSError, ValueError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    html = replay_html(scenario, arrays, fps=args.fps)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(html)
    tmp.replace(out)
    print(f"wrote {out} ({len(html) / 1e6:.1f} MB, {scenario.name}, {len(arrays['t'])} samples)")
    return 0
