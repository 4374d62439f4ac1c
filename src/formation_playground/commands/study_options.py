"""Command-line options shared by the study commands (figure, sweep, montecarlo).

Kept free of heavy imports: the CLI imports every command module at start-up.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from . import arguments

if TYPE_CHECKING:
    from ..scenario.scenario import Scenario
    from ..study.executors import Executor


def add_scenario(p: argparse.ArgumentParser, default_preset: str) -> None:
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--preset", metavar="NAME", help=f"a built-in scenario (default: {default_preset})"
    )
    src.add_argument("file", nargs="?", metavar="FILE.json", help="a scenario file")
    p.set_defaults(default_preset=default_preset)


def add_executor(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on an existing Dask distributed cluster, e.g. tcp://10.0.0.5:8786 "
        "(its workers need formation-playground installed)",
    )
    p.add_argument(
        "--workers", type=int, metavar="N", help="local processes (default: CPU count; 1: serial)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress line")


def add_timeout(p: argparse.ArgumentParser) -> None:
    from ..study import DEFAULT_TIMEOUT

    p.add_argument(
        "--timeout",
        type=arguments.non_negative,
        default=DEFAULT_TIMEOUT,
        metavar="S",
        help=f"wall-time limit of one run, s (default {DEFAULT_TIMEOUT:g}; 0: none); a run that "
        "stalls is recorded as 'timeout'",
    )


def load_scenario(args: argparse.Namespace) -> Scenario:
    """The scenario named by --preset or FILE (raises ScenarioError, KeyError or OSError)."""
    from ..scenario.presets import load_preset
    from ..scenario.scenario import Scenario

    if args.file:
        return Scenario.from_file(args.file)
    return load_preset(args.preset or args.default_preset)


def executor(args: argparse.Namespace) -> Executor:
    """Dask with --scheduler, local processes otherwise (raises RuntimeError/ValueError)."""
    from ..study.executors import make_executor

    return make_executor(args.scheduler, args.workers)


def out_folder(path: str) -> Path | None:
    """The output folder (created if its parent exists); None and a message if impossible."""
    from .. import files

    out = Path(path)
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        print(f"error: --out: {out} exists and is not a folder", file=sys.stderr)
        return None
    if not out.parent.exists():
        print(f"error: --out: folder {out.parent} does not exist", file=sys.stderr)
        return None
    try:
        out.mkdir(exist_ok=True)
        files.check_output(out / "points.jsonl", "--out")  # writable, before any run
    except OSError as exc:
        print(f"error: --out: cannot create {out}: {exc.strerror or exc}", file=sys.stderr)
        return None
    except files.OutputFileError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None
    return out


def output_and_executor(args: argparse.Namespace) -> tuple[Path, Executor] | None:
    """Check --timeout, make the --out folder and the executor; None (after printing the
    reason) if any of them is impossible. Shared by sweep and montecarlo."""
    if args.timeout < 0:
        print("error: --timeout must be 0 (no limit) or more", file=sys.stderr)
        return None
    out = out_folder(args.out)
    if out is None:
        return None
    try:
        return out, executor(args)
    except (RuntimeError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None


def split_list(text: str | None) -> list[str] | None:
    """'1,2, 3' -> ['1', '2', '3'] (pydantic then checks the types and names the field)."""
    if text is None:
        return None
    return [part.strip() for part in text.split(",") if part.strip()]
