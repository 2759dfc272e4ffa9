"""What every command shares at the terminal: argument parsing with one-line errors
(``PROG: error: ...``, exit 2) and no argument left over unread, for ``concord`` and its
sub-commands as for the vehicle and world processes run on their own (``python -m
sitl.process``); an error said in one line; lines printed to a reader that may go away.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import TextIO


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


def fail(prog: str, message: str, code: int = 2) -> int:
    """Print ``PROG: error: MESSAGE`` as one line on stderr; ``code``, the exit status."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    return code


def emit(line: object, stream: TextIO | None = None) -> None:
    """Print one line to ``stream`` (stdout if None) and flush it. When the reader has gone
    (``concord up | head``), the stream is pointed at /dev/null instead of raising: a run
    goes on to its end and its run folder, only its printing stops."""
    stream = sys.stdout if stream is None else stream
    try:
        print(line, file=stream, flush=True)
    except BrokenPipeError:
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), stream.fileno())
        except (OSError, ValueError):
            pass  # not a file (a test's StringIO): nothing left to flush at exit
