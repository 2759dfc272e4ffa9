"""What every command's argument parsing shares: one-line errors (``PROG: error: ...``,
exit 2) and no argument left over unread, for ``concord`` and its sub-commands as for
the vehicle and world processes run on their own (``python -m sitl.process``)."""

from __future__ import annotations

import argparse


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (``PROG: error: ...``), exit 2."""

    def error(self, message: str) -> None:
        """Print ``message`` as one line and exit 2."""
        self.exit(2, f"{self.prog}: error: {message}\n")

    def parse_known_args(self, args=None, namespace=None):
        """As argparse's, but an unrecognised argument is an error here (one line), not
        left for the top-level parser to report with its usage."""
        namespace, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        return namespace, extras
