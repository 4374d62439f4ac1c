"""``python -m formation_playground``: the ``formation-playground`` command."""

from .commands.entry import console

console()
