"""The run folder: everything a ground-station run leaves behind, and its .tlog writer.

A run folder is ``<runs_dir>/<UTC timestamp>/`` (``20260509T073512Z``; a second run
started in the same second gets ``20260509T073512Z-2``, and so on: the folder is made
with ``mkdir``, which fails when the name is taken, so two processes never share one).
It holds:

- ``mission.toml``: a copy of the mission file, byte for byte (under a fixed name, so a
  replay finds it; the original path is in ``run.json``);
- ``traffic.tlog``: every MAVLink frame received and sent (:class:`TlogWriter`), in the
  format MAVProxy and QGroundControl write and pymavlink's ``mavlogdump.py`` reads;
- ``run.json``: when and from what the run was made (written by :meth:`RunFolder.create`);
- ``conditions.json``, ``summary.json``: written by the caller with
  :meth:`RunFolder.write_json`, atomically (a temporary file in the folder, flushed,
  fsynced and renamed over the name), so a reader or a crash never sees half a file;
- ``run.mcap``: the run for Foxglove, PlotJuggler and the ``mcap`` library, written as it goes
  (:mod:`gcs.record.writer`; :attr:`RunFolder.mcap`);
- ``events.log``: one line per event, ``<UTC ISO time>  <text>``, appended and flushed
  line by line (:meth:`RunFolder.log_event`), so it survives a crash up to the last line.

The .tlog format: for each frame, the time it was received or sent as an 8-byte
big-endian count of microseconds since the Unix epoch, then the frame's bytes as they
were on the wire (MAVLink 1 or 2, signature included). :func:`read_tlog` reads it back.
"""

from __future__ import annotations

import io
import os
import shutil
import struct
import tempfile
import time
from collections.abc import Callable, Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import BinaryIO

from gcs.record.writer import MCAP_NAME, RunMcap
from mission.command_line import Record, json_ready, json_text, printable
from mission.files.summary import RefusalTotals

TLOG_NAME = "traffic.tlog"
MISSION_NAME = "mission.toml"
SUMMARY_NAME = "summary.json"
CONDITIONS_NAME = "conditions.json"
EVENTS_NAME = "events.log"
RUN_NAME = "run.json"
TIMESTAMP_FORMAT = "%Y%m%dT%H%M%SZ"  #: the folder name: UTC, ISO 8601 basic, sorts by time
_STAMP = struct.Struct(">Q")
_MAX_SAME_SECOND = 10000  #: folders tried for one second before giving up


class TlogWriter:
    """Writes MAVLink frames as a .tlog (see the module docstring).

    Parameters
    ----------
    target
        A path (opened for writing, truncated) or a binary file object (written to; closed
        by :meth:`close` only if ``owns`` is true).
    owns
        Whether :meth:`close` closes ``target`` when it is a file object (a path is
        always closed).
    """

    def __init__(self, target: str | os.PathLike | BinaryIO, *, owns: bool = False) -> None:
        if isinstance(target, (str, os.PathLike)):
            self.path: Path | None = Path(target)
            self._file: BinaryIO = open(self.path, "wb")  # noqa: SIM115 (closed by close())
            self._owns = True
        else:
            self.path = None
            self._file = target
            self._owns = owns
        self.frames = 0  #: frames written
        self.bytes = 0  #: bytes written, timestamps included
        self.errors = 0  #: writes that failed (disk full, closed file): counted, never raised
        self.first_error: str | None = None  #: what the first failed write said
        self.closed = False

    def write(self, frame: bytes | bytearray | memoryview, unix_time_s: float) -> None:
        """Append one frame, stamped ``unix_time_s`` (seconds since the Unix epoch)."""
        if self.closed:
            self.errors += 1
            return
        try:
            stamp = _STAMP.pack(max(0, int(unix_time_s * 1e6)))
            self._file.write(stamp)
            self._file.write(frame)
        except (OSError, ValueError, struct.error) as error:
            self._failed(error)
            return
        self.frames += 1
        self.bytes += 8 + len(frame)

    def flush(self) -> None:
        """Push buffered frames to the operating system (errors are counted)."""
        if self.closed:
            return
        try:
            self._file.flush()
        except (OSError, ValueError) as error:
            self._failed(error)

    def _failed(self, error: Exception) -> None:
        self.errors += 1
        if self.first_error is None:
            self.first_error = _why(error)

    def close(self) -> None:
        """Flush, and close the file if this writer owns it. Safe to call twice."""
        if self.closed:
            return
        self.flush()
        self.closed = True
        if self._owns:
            try:
                self._file.close()
            except OSError as error:
                self._failed(error)

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def frame_length(buf: bytes | bytearray, start: int = 0) -> int | None:
    """The length of the MAVLink frame starting at ``buf[start]`` (signature included), from
    its header, or None if ``buf[start]`` is not a MAVLink 1 or 2 start marker or the
    header is cut short."""
    left = len(buf) - start
    if left < 3:
        return None
    magic = buf[start]
    if magic == 0xFD:
        return buf[start + 1] + 12 + (13 if buf[start + 2] & 0x01 else 0)
    if magic == 0xFE:
        return buf[start + 1] + 8
    return None


