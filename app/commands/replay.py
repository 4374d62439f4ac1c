"""formation-playground replay RESULT.npz --out replay.html"""

from __future__ import annotations

import argparse

from formation_playground.commands import arguments

NAME = "replay"
HELP = "write a standalone HTML 3D replay of a headless run (an npz from 'run --out')"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("result", metavar="RESULT.npz", help="a run saved by 'run --out'")
    p.add_argument("--out", metavar="FILE.html", default="replay.html", help="output file")
    p.add_argument(
        "--fps",
        type=arguments.finite(0.0, 120.0, open_lo=True),
        default=20.0,
        help="frames per simulated second, in (0, 120]",
    )


def run(args: argparse.Namespace) -> int:
    """A bad npz or --out raises (ResultFileError, OutputFileError): cli.main says why, exit 2;
    the HTML is written atomically, so a failure leaves no file behind."""
    from formation_playground import files
    from formation_playground.errors import printable

    out = files.check_output(args.out)
    from ..scene.replay import load_run, replay_html

    scenario, arrays = load_run(args.result)
    html = replay_html(scenario, arrays, fps=args.fps)
    files.write_bytes(out, html.encode())
    name = printable(scenario.name)  # from the npz: no escape sequence reaches the terminal
    print(f"wrote {out} ({len(html) / 1e6:.1f} MB, {name}, {len(arrays['t'])} samples)")
    return 0
