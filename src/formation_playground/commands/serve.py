"""formation-playground serve [--preset NAME | FILE.json] [--host H] [--port P] [--shared]
[--compare]"""

from __future__ import annotations

import argparse
import sys
import threading

NAME = "serve"
HELP = "start the real-time playground in the browser (viser)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--preset", metavar="NAME", help="start with this preset (default paper-social)"
    )
    src.add_argument("file", nargs="?", metavar="FILE.json", help="start with a scenario file")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8080, help="port (default 8080; 0: any free)")
    p.add_argument("--shared", action="store_true", help="one simulation for every tab")
    p.add_argument(
        "--compare",
        action="store_true",
        help="the lesson: non-social (α = β = 3) and social (α = β = 1/3) fleets side by side "
        "on one clock, with the in-page lesson and the live trade-off curve",
    )
    p.add_argument(
        "--dt", type=float, default=0.02, help="fixed RK4 step of the live simulation, s"
    )


def _numpy_until_compiled(scenario: object, dt: float) -> None:
    """Serve on the numpy path while the numba kernel compiles, then switch to it.

    After a fresh install numba compiles the kernel on first use (a minute or two on a small
    machine; from its cache later it takes well under a second). The numpy path keeps the paper's
    presets at real time meanwhile, so the page moves at once. Simulation.step and
    closed_loop.evaluate consult the backend at every call, so the switch needs no restart.
    An explicit FORMATION_PLAYGROUND_BACKEND is left alone.
    """
    import os

    from .. import backend

    if backend.current() != "numba" or "FORMATION_PLAYGROUND_BACKEND" in os.environ:
        return
    backend.set("numpy")

    def compile_kernel() -> None:
        from .. import kernel_bridge

        try:
            model = scenario.model()  # type: ignore[attr-defined]
            state = scenario.initial_state(model)  # type: ignore[attr-defined]
            kernel_bridge.evaluate(model, state)
            kernel_bridge.step(model, state, dt, 1)
        except Exception as exc:  # stay on numpy: slower, still correct
            print(f"warning: compiled kernel unavailable, staying on numpy: {exc!r}",
                  file=sys.stderr, flush=True)  # fmt: skip
            return
        backend.set("numba")
        print("compiled kernel ready: the simulations now run on numba", flush=True)

    threading.Thread(target=compile_kernel, daemon=True, name="compile-kernel").start()


def run(args: argparse.Namespace) -> int:
    from ..presets import load_preset
    from ..scenario import Scenario, ScenarioError

    if not 0 < args.dt <= 0.1:
        print("error: --dt must be in (0, 0.1] s", file=sys.stderr)
        return 2
    if not 0 <= args.port <= 65535:
        print("error: --port must be in [0, 65535]", file=sys.stderr)
        return 2
    try:
        if args.file:
            scenario = Scenario.from_file(args.file)
        else:
            scenario = load_preset(args.preset or "paper-social")
    except (ScenarioError, KeyError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    from ..app.server import Playground

    _numpy_until_compiled(scenario, args.dt)
    try:
        playground = Playground(
            scenario, host=args.host, port=args.port, shared=args.shared, dt=args.dt,
            compare=args.compare,
        )  # fmt: skip
    except OSError as exc:
        print(f"error: cannot listen on {args.host}:{args.port}: {exc}", file=sys.stderr)
        return 2
    for line in playground.messages():
        stream = sys.stderr if line.startswith("warning") else sys.stdout
        print(line, file=stream, flush=True)
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        playground.close()
    return 0
