"""formation-playground schema"""

from __future__ import annotations

import argparse

NAME = "schema"
HELP = "print the JSON Schema of scenario files"


def add_arguments(p: argparse.ArgumentParser) -> None:
    pass


def run(args: argparse.Namespace) -> int:
    import json

    from ..scenario.scenario import Scenario

    print(json.dumps(Scenario.model_json_schema(), indent=2))
    return 0
