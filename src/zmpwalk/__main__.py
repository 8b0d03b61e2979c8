"""``python -m zmpwalk``: the same as the ``zmpwalk`` command."""

from zmpwalk.cli import console

console()