def read_tlog(path: str | os.PathLike) -> Iterator[tuple[float, bytes]]:
    """The frames of a .tlog as (Unix time in s, frame bytes), in file order. Stops at the
    first record that is not a whole frame (a file cut short by a crash)."""
    data = Path(path).read_bytes()
    i, n = 0, len(data)
    while i + 8 < n:
        (stamp,) = _STAMP.unpack_from(data, i)
        length = frame_length(data, i + 8)
        if length is None or i + 8 + length > n:
            return
        yield stamp / 1e6, data[i + 8 : i + 8 + length]
        i += 8 + length


def refusal_totals(*parts: Record | None) -> RefusalTotals:
    """What several places refused (each ``{"refused": {reason: n}, "refused_from": {"HOST:PORT": n}}``,
    None for one with nothing to say), as one entry of a run's summary: ``datagrams`` in all,
    ``by_reason`` and ``by_source``."""
    by_reason: dict[str, int] = {}
    by_source: dict[str, int] = {}
    for part in parts:
        for into, key in ((by_reason, "refused"), (by_source, "refused_from")):
            for name, n in ((part or {}).get(key) or {}).items():
                into[str(name)] = into.get(str(name), 0) + int(n)
    return RefusalTotals(datagrams=sum(by_reason.values()), by_reason=by_reason, by_source=by_source)


def write_json_atomic(path: str | os.PathLike, data: object) -> Path:
    """Write ``data`` (through :func:`json_ready`) as indented JSON to ``path`` atomically:
    to a temporary file beside it, flushed and fsynced, then renamed over ``path``."""
    path = Path(path)
    text = json_text(json_ready(data), indent=2) + "\n"
    fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it 0600; the run's other files follow the umask
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _why(error: Exception) -> str:
    """``[Errno 28] No space left on device``: what a failed write said, on one line."""
    return " ".join(str(error).splitlines()) or type(error).__name__


def utc_iso(unix_time_s: float) -> str:
    """``2026-05-09T07:35:12.345Z``: a Unix time as a UTC ISO 8601 string (milliseconds)."""
    moment = datetime.fromtimestamp(unix_time_s, tz=UTC)
    return moment.strftime("%Y-%m-%dT%H:%M:%S.") + f"{moment.microsecond // 1000:03d}Z"


