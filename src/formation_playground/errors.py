"""Every error the package raises on purpose, and how the CLI reports each: bad input (exit 2), a
diverging run (exit 3), Ctrl-C (130) or a bug (exit 1, one line asking for a report; the
traceback only with --debug). This module imports nothing of the package, so every layer can
raise these.
"""

from __future__ import annotations

import sys
import traceback
import unicodedata

from pydantic import ValidationError

EXIT_OK, EXIT_BUG, EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class UsageError(ValueError):
    """A command-line value that makes no sense (the message names the flag)."""


class BudgetError(ValueError):
    """A run refused because it would exceed a limit of its budget (scenario/budget.py): the
    message says which setting to change, or how to raise the limit."""


class OutputTooLargeError(BudgetError):
    """A run whose memory would not fit the limit: its results, and with messages over links
    its event times and inbox (see scenario/budget.py)."""


class StepLimitError(BudgetError):
    """A run that would need more integrator steps than its limit (the message says what to
    change: the tolerances, dt, the rate of the messages, the duration, or the limit itself)."""


class DivergenceError(RuntimeError):
    """The run left the region where the controller is defined; it was stopped, not returned."""

    def __init__(self, t: float, uav: int, reason: str) -> None:
        # ``uav`` is the 0-based index (-1: not one UAV's fault); the message says "UAV k",
        # 1-based, as the GUI and the paper count.
        self.t, self.uav, self.reason = t, uav, reason
        who = f", UAV {uav + 1}" if uav >= 0 else ""
        super().__init__(f"run diverged at t = {t:.4f} s{who}: {reason}")


class InputFileError(ValueError):
    """An input file that cannot be read as what it should be; the message says why."""


class OutputFileError(ValueError):
    """An output target that must not or cannot be written; the message says why."""


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message names each bad field and the reason."""


#: Characters that must not reach a terminal or an XML file as they are: controls (escape
#: sequences, BEL, newlines), lone surrogates (bytes of a file name that are not UTF-8),
#: unassigned code points (U+FFFE), line and paragraph separators. Bidirectional overrides
#: are escaped too: they reorder what a terminal shows.
_ESCAPED_CATEGORIES = frozenset({"Cc", "Cs", "Cn", "Zl", "Zp"})
_BIDI = frozenset("\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069\u200e\u200f")
_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def printable(text: object) -> str:
    """``text`` with every character a terminal would act on written as an escape (ESC as
    \\x1b, a newline as \\n, a byte of a non-UTF-8 file name as \\xff): for text that came
    from a file (a scenario's name, a file name, a key) before the CLI prints it. Plain text is
    returned unchanged."""
    text = str(text)
    if text.isprintable():
        return text
    out = []
    for ch in text:
        code = ord(ch)
        if ch in _NAMED:
            out.append(_NAMED[ch])
        elif 0xDC80 <= code <= 0xDCFF:  # os.fsdecode's stand-in for an undecodable byte
            out.append(f"\\x{code - 0xDC00:02x}")
        elif ch in _BIDI or unicodedata.category(ch) in _ESCAPED_CATEGORIES:
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}")
        else:
            out.append(ch)
    return "".join(out)


def printable_lines(text: object) -> str:
    """:func:`printable` line by line: a message's own line breaks are kept."""
    return "\n".join(printable(line) for line in str(text).split("\n"))


#: Error types that only say "this union branch has the wrong shape"; when another branch of the
#: same field has a more specific error (a NaN, a bound), they are noise.
_SHAPE_ERRORS = frozenset({"tuple_type", "list_type", "too_short", "too_long"})


def _location(loc: tuple, key_last: bool = False) -> tuple[str, str, str]:
    """(field path, the path up to a union branch, a note naming the UAV): pydantic's branch
    tags (``tuple[...]``, ``literal['linear']``, ``constrained-float``, validators) are
    dropped. ``key_last``: the last part is a key of the file (an unknown one), kept whatever
    its spelling."""
    raw = [str(p) for p in loc if not str(p).startswith("function-")]
    tag = [not (p.isdigit() or p.isidentifier()) for p in raw]
    if key_last and tag:
        tag[-1] = False
    branch = next((k for k, is_tag in enumerate(tag) if is_tag), len(raw))
    parts = [p for p, is_tag in zip(raw, tag, strict=True) if not is_tag]
    note = ""
    if len(parts) >= 2 and parts[0] == "uavs" and parts[1].isdigit():
        note = f" (UAV {int(parts[1]) + 1})"  # file indices are 0-based; people count from 1
    return ".".join(parts), ".".join(raw[:branch]), note


def format_errors(exc: ValidationError, source: str = "scenario", what: str = "scenario") -> str:
    """One line per bad field: its path in the file and the reason. A value that fits no
    member of a union (a sigma bound that is neither a number nor 'linear') gives one line
    with every reason, joined by "or"."""
    errors = [
        (err, *_location(err["loc"], err["type"] == "extra_forbidden")) for err in exc.errors()
    ]
    specific = {key for err, _, key, _ in errors if err["type"] not in _SHAPE_ERRORS}
    reasons: dict[tuple[str, str], list[str]] = {}
    for err, loc, key, note in errors:
        if err["type"] in _SHAPE_ERRORS and key in specific:
            continue
        # a key or a value quoted from the file may hold control characters: escaped here
        msg = printable(err["msg"].removeprefix("Value error, "))
        loc = printable(loc)
        if msg not in reasons.setdefault((loc or "(top level)", note), []):
            reasons[(loc or "(top level)", note)].append(msg)
    lines = [f"{printable(source)}: invalid {what}"]
    lines += [f"  {loc}: {'; or '.join(msgs)}{note}" for (loc, note), msgs in reasons.items()]
    return "\n".join(lines)


def bad_input_types() -> tuple[type[BaseException], ...]:
    """The errors that are the input's fault (exit 2)."""
    return (ScenarioError, InputFileError, OutputFileError, BudgetError, UsageError)


def exit_code(exc: BaseException, debug: bool = False, stream=None) -> int:
    """Print one clean message for ``exc`` and return the exit code. Messages quote file names
    and text from files: every line goes through :func:`printable`."""
    out = stream or sys.stderr
    if isinstance(exc, KeyboardInterrupt):
        print("interrupted: no output was written", file=out)
        return EXIT_INTERRUPTED
    if isinstance(exc, DivergenceError):
        print(f"error: {printable_lines(exc)}", file=out)
        print("no output was written", file=out)
        return EXIT_DIVERGED
    if isinstance(exc, ValidationError):
        print(f"error: {format_errors(exc, 'arguments', 'settings')}", file=out)
        return EXIT_BAD_INPUT
    if isinstance(exc, bad_input_types()):
        print(f"error: {printable_lines(exc)}", file=out)
        return EXIT_BAD_INPUT
    if isinstance(exc, OSError):  # the disk or the filesystem, not the program: a clean line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {printable(where)}{printable(exc.strerror or exc)}", file=out)
        return EXIT_BAD_INPUT
    if debug:
        traceback.print_exception(exc, file=out)
    first = printable(str(exc).splitlines()[0]) if str(exc) else ""
    print(
        f"internal error: {type(exc).__name__}: {first[:300]} -- this is a bug in "
        "formation-playground; please report it with the command you ran"
        + ("" if debug else " (add --debug for the traceback)"),
        file=out,
    )
    return EXIT_BUG
