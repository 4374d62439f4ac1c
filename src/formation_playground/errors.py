"""The one error path of the CLI: which exceptions are bad input (exit 2), a diverging run
(exit 3) or a bug (exit 1, one line asking for a report; the traceback only with --debug)."""

from __future__ import annotations

import sys
import traceback

EXIT_OK, EXIT_BUG, EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class UsageError(ValueError):
    """A command-line value that makes no sense (the message names the flag)."""


class OutputTooLargeError(ValueError):
    """A run whose results would not fit the memory limit (see simulation.output_bytes)."""


class StepLimitError(ValueError):
    """A run that would need more integrator steps than its limit (the message says what to
    change: the tolerances, dt, the duration, or the limit itself)."""


def bad_input_types() -> tuple[type[BaseException], ...]:
    from .files import InputFileError, OutputFileError
    from .scenario import ScenarioError

    return (
        ScenarioError,
        InputFileError,
        OutputFileError,
        OutputTooLargeError,
        StepLimitError,
        UsageError,
    )


def exit_code(exc: BaseException, debug: bool = False, stream=None) -> int:
    """Print one clean message for ``exc`` and return the exit code."""
    from pydantic import ValidationError

    from .closed_loop import DivergenceError

    out = stream or sys.stderr
    if isinstance(exc, KeyboardInterrupt):
        print("interrupted: no output was written", file=out)
        return EXIT_INTERRUPTED
    if isinstance(exc, DivergenceError):
        print(f"error: {exc}", file=out)
        print("no output was written", file=out)
        return EXIT_DIVERGED
    if isinstance(exc, ValidationError):
        from .scenario import format_errors

        print(f"error: {format_errors(exc, 'arguments', 'settings')}", file=out)
        return EXIT_BAD_INPUT
    if isinstance(exc, bad_input_types()):
        print(f"error: {exc}", file=out)
        return EXIT_BAD_INPUT
    if isinstance(exc, OSError):  # the disk or the filesystem, not the program: a clean line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=out)
        return EXIT_BAD_INPUT
    if debug:
        traceback.print_exception(exc, file=out)
    first = str(exc).splitlines()[0] if str(exc) else ""
    print(
        f"internal error: {type(exc).__name__}: {first[:300]} -- this is a bug in "
        "formation-playground; please report it with the command you ran"
        + ("" if debug else " (add --debug for the traceback)"),
        file=out,
    )
    return EXIT_BUG
