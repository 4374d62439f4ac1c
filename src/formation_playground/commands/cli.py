"""The ``formation-playground`` command.

Each sub-command is a module with ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``: the headless ones in ``formation_playground.commands``, and those of
other layers (the playground's ``serve`` and ``replay``, in ``formation_playground.app``)
registered as entry points of the group ``formation_playground.commands`` (pyproject.toml), so
that the core never imports the app. Modules keep heavy imports inside ``run`` so that
``formation-playground run`` starts fast.
"""

from __future__ import annotations

import _thread
import argparse
import atexit
import importlib
import os
import pkgutil
import signal
import sys
import threading
from collections.abc import Callable
from importlib.metadata import entry_points
from types import ModuleType
from typing import Any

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
    """Run one command; every failure ends here as one message and an exit code (errors.py),
    Ctrl-C included, from the moment the command's modules are being imported."""
    return _run(argv, ends_process=False)


def _run(argv: list[str] | None, ends_process: bool) -> int:
    """:func:`main`; where the process ends with the command (``ends_process``), a Ctrl-C
    after the command has begun to stop is ignored rather than handed back to Python's
    handler, which would end the process by SIGINT instead of exit 130."""
    debug = False
    interrupt = _Interrupt(sys.unraisablehook)
    sys.unraisablehook = interrupt.hook
    signalled = interrupt.watch_sigint()
    try:
        try:
            args = build_parser().parse_args(argv)
        except SystemExit as exc:  # a bad flag (argparse printed why: exit 2) or --help (exit 0)
            return exc.code if isinstance(exc.code, int) else 2
        debug = getattr(args, "debug", False)
        return int(args.handler(args) or 0)
    except BaseException as exc:
        if isinstance(exc, SystemExit | GeneratorExit):
            raise
        interrupt.over = True
        from ..errors import exit_code

        if interrupt.signalled and not isinstance(exc, KeyboardInterrupt):
            # what a Ctrl-C broke on its way out (numba's half-built library, for one): the
            # user stopped the command, and that is what is reported
            exc = KeyboardInterrupt()
        return exit_code(exc, debug=debug)
    finally:
        interrupt.over = True
        sys.unraisablehook = interrupt.previous
        if signalled is not None and not ends_process:
            signal.signal(signal.SIGINT, signalled)


class _Interrupt:
    """An unraisable-exception hook that hands a Ctrl-C back to the command, once. A
    KeyboardInterrupt raised while Python code runs as a callback of C code (llvmlite's, as
    numba loads or compiles the maths) cannot propagate: Python prints it as "Exception
    ignored" and the command would go on. The hook raises it again in the main thread, once
    the callback is over, unless the command is already stopping or has returned."""

    #: Times it raises it again (each time the first may land in a callback too), and after
    #: how long (s): from another thread, so that the callback is over by then.
    TRIES, AFTER = 10, 0.05

    def __init__(self, previous: Callable[[Any], object]) -> None:
        self.previous, self.over, self.tries = previous, False, 0
        #: A SIGINT has arrived: an error raised after it is one of its consequences.
        self.signalled = False

    def watch_sigint(self) -> Any:
        """Note each SIGINT, then raise KeyboardInterrupt as Python's own handler does; return
        the handler it replaced (None where it left it: SIGINT ignored, or not the main
        thread, where handlers cannot be set)."""
        if threading.current_thread() is not threading.main_thread():
            return None
        previous = signal.getsignal(signal.SIGINT)
        if previous is not signal.default_int_handler:
            return None
        signal.signal(signal.SIGINT, self._on_sigint)
        return previous

    def _on_sigint(self, signum: int, frame: object) -> None:
        if self.over:  # stopping already (or stopped): its message and exit code stand
            return
        self.signalled = True
        raise KeyboardInterrupt

    def hook(self, unraisable: Any) -> object:
        if not isinstance(unraisable.exc_value, KeyboardInterrupt):
            return self.previous(unraisable)
        if not self.over and self.tries < self.TRIES:
            self.tries += 1
            timer = threading.Timer(self.AFTER, self._again)
            timer.daemon = True
            timer.start()
        return None

    def _again(self) -> None:
        if not self.over:
            _thread.interrupt_main()


def console() -> None:
    """The ``formation-playground`` command: :func:`main`, then exit with its code."""
    atexit.register(_exit_status_stands)  # the first registered runs last
    code = _run(None, ends_process=True)
    _exit_status.append(code)
    if _without_shutdown.is_set():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


#: errors.EXIT_INTERRUPTED, without importing errors' pydantic before the command needs it.
EXIT_INTERRUPTED = 130

#: The console command's exit code, once it has one.
_exit_status: list[int] = []


def _exit_status_stands() -> None:
    """The last exit handler: an interrupted command ends with exit 130. CPython marks a
    KeyboardInterrupt that left code run by ``exec`` of a string (dataclasses build their
    methods so, as a module imports) as never caught, and after its shutdown would end the
    process by SIGINT, though the command caught it and reported it."""
    if _exit_status == [EXIT_INTERRUPTED]:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(EXIT_INTERRUPTED)


#: Set by a command whose process must end without Python's shutdown (see below).
_without_shutdown = threading.Event()


def exit_without_shutdown() -> None:
    """End the command's process with ``os._exit`` once it returns (as the console command;
    a call of :func:`main` from Python returns as usual). For a command that leaves threads
    of its own running in compiled code once it has stopped them as far as it can (serve's:
    pydantic, numba): Python would end them at exit from inside C code, which aborts."""
    _without_shutdown.set()
