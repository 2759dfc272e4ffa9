"""What every command shares at the terminal: argument parsing with one-line errors
(``PROG: error: ...``, exit 2) and no argument left over unread, for ``concord`` and its
sub-commands as for the vehicle and world processes run on their own (``python -m
sitl.process``); an error said in one line; lines printed to a reader that may go away.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from collections.abc import Iterable
from typing import Any, NoReturn, TextIO, TypeVar, overload

_N = TypeVar("_N")
#: a record a run keeps or reports (a sample, an event, a summary, a condition's numbers):
#: a dict read by key, whose values are of many kinds (numbers, lists, nested records): Any
Record = dict[str, Any]


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (``PROG: error: ...``), exit 2."""

    def error(self, message: str) -> NoReturn:
        """Print ``message`` as one line and exit 2."""
        self.exit(2, f"{self.prog}: error: {message}\n")

    # argparse's three signatures, as typeshed gives them
    @overload
    def parse_known_args(
        self, args: Iterable[str] | None = None, namespace: None = None
    ) -> tuple[argparse.Namespace, list[str]]: ...
    @overload
    def parse_known_args(self, args: Iterable[str] | None, namespace: _N) -> tuple[_N, list[str]]: ...
    @overload
    def parse_known_args(self, *, namespace: _N) -> tuple[_N, list[str]]: ...

    def parse_known_args(
        self, args: Iterable[str] | None = None, namespace: object = None
    ) -> tuple[object, list[str]]:
        """As argparse's, but an unrecognised argument is an error here (one line), not
        left for the top-level parser to report with its usage."""
        namespace, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        return namespace, extras


#: what must not reach a terminal or a log as it is: C0 and C1 control characters (but tab
#: and newline) and the bidirectional controls that reorder what is shown (Trojan Source)
_UNSAFE = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069]")


def _escape(match: re.Match[str]) -> str:
    code = ord(match.group())
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def printable(text: str, newlines: bool = True) -> str:
    """``text`` safe to show on a terminal or in a log: control characters and bidirectional
    overrides written as escapes (``\\x1b``, ``\\u202e``); with ``newlines`` False, newlines
    and tabs too (one line of a log)."""
    text = _UNSAFE.sub(_escape, text)
    return text if newlines else text.replace("\n", "\\n").replace("\t", "\\t")


def json_text(data: object, **options: Any) -> str:  # Any: json.dumps's keywords, each its own type
    """``data`` as strict JSON (``allow_nan`` off: a NaN or an infinity is a ValueError,
    which a caller must have made None), with the characters :func:`printable` escapes
    written as ``\\u`` escapes, so that JSON on a terminal is as safe as text."""
    text = json.dumps(data, ensure_ascii=False, allow_nan=False, **options)
    return _UNSAFE.sub(lambda m: f"\\u{ord(m.group()):04x}", text)


def json_ready(data: Any) -> Any:  # Any: anything in, JSON's None, bools, numbers, text, lists, dicts out
    """``data`` with what JSON cannot carry made plain: numpy scalars and arrays become
    numbers and lists, tuples and sets lists, paths strings, and NaN or ±inf ``None``
    (strict JSON, which ``jq`` and browsers read)."""
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if data is None or isinstance(data, (bool, int, str)):
        return data
    if isinstance(data, dict):
        return {str(k): json_ready(v) for k, v in data.items()}
    if isinstance(data, (list, tuple, set, frozenset)):
        return [json_ready(v) for v in data]
    if isinstance(data, os.PathLike):
        return os.fspath(data)
    tolist = getattr(data, "tolist", None)  # numpy arrays and scalars
    if callable(tolist):
        return json_ready(tolist())
    if hasattr(data, "__float__"):
        return json_ready(float(data))
    raise TypeError(f"cannot write {type(data).__name__} as JSON")


def fail(prog: str, message: str, code: int = 2) -> int:
    """Print ``PROG: error: MESSAGE`` as one line on stderr; ``code``, the exit status."""
    emit(f"{prog}: error: {message}", sys.stderr)
    return code


def emit(line: object, stream: TextIO | None = None) -> None:
    """Print ``line`` to ``stream`` (stdout if None), :func:`printable`, and flush it. When the
    reader has gone (``concord up | head``), the stream is pointed at /dev/null instead of
    raising: a run goes on to its end and its run folder, only its printing stops."""
    stream = sys.stdout if stream is None else stream
    try:
        print(printable(str(line)), file=stream, flush=True)
    except BrokenPipeError:
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), stream.fileno())
        except (OSError, ValueError):
            pass  # not a file (a test's StringIO): nothing left to flush at exit
