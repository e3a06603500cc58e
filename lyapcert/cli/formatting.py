"""argparse helpers shared by the ``lyapcert`` subcommands."""

from __future__ import annotations

import argparse


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Show ``(default: X)`` after an option's help, except for flags (no argument) and
    options whose default is ``None``: those say in their own help what happens when they
    are not given."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or action.nargs == 0:
            return action.help
        return super()._get_help_string(action)
