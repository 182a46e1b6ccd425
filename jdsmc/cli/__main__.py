"""``python -m jdsmc.cli``: the ``jdsmc`` command."""

from jdsmc.cli import console

console()
