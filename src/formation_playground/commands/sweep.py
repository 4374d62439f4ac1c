"""formation-playground sweep [--preset NAME | FILE.json] (--grid GRID.json | axes) --out DIR"""

from __future__ import annotations

import argparse
import sys

from . import arguments, study_options

NAME = "sweep"
HELP = (
    "run a scenario over a grid of α, β, topologies, σ bounds and links (rate, delay, loss, "
    "range); table and trade-off figures"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    study_options.add_scenario(p, default_preset="paper-social")
    g = p.add_argument_group("grid (comma-separated lists; or all of it in --grid)")
    g.add_argument(
        "--grid", metavar="GRID.json", help="the grid as JSON (see the docs, Study tools)"
    )
    g.add_argument("--scale", metavar="LIST", help="multiply every α_i and β_i together by")
    g.add_argument("--alpha-beta", metavar="LIST", help="set α_i = β_i = value")
    g.add_argument("--alpha", metavar="LIST", help="set every α_i (separately from β)")
    g.add_argument("--beta", metavar="LIST", help="set every β_i (separately from α)")
    g.add_argument("--topology", metavar="LIST", help="chain, ring, star, complete, none")
    g.add_argument("--sigma-bound", metavar="LIST", help="bound of every σ, m/s², or 'linear'")
    g.add_argument("--messages", metavar="LIST", help="links: state or position (observer)")
    g.add_argument("--rate", metavar="LIST", help="links: broadcast rate, Hz")
    g.add_argument("--delay", metavar="LIST", help="links: delay, s (needs --rate)")
    g.add_argument("--loss", metavar="LIST", help="links: Bernoulli loss probability")
    g.add_argument("--range", metavar="LIST", help="links: radio range, m (needs --rate)")
    g.add_argument("--hold", choices=("zero_order", "taylor"), help="links: the hold")
    g.add_argument("--seed", type=int, metavar="N", help="links: the packet-loss seed")
    g.add_argument(
        "--duration", type=arguments.positive, metavar="T", help="override the duration, s"
    )
    g.add_argument(
        "--output-dt", type=arguments.positive, metavar="DT", help="override the sampling, s"
    )
    p.add_argument("--out", required=True, metavar="DIR", help="results folder (resumable)")
    p.add_argument("--no-figures", action="store_true", help="write the table only")
    study_options.add_executor(p)
    study_options.add_timeout(p)


AXES = ("scale", "alpha_beta", "alpha", "beta", "topology", "sigma_bound", "messages", "rate",
        "delay", "loss", "range")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from ..errors import ScenarioError, printable, printable_lines
    from ..study import figures
    from ..study.grid import Grid, GridError
    from ..study.sweep import run_sweep, summary

    given = {a: study_options.split_list(getattr(args, a)) for a in AXES}
    given = {a: v for a, v in given.items() if v is not None}
    for name in ("duration", "output_dt", "hold", "seed"):
        if getattr(args, name) is not None:
            given[name] = getattr(args, name)
    try:
        if args.grid:
            if given:
                flags = ", ".join("--" + k.replace("_", "-") for k in given)
                raise GridError(
                    f"--grid: give the grid in the file or as flags, not both ({flags})"
                )
            grid = Grid.from_file(args.grid)
        else:
            grid = Grid.parse(given, source="arguments")
        scenario = study_options.load_scenario(args)
    except (GridError, ScenarioError, KeyError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    prepared = study_options.output_and_executor(args)
    if prepared is None:
        return 2
    out, executor = prepared
    print(f"{printable(scenario.name)}: {grid.size} points on {executor.description}",
          file=sys.stderr)  # fmt: skip
    try:
        sweep = run_sweep(
            scenario, grid, out, executor, progress=not args.quiet, timeout=args.timeout or None
        )
    except KeyboardInterrupt:
        print(
            f"interrupted: every finished run is kept in {out / 'points.jsonl'}; "
            "run the same command again to resume",
            file=sys.stderr,
        )
        return 130
    except GridError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        executor.close()
    r = sweep.report
    print(f"{r.computed} points run in {r.seconds:.1f} s, {r.reused} reused from {out}")
    print(printable_lines(summary(sweep.rows)))  # its reasons come from the results file
    print(f"wrote {sweep.table}")
    if not args.no_figures:
        print(f"wrote {figures.tradeoff(sweep.rows, out / 'tradeoff.png')}")
        print(f"wrote {figures.formation_time(sweep.rows, out / 'formation_time.png')}")
    return 0
