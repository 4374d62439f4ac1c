"""formation-playground serve [--preset NAME | FILE.json] [--host H] [--port P] [--shared]
[--compare | --compare-links] [--max-sessions N] [--workers N]"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from typing import TYPE_CHECKING

from formation_playground.commands import arguments, cli

if TYPE_CHECKING:
    from formation_playground.scenario.scenario import Scenario

NAME = "serve"
HELP = "start the real-time playground in the browser (viser)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--preset", metavar="NAME", help="start with this preset (default paper-social)"
    )
    src.add_argument("file", nargs="?", metavar="FILE.json", help="start with a scenario file")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument(
        "--port",
        type=arguments.integer(0, 65535),
        default=8080,
        help="port (default 8080; 0: any free)",
    )
    p.add_argument("--shared", action="store_true", help="one simulation for every tab")
    p.add_argument(
        "--no-token",
        action="store_true",
        help="with --host other than loopback, do not require the secret token in the URL "
        "(anyone who can reach the address can then drive the playground)",
    )
    p.add_argument(
        "--allow-no-origin",
        action="store_true",
        help="accept WebSocket clients that send no Origin header (scripts, load tests; a "
        "browser always sends one, and without this flag only the page's own is accepted)",
    )
    p.add_argument(
        "--compare",
        action="store_true",
        help="the lesson: non-social (α = β = 3) and social (α = β = 1/3) fleets side by side "
        "on one clock, with the in-page lesson and the live trade-off curve (the default when "
        "no scenario is given)",
    )
    p.add_argument(
        "--compare-links",
        action="store_true",
        help="Remark 16 side by side: the scenario (default paper-social) with ideal links and "
        "with positions only, velocities from an observer, on one clock",
    )
    p.add_argument(
        "--single",
        action="store_true",
        help="without a scenario: one fleet of paper-social instead of the lesson",
    )
    p.add_argument(
        "--dt",
        type=arguments.finite(0.0, 0.1, open_lo=True),
        default=0.02,
        help="fixed RK4 step of the live simulation, s",
    )
    p.add_argument(
        "--max-sessions",
        type=arguments.integer(1, 10_000),
        default=None,
        help="tabs served at once (each with its own simulation; with --shared, watching); "
        "past it a new tab is told the server is busy (default 50, measured on 2 cores)",
    )
    p.add_argument(
        "--workers",
        type=arguments.integer(1, 64),
        default=1,
        help="server processes the tabs are spread over, each with its own share of the "
        "sessions (for a class: one per core; 40 tabs on 2 cores hold 23–28 frames/s "
        "with 2 against 12–15 with 1); not with --shared",
    )


def _say(line: str) -> None:
    """A console line: warnings to stderr, the rest to stdout."""
    stream = sys.stderr if line.startswith("warning") else sys.stdout
    print(line, file=stream, flush=True)


def _plain_python_until_compiled() -> None:
    """Run the maths as plain Python while a child process compiles it, then switch to it.

    After a fresh install numba compiles the maths on first use (tens of seconds; from its cache
    later it loads in about a second, in this process, with no child). The plain-Python
    execution of the same functions keeps the paper's presets at real time meanwhile, so the
    page moves at once; the compile runs in another process, so it does not compete for this
    one's GIL.
    """
    from formation_playground.warm_up import compile_in_background

    compile_in_background(_say)


def compare_mode(args: argparse.Namespace) -> bool | str:
    """The fleets to serve: True for the lesson (non-social beside social), "links" for
    --compare-links, False for one fleet. The front door is the lesson: with no scenario
    given, both paper fleets side by side."""
    if args.compare_links:
        return "links"
    return bool(args.compare or not (args.file or args.preset or args.single))


def run(args: argparse.Namespace) -> int:
    from formation_playground.engine import execution
    from formation_playground.errors import ScenarioError
    from formation_playground.scenario.presets import load_preset
    from formation_playground.scenario.scenario import Scenario

    if not 0 < args.dt <= 0.1:
        print("error: --dt must be in (0, 0.1] s", file=sys.stderr)
        return 2
    if not 0 <= args.port <= 65535:
        print("error: --port must be in [0, 65535]", file=sys.stderr)
        return 2
    try:
        # The checks sample the reference. On plain Python: from an empty cache the compiled
        # sampling would first compile (5 s, before the compiling children even start and the
        # URL is printed); plain, it takes 0.2-0.4 s.
        with execution.compiled_in_this_thread(False):
            if args.file:
                scenario = Scenario.from_file(args.file)
            else:
                scenario = load_preset(args.preset or "paper-social")
    except (ScenarioError, KeyError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    if args.workers > 1 and args.shared:
        print("error: --shared runs one simulation for every tab: --workers does not apply",
              file=sys.stderr)  # fmt: skip
        return 2
    compare = compare_mode(args)
    if args.workers > 1:
        return _serve_workers(args, scenario, compare)

    from ..server.playground import Playground, freeze_long_lived_objects

    _plain_python_until_compiled()
    try:
        playground = Playground(
            scenario, host=args.host, port=args.port, shared=args.shared, dt=args.dt,
            require_token=False if args.no_token else None, compare=compare,
            allow_no_origin=args.allow_no_origin,
            **({} if args.max_sessions is None else {"max_sessions": args.max_sessions}),
        )  # fmt: skip
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        for line in playground.messages():
            _say(line)
        freeze_long_lived_objects()
        threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        playground.close()
    return _interrupted()


def _serve_workers(args: argparse.Namespace, scenario: Scenario, compare: bool | str) -> int:
    """``--workers N``: the front on --host/--port, N worker servers behind it (workers.py)."""
    from ..server.playground import MAX_SESSIONS, start_messages
    from ..server.security import token_for
    from ..server.workers import WorkerPool
    from ..session.fleets import compare_fleets

    token = token_for(args.host, False if args.no_token else None)
    cap = MAX_SESSIONS if args.max_sessions is None else args.max_sessions
    try:
        pool = WorkerPool(
            scenario, args.workers, host=args.host, port=args.port, token=token, dt=args.dt,
            compare=compare, max_sessions=cap, allow_no_origin=args.allow_no_origin, say=_say,
        )  # fmt: skip
    except OSError as exc:
        print(f"error: cannot listen on {args.host}:{args.port}: {exc}", file=sys.stderr)
        return 2
    _stop_on_sigterm()
    try:
        # A worker that has to compile the maths first (a first start) says so itself.
        print(f"starting {args.workers} worker processes", flush=True)
        pool.start()
        for line in start_messages(
            scenario.name, args.host, args.port, pool.front.port, token, False,
            compare_fleets(compare), workers=args.workers,
        ):  # fmt: skip
            _say(line)
        pool.all_stopped.wait()
        print("error: every worker stopped", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return _interrupted()
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    finally:
        pool.close()


def _interrupted() -> int:
    """Ctrl-C (or kill): the playground has stopped; one line, exit 130. The process then ends
    without Python's shutdown, which would stop the threads still inside compiled code (a
    run of the trade-off curve, a validation) and abort."""
    print("interrupted: the playground stopped", file=sys.stderr, flush=True)
    cli.exit_without_shutdown()
    return 130


def _stop_on_sigterm() -> None:
    """``kill`` (SIGTERM) stops the workers as Ctrl-C does (their standard input closes)."""

    def stop(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, stop)
    except ValueError:  # not the main thread (main() called from a test): nothing to set
        pass
