"""formation-playground figure (paper | baseline) --out DIR"""

from __future__ import annotations

import argparse
import sys

from .. import arguments
from ..study import options

NAME = "figure"
HELP = "draw the paper's Fig. 1 and Fig. 2 with error curves, or the linear-σ baseline, as PNG"

PAPER_RUNS = (
    ("paper-nonsocial", "fig1-nonsocial.png", "Fig. 1: emphasis on own reference (α = β = 3)"),
    ("paper-social", "fig2-social.png", "Fig. 2: emphasis on formation (α = β = 1/3)"),
)
ERRORS_FILE = "paper-errors.png"
BASELINE_FILE = "baseline-linear.png"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "which",
        choices=["paper", "baseline"],
        help="paper: Fig. 1/2 and error curves; baseline: one random start, saturated vs linear σ",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the PNG files")
    p.add_argument(
        "--duration", type=arguments.positive, metavar="T", help="override the duration, s"
    )
    p.add_argument(
        "--output-dt", type=arguments.positive, metavar="DT", help="override the sampling, s"
    )
    g = p.add_argument_group("baseline")
    g.add_argument("--preset", default="paper-social", metavar="NAME", help="base scenario")
    g.add_argument("--seed", type=int, default=0, help="Monte Carlo seed of the start")
    g.add_argument("--sample", type=int, default=0, help="Monte Carlo sample index of the start")
    g.add_argument("--position-radius", type=arguments.non_negative, default=8.0, metavar="M")
    g.add_argument("--velocity-radius", type=arguments.non_negative, default=4.0, metavar="M/S")


def run(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from ..presets import load_preset
    from ..scenario import ScenarioError, format_errors
    from ..simulation import simulate
    from ..study import figures, variants

    out = options.out_folder(args.out)
    if out is None:
        return 2
    overrides = variants.set_run(args.duration, args.output_dt)
    try:
        if args.which == "paper":
            results = {}
            for preset, filename, title in PAPER_RUNS:
                scenario = variants.derive(load_preset(preset), overrides)
                result = simulate(scenario)
                results[title.split(":")[0] + f" ({preset})"] = result
                print(f"wrote {figures.trajectories(result, title, out / filename)}")
            print(f"wrote {figures.error_curves(results, out / ERRORS_FILE)}")
            return 0
        return _baseline(args, out)
    except ValidationError as exc:
        print(f"error: {format_errors(exc, 'arguments')}", file=sys.stderr)
        return 2
    except (ScenarioError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _baseline(args: argparse.Namespace, out: object) -> int:
    from pathlib import Path

    from ..presets import load_preset
    from ..study import baseline, figures
    from ..study.montecarlo import MonteCarloSpec, sample_scenario

    spec = MonteCarloSpec(
        samples=args.sample + 1,
        seed=args.seed,
        position_radius=args.position_radius,
        velocity_radius=args.velocity_radius,
        duration=args.duration,
        output_dt=args.output_dt,
    )
    base = load_preset(args.preset)
    traces = [
        baseline.trace(sample_scenario(base, spec, args.sample, "design"), "saturated σ (design)"),
        baseline.trace(sample_scenario(base, spec, args.sample, "linear"), "linear σ (baseline)"),
    ]
    title = (
        f"{args.preset}, Monte Carlo start {args.sample} of seed {args.seed}: "
        "same start, same slope at zero"
    )
    print(f"wrote {figures.baseline(traces, title, Path(str(out)) / BASELINE_FILE)}")
    for tr in traces:
        print(f"  {tr.label}: " + (str(tr.failure) if tr.failure else "flew to the end"))
    return 0
