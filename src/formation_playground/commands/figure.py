"""formation-playground figure (paper | baseline | links) --out DIR"""

from __future__ import annotations

import argparse
import sys

from . import arguments, study_options

NAME = "figure"
HELP = (
    "draw the paper's Fig. 1 and Fig. 2 with error curves, the linear-σ baseline, or the paper's "
    "run over lossy and delayed links, as PNG"
)

PAPER_RUNS = (
    ("paper-nonsocial", "fig1-nonsocial.png", "Fig. 1: emphasis on own reference (α = β = 3)"),
    ("paper-social", "fig2-social.png", "Fig. 2: emphasis on formation (α = β = 1/3)"),
)
ERRORS_FILE = "paper-errors.png"
BASELINE_FILE = "baseline-linear.png"
LINKS_FILE = "links.png"
#: The links figure: the paper's two gain settings at 50 Hz (zero-order hold), over these.
LINKS_RATE = 50.0
LINKS_LOSS = (0.0, 0.2, 0.4, 0.6, 0.8, 0.9, 0.95, 0.98)
LINKS_DELAY = (0.0, 0.1, 0.2, 0.5, 0.8, 1.0, 1.25, 1.5, 2.0, 3.0)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "which",
        choices=["paper", "baseline", "links"],
        help="paper: Fig. 1/2 and error curves; baseline: one random start, saturated vs linear "
        "σ; links: formation time, social measure, min thrust against loss and delay",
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

    from ..errors import ScenarioError, format_errors
    from ..scenario.presets import load_preset
    from ..simulation import simulate
    from ..study import figures, variants

    out = study_options.out_folder(args.out)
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
        if args.which == "links":
            return _links(args, out)
        return _baseline(args, out)
    except ValidationError as exc:
        print(f"error: {format_errors(exc, 'arguments')}", file=sys.stderr)
        return 2
    except (ScenarioError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _baseline(args: argparse.Namespace, out: object) -> int:
    from pathlib import Path

    from ..scenario.presets import load_preset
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


def _links(args: argparse.Namespace, out: object) -> int:
    """Two sweeps of paper-social's scenario (α = β = 3 and 1/3) at 50 Hz, over the loss and
    over the delay (each resumable in its own folder), the figure and the table."""
    from pathlib import Path

    from ..scenario.presets import load_preset
    from ..study import figures
    from ..study.executors import InProcess
    from ..study.grid import Grid
    from ..study.sweep import run_sweep

    base, folder = load_preset("paper-social"), Path(str(out))
    run = {"duration": args.duration, "output_dt": args.output_dt}
    run = {k: v for k, v in run.items() if v is not None}
    rows = []
    for axis, values in (("loss", LINKS_LOSS), ("delay", LINKS_DELAY)):
        grid = Grid.parse(
            {"alpha_beta": [3.0, 1 / 3], "rate": [LINKS_RATE], axis: list(values), **run}
        )
        rows += run_sweep(base, grid, folder / f"links-{axis}", InProcess(), progress=False).rows
    print(f"wrote {figures.links(rows, folder / LINKS_FILE)}")
    print(f"{'α = β':>6} {'loss':>5} {'delay s':>8} {'formation s':>12} {'social m':>9} "
          f"{'min f N':>8}")  # fmt: skip
    for r in rows:
        ft = "never" if r["formation_time"] is None else f"{r['formation_time']:.2f}"
        if r["status"] != "ok":
            ft = f"{r['status']} at {r['failure_time']:.2f} s"
        social = "–" if r["social"] is None else f"{r['social']:.4f}"
        thrust = "–" if r["min_thrust"] is None else f"{r['min_thrust']:.3f}"
        loss = "" if r.get("loss") is None else f"{r['loss']:g}"
        delay = "" if r.get("delay") is None else f"{r['delay']:g}"
        print(f"{r['alpha']:>6.3g} {loss:>5} {delay:>8} {ft:>12} {social:>9} {thrust:>8}")
    return 0
