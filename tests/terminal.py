"""Run a command on a pseudo-terminal, as the terminal app needs, and read its screen."""

from __future__ import annotations

import contextlib
import fcntl
import os
import pty
import select
import signal
import struct
import termios
import time
from collections.abc import Iterator


def pty_app(argv: list[str], cols: int = 80, rows: int = 24) -> tuple[int, int]:
    """Start ``argv`` on a new pseudo-terminal of ``cols`` × ``rows``; (pid, master fd)."""
    pid, fd = pty.fork()
    if pid == 0:  # the child: the app on the terminal
        os.execv(argv[0], argv)
    fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
    return pid, fd


def read_terminal(fd: int, timeout_s: float) -> bytes:
    """What the terminal printed within ``timeout_s`` (less if it closes)."""
    out = b""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.05)
        if ready:
            try:
                chunk = os.read(fd, 65536)
            except OSError:
                break
            if not chunk:
                break
            out += chunk
    return out


class TerminalApp:
    """A command running on its own pseudo-terminal (see :func:`terminal_app`)."""

    def __init__(self, argv: list[str], cols: int = 80, rows: int = 24) -> None:
        self.pid: int | None
        self.pid, self.fd = pty_app(argv, cols, rows)
        self.screen = b""  #: everything it has printed so far

    def wait_for(self, text: bytes, timeout_s: float, count: int = 1) -> None:
        """Read until ``text`` has been printed ``count`` times (AssertionError if not in time)."""
        deadline = time.monotonic() + timeout_s
        while self.screen.count(text) < count and time.monotonic() < deadline:
            self.screen += read_terminal(self.fd, 0.2)
        assert self.screen.count(text) >= count, self.screen[-2000:]

    def type(self, keys: bytes) -> None:
        """Keys, as typed on its terminal."""
        os.write(self.fd, keys)

    def finish(self, timeout_s: float) -> tuple[str, int]:
        """Read until it closes its terminal, reap it: (what it printed meanwhile, exit status)."""
        rest = read_terminal(self.fd, timeout_s)
        self.screen += rest
        _, status = os.waitpid(self.pid, 0)
        self.pid = None
        return rest.decode("utf-8", "replace"), os.waitstatus_to_exitcode(status)

    def kill(self) -> None:
        """SIGKILL it (if it still runs) and reap it."""
        if self.pid is not None:
            os.kill(self.pid, signal.SIGKILL)
            os.waitpid(self.pid, 0)
            self.pid = None

    def close(self) -> None:
        """Kill it if it still runs, and close the terminal."""
        self.kill()
        os.close(self.fd)


@contextlib.contextmanager
def terminal_app(argv: list[str], cols: int = 80, rows: int = 24) -> Iterator[TerminalApp]:
    """``argv`` on a pseudo-terminal for the block, killed at its end if still running."""
    app = TerminalApp(argv, cols, rows)
    try:
        yield app
    finally:
        app.close()
