"""``python -m formation_playground``: the ``formation-playground`` command."""

import sys

from .commands.cli import main

sys.exit(main())
