"""Where a session's output goes. Its lines: printed headless, in the station's event log
under the app, appended to the run folder's ``events.log`` either way, and problems on
stderr. Its run folder's files: ``conditions.json``, ``summary.json``, ``record.json``, the
figures it is given a way to draw and the protocol's own code; a file that cannot be
written is said on stderr, and the folder is then incomplete (its exit status says so)."""

from __future__ import annotations

import math
import shutil
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from gcs.record.live import Tee
from gcs.record.messages import log as log_message
from gcs.session.lines import progress_line, status_line
from mission import protocols
from mission.command_line import Record, emit
from mission.files.summary import RefusalTotals, RunSummary

if TYPE_CHECKING:
    from gcs.fleet_model import FleetModel
    from gcs.link import GcsLink
    from gcs.lockstep import LockstepStation
    from gcs.record.follow import RunFollower
    from gcs.record.live import LiveServer
    from gcs.record.writer import Sink
    from mission.maths.conditions import Condition
    from mission.maths.ideal import IdealRun

if TYPE_CHECKING:  # only for annotations
    from gcs.coordinator import Coordinator
    from gcs.runlog import RunFolder
    from gcs.station import Station
    from mission.files.missionfile import Mission

PROGRESS_EVERY_S = 2.0  #: wall seconds between status lines while preparing or running
MIN_STATUS_GAP_S = 0.25  #: a new sample k gets its status line, but at most this often (wall s)
#: exit status of a run that reached consensus after losing a vehicle on the way
REACHED_WITH_LOSS = 5

#: draws a run's figures: (run, run folder, summary, conditions) → the files written
Figures = Callable[["IdealRun", Path, RunSummary, list["Condition"]], list[Path]]


def trust_counts(link: GcsLink | None, station: LockstepStation | None, world: Sequence[Record | None],
                 vehicles: Sequence[Record | None]) -> RunSummary:
    """summary.json's counts of what was refused, from the ground station's ``link``, its
    seat in the world (``station``, a :class:`gcs.lockstep.LockstepStation`, or None), the
    world's own counts and each vehicle's (their exit lines, :meth:`sitl.process.SitlInstance.counts`):
    ``refused`` (the ground station's link; empty if it never listened), ``world`` and ``vehicles``."""
    from gcs.runlog import refusal_totals

    codec = station.codec if station is not None else None
    seat = {"refused": codec.refused, "refused_from": codec.refused_from} if codec is not None else None
    return {
        "refused": link.trust.refusals() if link is not None else {},
        "world": refusal_totals(*world, seat, *((v or {}).get("world") for v in vehicles)),
        "vehicles": refusal_totals(*((v or {}).get(part) for v in vehicles for part in ("gcs", "api"))),
    }


