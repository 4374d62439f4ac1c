"""formation-playground run (--preset NAME | FILE.json) [--duration T] [--out FILE.npz]"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "run"
HELP = "run a scenario headless, print its metrics and optionally write an npz"


def add_arguments(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--preset", metavar="NAME", help="a built-in scenario (see 'presets')")
    src.add_argument("file", nargs="?", metavar="FILE.json", help="a scenario file")
    p.add_argument("--duration", type=float, metavar="T", help="override the duration, s")
    p.add_argument("--method", choices=["rk4", "dop853"], help="override the integrator")
    p.add_argument("--out", metavar="FILE.npz", help="write every array and the scenario here")
    p.add_argument("--quiet", action="store_true", help="no progress line")


def run(args: argparse.Namespace) -> int:
    from ..closed_loop import DivergenceError
    from ..guarantee import warnings_for
    from ..presets import load_preset
    from ..progress import Progress
    from ..scenario import Scenario, ScenarioError
    from ..simulation import simulate

    out = Path(args.out) if args.out else None
    if out is not None and not out.parent.exists():
        print(f"error: --out: folder {out.parent} does not exist", file=sys.stderr)
        return 2
    try:
        scenario = load_preset(args.preset) if args.preset else Scenario.from_file(args.file)
        changes = {}
        if args.duration is not None:
            changes["duration"] = args.duration
        if args.method is not None:
            changes["integrator"] = {**scenario.integrator.model_dump(), "method": args.method}
        if changes:
            scenario = Scenario.model_validate({**scenario.model_dump(), **changes})
    except (ScenarioError, KeyError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # pydantic ValidationError of an override
        from ..scenario import format_errors

        print(f"error: {format_errors(exc, 'arguments')}", file=sys.stderr)  # type: ignore[arg-type]
        return 2
    for warning in warnings_for(scenario):
        print(f"warning: Proposition 15 does not apply: {warning}", file=sys.stderr)
    progress = None if args.quiet else Progress(scenario.duration, f"{scenario.name}")
    try:
        result = simulate(scenario, progress=None if progress is None else lambda t, _: progress(t))
    except DivergenceError as exc:
        print(f"error: {exc}", file=sys.stderr)
        print("no output was written", file=sys.stderr)
        return 3
    print(
        f"{scenario.name}: {scenario.n} UAVs, {scenario.duration:g} s, "
        f"{scenario.integrator.method}, {result.stats}"
    )
    print(result.metrics.table())
    if out is not None:
        result.save(out)
        print(f"wrote {out}")
    return 0