class RunFolder:
    """One run's folder (see the module docstring). Make one with :meth:`create`.

    ``path`` is the folder; :attr:`tlog` the open :class:`TlogWriter` of
    ``traffic.tlog`` (hand it to :class:`gcs.link.GcsLink` as ``tlog=``); the ``*_path``
    properties name the files. :meth:`close` (or leaving a ``with`` block) closes the
    tlog and the events log.

    A write that fails (a full disk) never raises out of the tlog, the events log or
    :meth:`keep_json`: it is counted in :attr:`failures`, one line per file, and
    :attr:`incomplete` says the folder misses something.
    """

    def __init__(self, path: Path, *, clock: Callable[[], float] = time.time) -> None:
        self.path = Path(path)
        self._clock = clock
        self.tlog = TlogWriter(self.path / TLOG_NAME)
        self.mcap = RunMcap(self.path / MCAP_NAME)
        self._failures: dict[str, str] = {}  #: file name → why its first failed write failed
        self._events: io.TextIOWrapper | None = open(  # noqa: SIM115 (closed by close())
            self.path / EVENTS_NAME, "a", encoding="utf-8", buffering=1
        )

    @classmethod
    def create(cls, runs_dir: str | os.PathLike, mission_path: str | os.PathLike | None = None, *,
               mission_text: str | None = None, info: dict | None = None,
               clock: Callable[[], float] = time.time) -> RunFolder:
        """Make ``<runs_dir>/<UTC timestamp>/`` (``runs_dir`` too, if missing), copy the
        mission into it as ``mission.toml`` (from ``mission_path``, or ``mission_text``
        for a mission that has no file, such as the embedded default), open
        ``traffic.tlog`` and ``events.log``, and write ``run.json`` (creation time, the
        mission's source path, and ``info``). ``clock`` gives Unix time.

        The folder name is unique even when several runs start in the same second
        (``-2``, ``-3``, ... are appended); FileExistsError only after
        10000 of them.
        """
        runs = Path(runs_dir)
        runs.mkdir(parents=True, exist_ok=True)
        created = clock()
        stamp = datetime.fromtimestamp(created, tz=UTC).strftime(TIMESTAMP_FORMAT)
        for n in range(1, _MAX_SAME_SECOND + 1):
            path = runs / (stamp if n == 1 else f"{stamp}-{n}")
            try:
                path.mkdir()
                break
            except FileExistsError:
                continue
        else:
            raise FileExistsError(f"{runs}: {_MAX_SAME_SECOND} run folders for {stamp} already exist")
        if mission_path is not None:
            shutil.copyfile(mission_path, path / MISSION_NAME)
        elif mission_text is not None:
            (path / MISSION_NAME).write_text(mission_text, encoding="utf-8")
        folder = cls(path, clock=clock)
        meta = {
            "created_utc": utc_iso(created),
            "created_unix_s": created,
            "mission_source": os.fspath(Path(mission_path).resolve()) if mission_path is not None else None,
            "mission_file": MISSION_NAME if (mission_path is not None or mission_text is not None) else None,
            "tlog": TLOG_NAME,
            "mcap": MCAP_NAME,
        }
        folder.write_json(RUN_NAME, {**meta, **(info or {})})
        return folder

    @property
    def name(self) -> str:
        """The folder's name (its UTC timestamp, perhaps with a ``-N`` suffix)."""
        return self.path.name

    @property
    def tlog_path(self) -> Path:
        """``traffic.tlog``."""
        return self.path / TLOG_NAME

    @property
    def mission_path(self) -> Path:
        """``mission.toml``, the copy of the mission file."""
        return self.path / MISSION_NAME

    @property
    def summary_path(self) -> Path:
        """``summary.json`` (the fields of ``concord mission simulate --json``)."""
        return self.path / SUMMARY_NAME

    @property
    def conditions_path(self) -> Path:
        """``conditions.json`` (the mission's condition checks)."""
        return self.path / CONDITIONS_NAME

    @property
    def events_path(self) -> Path:
        """``events.log``."""
        return self.path / EVENTS_NAME

    def write_json(self, name: str, data: object) -> Path:
        """Write ``data`` as ``<folder>/<name>`` atomically (:func:`write_json_atomic`);
        ``name`` is a plain file name such as ``summary.json``. Its path."""
        if Path(name).name != name or name in ("", ".", ".."):
            raise ValueError(f"expected a file name inside the run folder, got {name!r}")
        return write_json_atomic(self.path / name, data)

    def keep_json(self, name: str, data: object, *, tries: int = 1) -> str | None:
        """:meth:`write_json`, tried up to ``tries`` times; None once written, else why
        not (one line, also in :attr:`failures`)."""
        why = ""
        for _ in range(tries):
            try:
                self.write_json(name, data)
                return None
            except OSError as error:
                why = _why(error)
        self._failures.setdefault(name, why)
        return why

    def failed(self, name: str, error: Exception) -> str:
        """Count a write of ``name`` that failed elsewhere (the figures); why, on one line."""
        return self._failures.setdefault(name, _why(error))

    @property
    def failures(self) -> list[str]:
        """``<file>: <why>`` for each file that could not be (wholly) written."""
        tlog = [f"{TLOG_NAME}: {self.tlog.errors} writes failed, the first: {self.tlog.first_error}"]
        mcap = [f"{MCAP_NAME}: written up to its last chunk, then a write failed: {self.mcap.first_error}"]
        return ([f"{name}: {why}" for name, why in self._failures.items()] + (tlog if self.tlog.errors else [])
                + (mcap if self.mcap.errors else []))

    @property
    def incomplete(self) -> bool:
        """Whether some write into the folder failed."""
        return bool(self._failures) or self.tlog.errors > 0 or self.mcap.errors > 0

    def log_event(self, text: str, unix_time_s: float | None = None) -> None:
        """Append ``<UTC ISO time>  <text>`` to ``events.log`` (one line: newlines in
        ``text`` become spaces, control characters and bidirectional overrides escapes:
        :func:`mission.command_line.printable`) and flush it. After :meth:`close`, nothing
        is written."""
        if self._events is None:
            return
        when = self._clock() if unix_time_s is None else unix_time_s
        line = printable(" ".join(str(text).splitlines()), newlines=False)
        try:
            self._events.write(f"{utc_iso(when)}  {line}\n")
        except (OSError, ValueError) as error:
            self._failures.setdefault(EVENTS_NAME, _why(error))

    def close(self) -> None:
        """Close the tlog, the MCAP file and the events log. Safe to call twice."""
        self.tlog.close()
        self.mcap.close()
        if self._events is not None:
            try:
                self._events.close()
            except OSError as error:
                self._failures.setdefault(EVENTS_NAME, _why(error))
            self._events = None

    def discard(self) -> None:
        """Close the folder and take it away: a run that never started leaves nothing."""
        self.close()
        shutil.rmtree(self.path, ignore_errors=True)

    def __enter__(self) -> RunFolder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<RunFolder {self.path}>"


__all__ = [
    "RunFolder",
    "TlogWriter",
    "frame_length",
    "json_ready",
    "read_tlog",
    "utc_iso",
    "write_json_atomic",
]


def _umask() -> int:
    """The process's umask (reading it means setting it, so it is set straight back)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask
