"""``python -m flow``: the same as the ``flow`` command."""

from flow.cli import entry

entry()
