"""The ``formation-playground`` command.

Each sub-command is a module with ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``: the headless ones in ``formation_playground.commands``, and those of
other layers (the playground's ``serve`` and ``replay``, in ``formation_playground.app``)
registered as entry points of the group ``formation_playground.commands`` (pyproject.toml), so
that the core never imports the app. Modules keep heavy imports inside ``run`` so that
``formation-playground run`` starts fast.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
from importlib.metadata import entry_points
from types import ModuleType

from .. import commands

#: The entry-point group other layers add their commands to.
GROUP = "formation_playground.commands"


def command_modules() -> list[ModuleType]:
    """Every sub-command's module: this package's, then the registered ones, by name."""
    found = [
        importlib.import_module(f"{commands.__name__}.{info.name}")
        for info in pkgutil.iter_modules(commands.__path__)
    ]
    found += [entry.load() for entry in entry_points(group=GROUP)]
    by_name = {m.NAME: m for m in found if hasattr(m, "NAME")}  # the rest are the commands' helpers
    return [by_name[name] for name in sorted(by_name)]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="formation-playground",
        description="Decentralised formation control of distinct quadrotors on SO(3). "
        "Exit codes: 0 ok, 2 bad input, 3 a diverging run, 4 an expectation failed (check), "
        "130 interrupted, 1 a bug.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in command_modules():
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
