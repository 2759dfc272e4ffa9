"""A run's secrets on disk: the MAVLink 2 signing key and the world's key, as both ends read them.

A key file holds a 32-byte secret as 64 hex digits (surrounding whitespace allowed). A key
file must be readable by its owner alone, as ssh demands of a private key: one that group
or others may read is refused with the ``chmod`` that fixes it. :class:`KeyFolder` is the
private folder (0700, under the system's temporary folder) where a launcher writes the
keys it made for one run, and removes them when the run ends; the processes it starts are
given the files' paths, never the keys (so nothing secret shows in ``ps``).
"""

from __future__ import annotations

import os
import secrets
import shutil
import stat
import tempfile
from pathlib import Path

KEY_BYTES = 32  #: a MAVLink 2 signing secret's length, and the world's
SIGNING_KEY_NAME = "signing.key"  #: in a :class:`KeyFolder`: the fleet's MAVLink 2 signing key
WORLD_KEY_NAME = "world.key"  #: in a :class:`KeyFolder`: the world's key


class KeyFileError(ValueError):
    """A key file that cannot be used; the one line says which and why."""


def fresh_key() -> bytes:
    """A new random secret of :data:`KEY_BYTES` bytes (the operating system's generator)."""
    return secrets.token_bytes(KEY_BYTES)


def read_key(path: str | os.PathLike[str]) -> bytes:
    """The secret in key file ``path``; :class:`KeyFileError` (one line) when it cannot be
    read, is readable by group or others, or is not 64 hex digits."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            mode = os.fstat(f.fileno()).st_mode
            data = f.read(4096)
    except OSError as error:
        raise KeyFileError(f"cannot read {path}: {error.strerror or error}") from None
    if not stat.S_ISREG(mode):
        raise KeyFileError(f"{path} is not a file")
    if mode & 0o077:
        raise KeyFileError(f"permissions {stat.S_IMODE(mode):04o} for {path} are too open: a key file must be "
                        f"readable by its owner alone (chmod 600 {path})")
    text = data.decode("ascii", errors="replace").strip()
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(text) != 2 * KEY_BYTES or len(key) != KEY_BYTES:
        raise KeyFileError(f"{path} must hold the {KEY_BYTES}-byte secret as {2 * KEY_BYTES} hex digits")
    return key


def write_key(path: str | os.PathLike[str], key: bytes) -> Path:
    """Write ``key`` to a new file ``path`` readable by its owner alone (0600); its path."""
    if len(key) != KEY_BYTES:
        raise ValueError(f"a key is {KEY_BYTES} bytes, got {len(key)}")
    path = Path(path)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(key.hex() + "\n")
    return path


class KeyFolder:
    """A private folder holding one run's key files (see the module docstring).

    ``signing``: the MAVLink 2 signing key to write as :data:`SIGNING_KEY_NAME` (None: the
    run does not sign, or signs with a key file of the user's); ``world``: the world's key
    (:data:`WORLD_KEY_NAME`; None: no world). Nothing is on disk until :meth:`write`;
    :meth:`remove` takes it all away (also safe twice)."""

    def __init__(self, signing: bytes | None = None, world: bytes | None = None, prefix: str = "concord-keys-") -> None:
        self.signing, self.world, self.prefix = signing, world, prefix
        self.path: Path | None = None

    def write(self) -> Path:
        """Make the folder and write the keys; the folder's path."""
        if self.path is None:
            self.path = Path(tempfile.mkdtemp(prefix=self.prefix))  # mode 0700
            for name, key in ((SIGNING_KEY_NAME, self.signing), (WORLD_KEY_NAME, self.world)):
                if key is not None:
                    write_key(self.path / name, key)
        return self.path

    def file(self, name: str) -> str | None:
        """The path of key file ``name`` once written (None if this folder has no such key)."""
        key = {SIGNING_KEY_NAME: self.signing, WORLD_KEY_NAME: self.world}[name]
        if key is None:
            return None
        return os.fspath(self.write() / name)

    def remove(self) -> None:
        """Delete the folder and its keys."""
        if self.path is not None:
            shutil.rmtree(self.path, ignore_errors=True)
            self.path = None


def folder_keys(folder: str | os.PathLike[str]) -> dict[str, str]:
    """The key files a :class:`KeyFolder` (or a folder laid out as one) holds: name → path."""
    folder = Path(folder)
    return {name: os.fspath(folder / name) for name in (SIGNING_KEY_NAME, WORLD_KEY_NAME) if (folder / name).is_file()}
