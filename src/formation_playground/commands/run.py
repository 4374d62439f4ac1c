"""formation-playground run (--preset NAME | FILE.json) [--duration T] [--out FILE.npz]"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from . import arguments

if TYPE_CHECKING:
    from pathlib import Path

    from ..results.result import Result

NAME = "run"
HELP = "run a scenario headless, print its metrics and optionally write an npz"


def add_limits(p: argparse.ArgumentParser) -> None:
    """--max-output-gb and --max-steps: the limits of one run (scenario/budget.py)."""
    p.add_argument(
        "--max-output-gb",
        type=arguments.positive,
        metavar="GB",
        help="refuse runs whose results need more memory, with messages over links their "
        "events and inbox too (default 2 GiB, or FORMATION_PLAYGROUND_MAX_OUTPUT_GB)",
    )
    p.add_argument(
        "--max-steps",
        type=arguments.integer(1, 10**12),
        metavar="N",
        help="refuse runs that need more integrator steps, every step between message "
        "events counted (default 2e7)",
    )


def limits(args: argparse.Namespace) -> dict[str, int | None]:
    gb = getattr(args, "max_output_gb", None)
    return {
        "max_output_bytes": None if gb is None else int(gb * 2**30),
        "max_steps": getattr(args, "max_steps", None),
    }


def add_arguments(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--preset", metavar="NAME", help="a built-in scenario (see 'presets')")
    src.add_argument("file", nargs="?", metavar="FILE.json", help="a scenario file")
    p.add_argument(
        "--duration", type=arguments.positive, metavar="T", help="override the duration, s"
    )
    p.add_argument("--method", choices=["rk4", "dop853"], help="override the integrator")
    p.add_argument("--out", metavar="FILE.npz", help="write every array and the scenario here")
    p.add_argument(
        "--json",
        metavar="FILE",
        help="write the run's summary and metrics as JSON here ('-': stdout, and the table goes "
        "to stderr); the schema is in the docs, Checks in CI",
    )
    p.add_argument("--quiet", action="store_true", help="no progress line")
    add_limits(p)


def run(args: argparse.Namespace) -> int:
    """Bad input raises (ScenarioError, OutputFileError, ...): cli.main reports it, exit 2."""
    from .. import files
    from ..errors import printable
    from ..progress import Progress
    from ..scenario.budget import check_limits
    from ..scenario.guarantee import warnings_for
    from ..scenario.presets import load_preset
    from ..scenario.scenario import Scenario
    from ..simulation import simulate

    out = files.check_output(args.out) if args.out else None
    json_out = None if args.json in (None, "-") else files.check_output(args.json, "--json")
    human = sys.stderr if args.json == "-" else sys.stdout
    scenario = load_preset(args.preset) if args.preset else Scenario.from_file(args.file)
    changes = {}
    if args.duration is not None:
        changes["duration"] = args.duration
    if args.method is not None:
        changes["integrator"] = {**scenario.integrator.model_dump(), "method": args.method}
    if changes:
        scenario = Scenario.from_data({**scenario.model_dump(), **changes}, "arguments")
    check_limits(scenario, **limits(args))  # before the warnings: a refused run says only why
    for warning in warnings_for(scenario):
        print(f"warning: Proposition 15 does not apply: {printable(warning)}", file=sys.stderr)
    progress = None if args.quiet else Progress(scenario.duration, scenario.name)
    report = None if progress is None else (lambda t, _: progress(t))
    result = simulate(scenario, progress=report, **limits(args))
    print(
        f"{printable(scenario.name)}: {scenario.n} UAVs, {scenario.duration:g} s, "
        f"{scenario.integrator.method}, {result.stats}",
        file=human,
    )
    print(result.metrics.table(), file=human)
    if out is not None:
        result.save(out)
        print(f"wrote {out}", file=human)
    if args.json is not None:
        document = summary_json(result, out)
        if json_out is None:
            print(document)
        else:
            files.write_bytes(json_out, document.encode(), "--json")
            print(f"wrote {json_out}", file=human)
    return 0


#: The ``schema`` value of ``run --json`` (a new number whenever a field changes meaning).
SUMMARY_SCHEMA = "formation-playground/run/1"


def summary_json(result: Result, out: Path | None) -> str:
    """The run's summary: what ran, how, its metrics, and its checks if it has an expect."""
    import json

    from ..scenario.expect import evaluate

    scenario = result.scenario
    document = {
        "schema": SUMMARY_SCHEMA,
        "scenario": scenario.name,
        "n": scenario.n,
        "duration": scenario.duration,
        "method": scenario.integrator.method,
        "samples": len(result.t),
        "stats": result.stats,
        "metrics": result.metrics.to_dict(),
        "out": None if out is None else str(out),
    }
    if scenario.expect is not None:
        checks = evaluate(scenario.expect, result.metrics)
        document["checks"] = [c.to_dict() for c in checks]
    return json.dumps(document, indent=2)
