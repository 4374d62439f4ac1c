"""The package's public names load when first used, and importing a submodule (the CLI) does
not import numba or the compiled maths."""

from __future__ import annotations

import subprocess
import sys

import formation_playground


def test_every_public_name_is_found_where_the_package_says() -> None:
    assert set(formation_playground.__all__) == set(formation_playground._WHERE)
    for name in formation_playground.__all__:
        assert getattr(formation_playground, name) is not None, name
    assert formation_playground.preset_names() == formation_playground.scenario.presets.names()


def test_the_cli_starts_without_numba() -> None:
    code = (
        "import sys\n"
        "from formation_playground.commands.cli import build_parser\n"
        "build_parser()\n"
        "print(sorted(m for m in ('numba', 'formation_playground.maths', 'scipy') "
        "if m in sys.modules))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
