"""formation-playground presets"""

from __future__ import annotations

import argparse

NAME = "presets"
HELP = "list the built-in scenarios"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--path", action="store_true", help="print each preset's JSON file path")


def run(args: argparse.Namespace) -> int:
    import json

    from ..scenario.presets import names, path, text

    for name in names():
        data = json.loads(text(name))
        info = path(name) if args.path else data.get("description", "")
        print(f"{name:18} {info}")
    return 0