class Output:
    """The output of the session of ``command`` (see the module docstring): lines go to
    ``out`` unless ``app``; ``now`` is the station's clock and ``unix`` the run folder's."""

    def __init__(self, command: str, out: TextIO, app: bool, now: Callable[[], float],
                 unix: Callable[[], float], live: LiveServer | None = None) -> None:
        self.command, self.out, self.now, self.unix = command, out, now, unix
        self.live = live  #: the Foxglove server the run is also served on (``--foxglove``)
        self.app = app  #: under the app: nothing is printed (the app shows the event log)
        self.folder: RunFolder | None = None  #: the run folder, once made (None again if discarded)
        self.station: Station | None = None  #: whose event log the lines go to, once made
        self.follower: RunFollower | None = None  #: what writes the coordinator's run into run.mcap
        self._shown_events = 0
        self._next_status = 0.0
        self._last_status = -math.inf
        self._last_k: int | None = None
        self._said_failed: set[str] = set()  #: run-folder files whose failed write is already on stderr

    # --- lines ---------------------------------------------------------------------------------

    def say(self, text: str, *, level: str = "info") -> None:
        """Log one progress line in the station's event log (printed at once, headless, and
        appended to the run folder's events log)."""
        if self.station is None:
            self.line(text)
            return
        self.station.note(self.now(), text, level=level)
        self.emit_events()

    def line(self, line: str) -> None:
        """One progress line: printed (headless) and appended to the run folder's events log."""
        if not self.app:
            emit(line, self.out)
        if self.folder is not None:
            self.folder.log_event(line)

    def warn(self, text: str) -> None:
        """A problem: one line on stderr (headless) or a warning in the app's event log,
        and in the events log either way."""
        if self.app:
            self.say(text, level="warning")
            return
        self.stderr(text)

    def stderr(self, line: str) -> None:
        """One line on stderr, app or not (a failing write is said where it can be seen
        after the app has closed), and in the events log if that can still be written."""
        emit(f"{self.command}: {line}", sys.stderr)
        if self.folder is not None:
            self.folder.log_event(line)

    def emit_events(self) -> None:
        """Append the station's new events to events.log and run.mcap's ``/log`` and, headless, print them."""
        station = self.station
        assert station is not None, "the session is open"
        sink = self.sink if self.folder is not None else None
        for row in station.events[self._shown_events:]:
            self.line(progress_line(row))
            if sink is not None:
                when = row.wall_s if row.wall_s is not None else self.now()
                name = "concord" if row.sysid is None else f"vehicle {row.sysid}"
                sink.write("/log", "foxglove.Log", when, log_message(when, row.level, row.text, name))
        self._shown_events = len(station.events)

    def status(self, coordinator: Coordinator, model: FleetModel, now: float, wall: float, pace: float) -> None:
        """Headless, the status line when one is due at wall time ``wall`` (every
        :data:`PROGRESS_EVERY_S`, or at a new sample), with the world's ``pace`` when it is
        a number."""
        c = coordinator
        if self.app:
            return
        new_sample = c.synchronous and c.k is not None and c.k != self._last_k
        if wall >= self._next_status or (new_sample and wall - self._last_status >= MIN_STATUS_GAP_S):
            line = status_line(c, model, now)
            if line is not None:
                if math.isfinite(pace):
                    line += f"  {pace:.2f}x"
                self._next_status, self._last_status = wall + PROGRESS_EVERY_S, wall
                self._last_k = c.k
                self.line(line)

    # --- the run folder ------------------------------------------------------------------------

    @property
    def sink(self) -> Sink:
        """Where the run's messages go: run.mcap, and the live server if there is one."""
        assert self.folder is not None, "a run folder is made before anything is written in it"
        return self.folder.mcap if self.live is None else Tee(self.folder.mcap, self.live)

    def describe(self, info: Record) -> None:
        """run.mcap's metadata: the run's facts (run.json's ``info``) and the mission file's text."""
        assert self.folder is not None, "a run folder is made before it is described"
        self.sink.declare("/log", "foxglove.Log")
        self.folder.mcap.metadata("run", info)
        mission = self.folder.mission_path
        if mission.is_file():
            self.folder.mcap.metadata("mission", {"toml": mission.read_text(encoding="utf-8", errors="replace")})

    def follow(self, coordinator: Coordinator, now: Callable[[], float]) -> None:
        """Write ``coordinator``'s run into run.mcap as it goes (``now``: the station's time)."""
        from gcs.record.follow import RunFollower

        assert self.folder is not None, "a run folder is made before the coordinator"
        self.follower = RunFollower(self.sink, coordinator, now)

    def keep_conditions(self, conditions: list[Record]) -> None:
        """conditions.json, and the same in run.mcap's metadata."""
        assert self.folder is not None, "a run folder is made before the mission's conditions are kept"
        self.keep("conditions.json", conditions)
        self.folder.mcap.metadata("conditions", {"json": conditions})

    def keep(self, name: str, data: object, *, tries: int = 1) -> bool:
        """Write ``name`` into the run folder; if that fails, one line on stderr. Whether written."""
        assert self.folder is not None, "a run folder is made before anything is kept in it"
        why = self.folder.keep_json(name, data, tries=tries)
        if why is None:
            return True
        self._said_failed.add(name)
        self.stderr(f"could not write {name} in {self.folder.path}: {why}"
                    + (f" (tried {tries} times; its content is the next line)" if tries > 1 else ""))
        return False

    def keep_protocol_files(self, m: Mission, mission_path: Path | None) -> None:
        """A protocol's code read from files beside the mission file (or below it) is copied
        into the run folder at the same places beside ``mission.toml``, so that the run
        replays on its own."""
        if protocols.source(type(m.protocol)).file is None or mission_path is None:
            return
        assert self.folder is not None  # open() made it
        folder = Path(mission_path).resolve().parent
        for where in protocols.code_files(type(m.protocol)):
            try:
                inside = Path(where).relative_to(folder)
            except ValueError:
                continue  # elsewhere: a replay reads it where it is (run.json names the mission's folder)
            target = self.folder.path / inside
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(where, target)

    def discard(self) -> None:
        """Nothing ran: no folder is left behind."""
        if self.folder is not None:
            self.folder.discard()
            self.folder = None

    def say_refused(self, link: GcsLink, world: RefusalTotals) -> None:
        """Name every source whose datagrams ``link`` refused, and what the ``world`` refused."""
        for where, refusal in link.trust.refused.items():
            self.say(refusal.line(where), level="warning")
        if world["datagrams"]:
            reasons = ", ".join(f"{why} {n}" for why, n in sorted(world["by_reason"].items()))
            sources = ", ".join(sorted(world["by_source"]))
            self.say(f"the world and its links refused {world['datagrams']:,}".replace(",", " ")
                     + f" datagrams ({reasons})" + (f" from {sources}" if sources else ""), level="warning")

    def results(self, coordinator: Coordinator, interrupted: bool, facts: RunSummary,
                figures: Figures | None) -> None:
        """summary.json (the coordinator's summary, the mission time it declared consensus,
        and the session's ``facts``), record.json and the figures of ``concord mission report``."""
        from mission.command_line import json_ready, json_text

        c, folder = coordinator, self.folder
        assert folder is not None  # the results of a mission run are written in its folder
        if self.follower is not None:
            self.follower.finish()
        summary = c.outcome.summary(interrupted)
        summary["reached_at_s"] = c.outcome.reached_at
        summary.update(facts)
        if not self.keep("summary.json", summary, tries=2):
            emit(json_text(json_ready(summary)), sys.stderr)
        folder.mcap.metadata("summary", {"json": json_text(json_ready(summary))})
        record = c.outcome.record()
        # the times above are the station's now: this pair, read together, puts them on the tlog's clock
        record["clock"] = {"monotonic_s": self.now(), "unix_s": self.unix()}
        self.keep("record.json", record)
        if c.recorder.recorded and figures is not None:
            try:
                written = figures(c.outcome.run(), folder.path, summary, c.conditions)
            except OSError as error:
                self._said_failed.add("figures")
                self.stderr(f"could not write the figures in {folder.path}: {folder.failed('figures', error)}")
            except ValueError as error:
                self.warn(f"the figures could not be drawn: {error}")
            else:
                self.say("figures: " + ", ".join(p.name for p in written))

    def exit_status(self, reached: bool, lost_on_the_way: bool) -> int:
        """The exit status of a run whose folder is closed: 0 consensus reached (or nothing
        to reach), :data:`REACHED_WITH_LOSS` reached after losing a vehicle, 1 not reached;
        3 (reached) or 4 (not) when the folder is incomplete, each file that failed said."""
        assert self.folder is not None  # a run that ran keeps its folder
        if not self.folder.incomplete:
            if reached and lost_on_the_way:
                return REACHED_WITH_LOSS
            return 0 if reached else 1
        for failure in self.folder.failures:
            if failure.split(":")[0] not in self._said_failed:
                self.stderr(f"could not write {failure}")
        verdict = "consensus reached" if reached else "consensus not reached"
        self.stderr(f"the run folder {self.folder.path} is incomplete ({verdict}; exit status {3 if reached else 4})")
        return 3 if reached else 4
