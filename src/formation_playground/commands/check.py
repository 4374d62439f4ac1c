"""formation-playground check FILE... [--json FILE|-] [--junit FILE] [--workers N|--scheduler A]"""

from __future__ import annotations

import argparse
import sys

from . import study_options

NAME = "check"
HELP = (
    "run scenario files and check their 'expect' sections; exit 0 all met, 4 an expectation "
    "failed, 3 an unexpected divergence, 2 bad input"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", metavar="FILE.json", help="scenario files to check")
    p.add_argument("--json", metavar="FILE", help="write the reports as JSON here ('-': stdout)")
    p.add_argument("--junit", metavar="FILE", help="write the reports as JUnit XML here")
    study_options.add_executor(p)


def run(args: argparse.Namespace) -> int:
    from .. import files
    from ..progress import Progress
    from ..study.check_report import (
        FileReport,
        check_text,
        exit_code,
        summary,
        table,
        to_json,
        to_junit,
    )
    from ..study.executors import InProcess, make_executor

    # Every output target is checked before any run, so a typo costs nothing.
    json_out = None if args.json in (None, "-") else files.check_output(args.json, "--json")
    junit_out = None if args.junit is None else files.check_output(args.junit, "--junit")
    # Files that cannot be read are bad input of their own; the others are sent as text, so
    # that a Dask worker on another machine needs no access to this file system.
    tasks, unreadable = [], {}
    for name in args.files:
        try:
            tasks.append((name, files.read_text(name)))
        except files.InputFileError as exc:
            unreadable[name] = str(exc)
    workers = args.workers if args.workers is not None else min(len(tasks), 2)
    executor = InProcess() if not args.scheduler and workers <= 1 else make_executor(
        args.scheduler, workers
    )  # fmt: skip
    human = sys.stderr if args.json == "-" else sys.stdout
    progress = None if args.quiet or len(tasks) < 2 else Progress(len(tasks), "check", "files")
    reports = {}
    try:
        for report in executor.imap_unordered(check_text, tasks):
            reports[report.file] = report
            if progress is not None:
                progress(len(reports))
    finally:
        executor.close()
    for name, reason in unreadable.items():
        reports[name] = FileReport(file=name, outcome="bad input", error=reason)
    ordered = [reports[name] for name in args.files]
    for report in ordered:
        print(table(report), file=human)
    print(summary(ordered), file=human)
    document = to_json(ordered)
    if args.json == "-":
        print(document)
    elif json_out is not None:
        files.write_bytes(json_out, document.encode(), "--json")
    if junit_out is not None:
        files.write_bytes(junit_out, to_junit(ordered), "--junit")
    return exit_code(ordered)
