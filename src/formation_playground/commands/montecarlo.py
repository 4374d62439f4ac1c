"""formation-playground montecarlo [--preset NAME | FILE.json] -n N --seed S --out DIR"""

from __future__ import annotations

import argparse
import sys

from . import arguments, study_options

NAME = "montecarlo"
HELP = "N random initial conditions (attitudes uniform on SO(3)): convergence and thrust statistics"


def _range(text: str) -> list[str] | None:
    return None if text.lower() in ("none", "scenario") else study_options.split_list(text)


def add_arguments(p: argparse.ArgumentParser) -> None:
    study_options.add_scenario(p, default_preset="paper-social")
    p.add_argument(
        "-n",
        "--samples",
        type=arguments.integer(1, 10_000_000),
        default=100,
        metavar="N",
        help="default 100",
    )
    p.add_argument(
        "--seed",
        type=arguments.integer(0, 2**63),
        default=0,
        help="default 0; sample k is seeded (seed, k)",
    )
    p.add_argument(
        "--position-radius", type=arguments.non_negative, default=5.0, metavar="M", help="default 5"
    )
    p.add_argument(
        "--velocity-radius",
        type=arguments.non_negative,
        default=2.0,
        metavar="M/S",
        help="default 2",
    )
    p.add_argument(
        "--angular-velocity-radius",
        type=arguments.non_negative,
        default=1.0,
        metavar="RAD/S",
        help="default 1",
    )
    p.add_argument(
        "--attitude",
        choices=["uniform", "reference"],
        default="uniform",
        help="initial attitudes uniform on SO(3) (default) or on the reference",
    )
    p.add_argument("--mass", default="0.5,2", metavar="MIN,MAX", help="kg (default 0.5,2; 'none')")
    p.add_argument(
        "--inertia", default="0.5,2", metavar="MIN,MAX", help="kg m², principal moments ('none')"
    )
    p.add_argument(
        "--baseline",
        choices=["linear"],
        help="also fly every sample with every σ linear (same slope at zero): the contrast",
    )
    p.add_argument(
        "--duration", type=arguments.positive, metavar="T", help="override the duration, s"
    )
    p.add_argument(
        "--output-dt", type=arguments.positive, metavar="DT", help="override the sampling, s"
    )
    p.add_argument("--worst", type=int, default=5, metavar="K", help="worst cases to write")
    p.add_argument("--out", required=True, metavar="DIR", help="results folder (resumable)")
    p.add_argument("--no-figures", action="store_true", help="no histogram PNG")
    study_options.add_executor(p)
    study_options.add_timeout(p)


def run(args: argparse.Namespace) -> int:
    from ..errors import ScenarioError, printable
    from ..study import figures
    from ..study.montecarlo import (
        MonteCarloError,
        MonteCarloSpec,
        run_montecarlo,
        summary_text,
    )

    try:
        spec = MonteCarloSpec.parse(
            {
                "samples": args.samples,
                "seed": args.seed,
                "position_radius": args.position_radius,
                "velocity_radius": args.velocity_radius,
                "angular_velocity_radius": args.angular_velocity_radius,
                "uniform_attitude": args.attitude == "uniform",
                "mass": _range(args.mass),
                "inertia": _range(args.inertia),
                "baseline": args.baseline == "linear",
                "duration": args.duration,
                "output_dt": args.output_dt,
            }
        )
        scenario = study_options.load_scenario(args)
    except (MonteCarloError, ScenarioError, KeyError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.worst < 0:
        print("error: --worst must be 0 or more", file=sys.stderr)
        return 2
    prepared = study_options.output_and_executor(args)
    if prepared is None:
        return 2
    out, executor = prepared
    runs = spec.samples * len(spec.variants())
    print(f"{printable(scenario.name)}: {runs} runs on {executor.description}", file=sys.stderr)
    try:
        mc = run_montecarlo(
            scenario,
            spec,
            out,
            executor,
            worst=args.worst,
            progress=not args.quiet,
            timeout=args.timeout or None,
        )
    except KeyboardInterrupt:
        print(
            f"interrupted: every finished run is kept in {out / 'samples.jsonl'}; "
            "run the same command again to resume",
            file=sys.stderr,
        )
        return 130
    except ValueError as exc:  # a derived scenario that does not validate
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        executor.close()
    r = mc.report
    print(f"{r.computed} runs in {r.seconds:.1f} s, {r.reused} reused from {out}")
    print(summary_text(mc.summary))
    print(f"wrote {out / 'montecarlo.csv'}, {out / 'summary.json'}")
    if mc.worst:
        print(f"worst cases ({len(mc.worst)}), replay with 'formation-playground run FILE.json':")
        for path in mc.worst:
            print(f"  {path}")
    if not args.no_figures:
        print(f"wrote {figures.montecarlo(mc.rows, out / 'histograms.png')}")
    return 0
