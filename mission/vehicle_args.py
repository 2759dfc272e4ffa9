"""Values both ends write for a vehicle process: ``--param NAME=VALUE`` (the launcher
builds it, the vehicle reads it), the signing-key file (the vehicle and the ground
station read the same one) and the launcher's pid in the environment."""

from __future__ import annotations

import math
import os
import signal
import sys
from pathlib import Path

PARAM_NAME_LENGTH = 16  #: MAVLink's param_id
#: The environment variable a launcher sets to its pid for the processes it starts (see
#: :func:`ask_for_death_signal`).
PARENT_PID_ENV = "CONCORD_PARENT_PID"


def parse_number(text: str) -> int | float:
    """An int if ``text`` is one, else a float (ValueError if neither)."""
    try:
        return int(text)
    except ValueError:
        return float(text)


def parse_param(text: str) -> tuple[str, int | float]:
    """``NAME=VALUE`` (a PX4-style parameter name, a finite number) → (NAME, value);
    ValueError (one line) says why not."""
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise ValueError(f"expected NAME=VALUE, got {text!r}")
    if len(name) > PARAM_NAME_LENGTH or not all(c.isalnum() or c == "_" for c in name):
        raise ValueError(f"parameter names are up to {PARAM_NAME_LENGTH} letters, digits or _, got {name!r}")
    try:
        number = parse_number(value.strip())
    except ValueError:
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if isinstance(number, float) and not math.isfinite(number):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    return name, number


def read_signing_key(path: str) -> bytes:
    """The 32-byte MAVLink 2 signing secret in ``path`` (64 hex digits, surrounding
    whitespace allowed); ValueError (one line) if it cannot be read or is not one."""
    try:
        text = Path(path).read_text(encoding="ascii", errors="replace").strip()
    except OSError as error:
        raise ValueError(f"cannot read {path}: {error.strerror or error}") from None
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(text) != 64 or len(key) != 32:
        raise ValueError(f"{path} must hold the 32-byte secret as 64 hex digits")
    return key


MAX_SPEEDUP = 1000.0  #: the highest speedup any command takes
FASTEST = "max"  #: the pace word for "as fast as the slowest participant allows"


def parse_pace(text: str) -> float | None:
    """A world's pace: ``max`` (None: as fast as the slowest participant allows) or a
    speedup above 0 and at most :data:`MAX_SPEEDUP`; ValueError saying so otherwise."""
    if text.strip() == FASTEST:
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value <= MAX_SPEEDUP:
        raise ValueError(f"expected '{FASTEST}' or a speedup above 0 and at most {MAX_SPEEDUP:g}, got {text!r}")
    return value


def ask_for_death_signal() -> None:
    """Have the kernel send this process SIGTERM when its parent dies (Linux's
    ``PR_SET_PDEATHSIG``; elsewhere nothing), so that no vehicle outlives its launcher.

    A process a launcher starts asks for this itself, first thing: the launcher forks with
    no ``preexec_fn``, so the fork runs no Python and no library's fork handlers (gRPC's,
    which MAVSDK loads, abort a forked child that closes their descriptors). A launcher
    that died before the request took effect, while this process was starting, is seen
    here: it left its pid in :data:`PARENT_PID_ENV`, this process's parent is another
    one and that pid has ended. The process then exits (status 1). The variable is taken
    out of the environment, so that it means nothing to this process's own children."""
    launcher = os.environ.pop(PARENT_PID_ENV, "")
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if launcher.isdigit() and os.getppid() != int(launcher) and process_ended(int(launcher)):
        os._exit(1)


def process_ended(pid: int) -> bool:
    """Whether process ``pid`` has ended (gone, or a zombie not yet reaped)."""
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state in ("Z", "X")
