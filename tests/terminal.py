"""Run a command on a pseudo-terminal, as the terminal app needs, and read its screen."""

from __future__ import annotations

import fcntl
import os
import pty
import select
import struct
import termios
import time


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
