"""The ``formation-playground`` command's first lines (the console script and ``python -m``).

Ctrl-C is the command's from its first moment: until the CLI has imported its modules and
:func:`.cli.main` takes over (then a KeyboardInterrupt ends the command with one line), it
ends the process at once with the same line and exit code 130: nothing has been done yet.
"""

import os
import signal
import sys


def _before_main(signum: int, frame: object) -> None:
    sys.stderr.write("interrupted: no output was written\n")
    os._exit(130)


def console() -> None:
    ours = signal.getsignal(signal.SIGINT) is signal.default_int_handler  # not ignored
    if ours:
        signal.signal(signal.SIGINT, _before_main)
    from .cli import console as run

    if ours:  # from here on main turns a KeyboardInterrupt into the line and exit 130
        signal.signal(signal.SIGINT, signal.default_int_handler)
    run()
