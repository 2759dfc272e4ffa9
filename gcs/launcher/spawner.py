"""Where the launcher's processes are forked from: one long-lived thread (:class:`Spawner`),
the environment they run in, and whether a fork server can be used here."""

from __future__ import annotations

import os
import socket
import sys
import threading
from collections.abc import Callable, Mapping
from concurrent.futures import Future
from queue import SimpleQueue


class Spawner:
    """One long-lived thread that forks every vehicle process.

    Linux's ``PR_SET_PDEATHSIG`` fires when the *thread* that forked a child ends, not
    the process; forking from a thread that lives as long as the launcher keeps a fleet
    started from a short-lived worker thread (a Textual worker, say) from being killed
    when that worker returns.
    """

    def __init__(self) -> None:
        self._queue: SimpleQueue = SimpleQueue()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    @property
    def thread(self) -> threading.Thread | None:
        """The spawner thread, once started."""
        return self._thread

    def call(self, fn: Callable[[], object]) -> object:
        """Run ``fn`` on the spawner thread and return its result (or raise its error)."""
        with self._lock:
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._loop, name="concord-spawner", daemon=True)
                self._thread.start()
        future: Future = Future()
        self._queue.put((fn, future))
        return future.result()

    def _loop(self) -> None:
        while True:
            fn, future = self._queue.get()
            try:
                future.set_result(fn())
            except BaseException as error:  # handed to the caller
                future.set_exception(error)


SPAWNER = Spawner()  #: the one spawner thread of this process


def child_environment(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment a vehicle runs in: ``base`` (default ``os.environ``) without
    ``PYTHONDONTWRITEBYTECODE``, so each vehicle writes and reuses its ``.pyc`` files."""
    env = dict(os.environ if base is None else base)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def can_fork() -> bool:
    """Whether vehicles can come from a fork server here (Linux: fork and SCM_RIGHTS)."""
    return sys.platform.startswith("linux") and hasattr(socket, "send_fds") and hasattr(socket, "SOCK_SEQPACKET")


__all__ = ["SPAWNER", "Spawner", "can_fork", "child_environment"]
