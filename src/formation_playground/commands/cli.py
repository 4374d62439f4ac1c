"""The ``formation-playground`` command.

Each sub-command is a module in ``formation_playground.commands`` with ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``. Modules keep heavy imports inside ``run`` so
that ``formation-playground run`` starts fast.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from .. import commands


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="formation-playground",
        description="Decentralised formation control of distinct quadrotors on SO(3). "
        "Exit codes: 0 ok, 2 bad input, 3 a diverging run, 1 a bug.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        if not hasattr(module, "NAME"):  # a helper of the commands, not one of them
            continue
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        p.add_argument(
            "--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS
        )
        module.add_arguments(p)
        p.set_defaults(handler=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; every failure ends here as one message and an exit code (errors.py)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # a bad flag (argparse printed why: exit 2) or --help (exit 0)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return int(args.handler(args) or 0)
    except BaseException as exc:
        if isinstance(exc, SystemExit | GeneratorExit):
            raise
        from ..errors import exit_code

        return exit_code(exc, debug=getattr(args, "debug", False))


if __name__ == "__main__":
    sys.exit(main())
