"""``concord up``: bring up a fleet for a mission, run the mission from the ground station, stop.

``concord up [MISSION.toml] [--speedup X] [--headless] [--runs-dir DIR]`` (and, for tests
and for running beside another ground station, ``--gcs-port PORT|free --api-ports
BASE|free`` as for ``concord fleet up``):

1. loads the mission file (without one, the embedded default, :data:`DEFAULT_MISSION`:
   Chapter 6's fleet of three Qbots and one ISMC Qball-X4, a graph drawn at random from
   four with spanning trees at every interaction instant, dwell time 5 s) and checks its
   conditions (a failing one stops it here unless ``--override``);
2. makes the run folder ``DIR/<UTC timestamp>/`` (:class:`gcs.runlog.RunFolder`) with the
   mission file, and opens the ground station's link (:class:`gcs.link.GcsLink`) on the
   fleet's GCS port with the .tlog of all traffic, before any vehicle starts, so that no
   frame goes unrecorded and the port is ours;
3. starts one ``concord sitl`` process per agent (:meth:`gcs.launcher.FleetSpec.from_mission`
   at the speedup) and waits for their ready lines;
4. runs a loop that waits on the link's socket (``select``, at most 20 ms, so the
   coordinator steps at 50 Hz or more) and feeds every message to the fleet model
   (:class:`gcs.fleet_model.FleetModel`) and the coordinator
   (:class:`gcs.coordinator.Coordinator`): prepare (arm, quadrotors to their safety
   height), start, run until consensus or the mission's ``duration_s``, then a moment
   more for the vehicles to confirm the end of the mission;
5. stops every process it started — also on Ctrl-C, SIGTERM, SIGHUP and on an exception
   (and, should this process be killed outright, the launcher's ``PR_SET_PDEATHSIG`` stops
   them) — and writes ``conditions.json``, ``summary.json`` (the fields of ``concord
   mission simulate --json``, from :meth:`Coordinator.summary`, plus ``reached_at_s``,
   the mission time the coordinator declared consensus), ``record.json``
   (:meth:`Coordinator.record`), ``events.log`` (every event, as it happened) and the
   PNG figures and ``summary.md`` of ``concord mission report`` (:mod:`concord.report` on
   :meth:`Coordinator.run`).

Output: progress lines on stdout — the coordinator's events (state changes, warnings,
lost and recovered vehicles; a vehicle's STATUSTEXT warning that only repeats an earlier
one with other numbers within :data:`REPEAT_QUIET_S` goes to events.log alone), a status
line at each sample k of a synchronous protocol (at most every :data:`MIN_STATUS_GAP_S`
wall seconds) and every :data:`PROGRESS_EVERY_S` wall seconds (k, t_k and the graph, or
the broadcasts so far against periodic sampling; the disagreement max‖x_i − x_j‖), and
the verdict — and the run folder's path as the **last** line. Exit status 0 only if consensus was reached;
1 if it was not (expired, failed, interrupted, every vehicle gone) or the run could not be
made (a port taken, a vehicle that would not start); 2 for bad flags or a bad mission file
(one line on stderr).

The heartbeat. The vehicles count their GCS-loss failsafe (``COM_DL_LOSS_T``, 5 s) in
simulated time, so the link's own HEARTBEAT goes out every ``1 / speedup`` wall seconds
(``GcsLink(heartbeat_period_s=...)``): once a simulated second at any speedup.

Without ``--headless`` the terminal app would open; it is not built yet, so ``concord up``
says so in one line and does the headless run.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from importlib import resources
from pathlib import Path
from queue import Empty, SimpleQueue
from typing import Any, TextIO

from concord.args import port_choice_arg, speedup_arg
from mission import ports
from mission.vehicle_args import read_signing_key

_PROG = "concord up"
#: the embedded default mission: the file in ``mission/examples`` (package data)
DEFAULT_MISSION = "ch6-ismc.toml"
DEFAULT_RUNS_DIR = "runs"
PROGRESS_EVERY_S = 2.0  #: wall seconds between status lines while preparing or running
#: a vehicle's event that repeats one printed less than this many wall seconds ago but for
#: its numbers (a vehicle's "Falling behind: 54 late steps" every few seconds) goes only to
#: the events log, not to stdout
REPEAT_QUIET_S = 10.0
MIN_STATUS_GAP_S = 0.25  #: a new sample k gets its status line, but at most this often (wall s)
STEP_S = 0.02  #: the longest wait for the socket: the coordinator steps at ≥ 50 Hz
LINGER_S = 3.0  #: wall seconds, at most, for the vehicles to confirm the end of the mission
#: wall seconds allowed on top of the mission's duration (at the speedup) for bringing the
#: fleet up and preparing it; the coordinator's own time-outs come first
SLACK_WALL_S = 120.0
NO_APP_LINE = "concord up: the terminal app is not available yet; running headless (as with --headless)"


def default_mission_path() -> Path:
    """The embedded default mission's file (:data:`DEFAULT_MISSION`, shipped with ``mission``)."""
    return Path(os.fspath(resources.files("mission") / "examples" / DEFAULT_MISSION))


def add_up_parser(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``concord up`` to the ``concord`` subcommands; its errors are one line, exit 2."""
    up = commands.add_parser(
        "up",
        help="bring up a fleet and run a consensus mission from the ground station (headless for now)",
        description="Start one vehicle process per agent of MISSION (default: the embedded "
        f"Chapter 6 mission, mission/examples/{DEFAULT_MISSION}), prepare them, run the mission "
        "from the ground station until consensus or its duration, stop every process, and write "
        "a run folder (tlog, mission, conditions, summary.json, events, figures). Prints progress "
        "and, last, the run folder's path. Exit 0 only if consensus was reached. The terminal app "
        "is not built yet: without --headless it says so and runs headless.",
    )
    up.add_argument("mission", nargs="?", metavar="MISSION.toml",
                    help=f"mission file (default: the embedded {DEFAULT_MISSION})")
    up.add_argument("--speedup", type=speedup_arg, default=1.0, metavar="X",
                    help="simulated seconds per wall second (default 1)")
    up.add_argument("--headless", action="store_true",
                    help="no terminal app: progress lines, the run folder's path last (the app is "
                    "not built yet, so this is what runs either way)")
    up.add_argument("--runs-dir", default=DEFAULT_RUNS_DIR, metavar="DIR",
                    help=f"where the run folder DIR/<UTC timestamp>/ is made (default ./{DEFAULT_RUNS_DIR})")
    up.add_argument("--override", action="store_true",
                    help="run the mission even if its convergence conditions fail (recorded)")
    up.add_argument("--signing-key", metavar="FILE",
                    help="MAVLink 2 signing key file (64 hex digits) for the vehicles and the ground station")
    up.add_argument("--gcs-port", type=port_choice_arg, default=ports.GCS_PORT, metavar="PORT|free",
                    help=f"UDP port the ground station listens on and every vehicle sends to "
                    f"(default {ports.GCS_PORT}); free: pick a free one")
    up.add_argument("--api-ports", type=port_choice_arg, default=None, metavar="BASE|free",
                    help=f"API link of instance N to BASE + N (default {ports.API_BASE_PORT}); free: pick free ones")
    up.set_defaults(run=up_command)
    return up


def _fail(message: str, code: int = 2) -> int:
    """Print a one-line error and return ``code``."""
    print(f"{_PROG}: error: {message}", file=sys.stderr)
    return code


def up_command(args: argparse.Namespace) -> int:
    """Run ``concord up``; returns the exit status (0 only if consensus was reached)."""
    from mission.missionfile import MissionError, load_mission

    path = Path(args.mission) if args.mission is not None else default_mission_path()
    try:
        mission = load_mission(path)
    except MissionError as error:
        return _fail(f"invalid mission: {error}")
    key = None
    if args.signing_key is not None:
        try:
            key = read_signing_key(args.signing_key)
        except ValueError as error:
            return _fail(f"--signing-key: {error}")
    runs_dir = Path(args.runs_dir)
    if runs_dir.exists() and not runs_dir.is_dir():
        return _fail(f"--runs-dir: {runs_dir} is not a folder")
    if not args.headless:
        print(NO_APP_LINE, flush=True)
    session = Session(mission, path, speedup=args.speedup, runs_dir=runs_dir, override=args.override,
                      gcs_port=args.gcs_port, api_ports=args.api_ports, signing_key_file=args.signing_key,
                      signing_key=key, default=args.mission is None)
    return session.run()


def status_line(coordinator: Any, model: Any, now: float) -> str | None:
    """The periodic progress line for the coordinator's state at wall time ``now``, or None
    when there is nothing to say (idle, or a final state)."""
    c = coordinator
    state = c.state
    if state == "preparing":
        parts = []
        for sysid, v in c.vehicles.items():
            vs = model.vehicles.get(sysid)
            if vs is None:
                parts.append(f"{sysid}: not heard")
            elif not vs.armed:
                parts.append(f"{sysid}: disarmed")
            elif v.kind == "quad":
                z = float(vs.pos_enu_m[2])
                parts.append(f"{sysid}: {z:.2f} m" if math.isfinite(z) else f"{sysid}: armed")
            else:
                parts.append(f"{sysid}: armed")
        return "preparing: " + ", ".join(parts)
    if state == "starting":
        return "starting: loading the mission on every vehicle"
    if state not in ("running", "paused"):
        return None
    tau = c.mission_time(now) or 0.0
    spread = c.disagreement()
    spread_text = f"{spread:.3f} m" if math.isfinite(spread) else "-"
    head = f"t = {tau:7.2f} s  {state}"
    if c.synchronous:
        detail = "no sample yet" if c.k is None else f"k = {c.k}, t_k = {c.t_k:.2f} s, G{c.graph_index}"
        due = c.time_to_next_sample(now)
        if due is not None:
            detail += f", next in {due:.2f} s"
    else:
        sent = sum(c.broadcasts.values())
        periodic = sum(c.periodic_broadcasts().values())
        detail = f"broadcasts {sent} (periodic sampling: {periodic})"
    lost = sorted(c.lost)
    tail = f"  lost: {', '.join(map(str, lost))}" if lost else ""
    return f"{head}  {detail}  spread {spread_text}{tail}"


def verdict_line(coordinator: Any, interrupted: bool = False) -> str:
    """The last progress line before the run folder's path: whether consensus was reached."""
    c = coordinator
    spread = c.disagreement()
    spread_text = f"; spread {spread:.3f} m" if math.isfinite(spread) else ""
    if c.reached_at is not None:
        return (f"consensus reached at t = {c.reached_at:.2f} s (the criterion held from "
                f"{c.consensus_since:.2f} s){spread_text}")
    if interrupted:
        return f"consensus not reached: interrupted ({c.state}){spread_text}"
    if c.state == "failed":
        return f"consensus not reached: failed: {c.error}"
    if c.state == "expired":
        return f"consensus not reached within the mission's {c.mission.duration_s:g} s{spread_text}"
    return f"consensus not reached ({c.state}){spread_text}"


class Session:
    """One ``concord up`` run: the run folder, the link, the fleet, the model, the
    coordinator and the loop that drives them (see the module docstring).

    Parameters
    ----------
    mission
        The loaded mission; ``mission_path`` its file (copied into the run folder).
    speedup
        Simulated seconds per wall second, for the vehicles and the coordinator.
    runs_dir
        Where the run folder is made.
    override
        Run although the mission's conditions fail (recorded).
    gcs_port, api_ports
        Port choices for :meth:`gcs.launcher.FleetSpec.from_mission` (a number or ``"free"``).
    signing_key_file, signing_key
        The fleet's signing key: the file for the vehicles, its 32 bytes for the link.
    default
        Whether the mission is the embedded default (said in the output and ``run.json``).
    out
        Where progress lines go (stdout).
    """

    def __init__(self, mission: Any, mission_path: Path, *, speedup: float = 1.0,
                 runs_dir: Path = Path(DEFAULT_RUNS_DIR), override: bool = False,
                 gcs_port: int | str = ports.GCS_PORT, api_ports: int | str | None = None,
                 signing_key_file: str | None = None, signing_key: bytes | None = None,
                 default: bool = False, out: TextIO | None = None) -> None:
        self.mission, self.mission_path = mission, Path(mission_path)
        self.speedup, self.runs_dir, self.override = float(speedup), Path(runs_dir), override
        self.gcs_port, self.api_ports = gcs_port, api_ports
        self.signing_key_file, self.signing_key = signing_key_file, signing_key
        self.default = default
        self.out = out if out is not None else sys.stdout
        self.fleet = self.link = self.model = self.coordinator = self.folder = None
        self.interrupted = False
        self._exits: SimpleQueue = SimpleQueue()
        self._shown_events = 0
        self._next_status = 0.0
        self._last_status = -math.inf
        self._last_k: int | None = None
        self._repeats: dict[tuple, float] = {}  #: an event's text without its numbers → when last printed
        self._quieted = 0
        self._stopping_processes = False
        self._processes_stopped = False
        self._signals_seen = 0

    # --- output ------------------------------------------------------------------------------

    def say(self, text: str, *, log: bool = True) -> None:
        """Print one progress line (and append it to the run folder's events log)."""
        print(text, file=self.out, flush=True)
        if log and self.folder is not None:
            self.folder.log_event(text)

    def warn(self, text: str) -> None:
        """Print a problem as one line on stderr (and append it to the events log)."""
        print(f"{_PROG}: {text}", file=sys.stderr, flush=True)
        if self.folder is not None:
            self.folder.log_event(text)

    # --- signals -----------------------------------------------------------------------------

    def _on_signal(self, signum: int, frame: Any) -> None:
        """SIGINT, SIGTERM, SIGHUP: stop the run (KeyboardInterrupt), but never interrupt the
        stopping of the processes; a second one while the files are written skips the rest."""
        self._signals_seen += 1
        if self._stopping_processes:
            return
        if self._signals_seen == 1 or self._processes_stopped:
            raise KeyboardInterrupt

    def _install_signals(self) -> dict:
        handled = [signal.SIGINT, signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
        previous = {}
        for s in handled:
            try:
                if signal.getsignal(s) is signal.SIG_IGN:  # e.g. SIGHUP under nohup: keep ignoring it
                    continue
                previous[s] = signal.signal(s, self._on_signal)
            except ValueError:  # not the main thread (called from a test's thread): leave them
                break
        return previous

    # --- the run -----------------------------------------------------------------------------

    def run(self) -> int:
        """Do the whole run; the exit status. The run folder's path is the last line printed
        (when a folder was made)."""
        previous = self._install_signals()
        try:
            return self._run()
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)

    def _run(self) -> int:
        from gcs.coordinator import ConditionsFailed, Coordinator
        from gcs.fleet_model import FleetModel
        from gcs.launcher import Fleet, FleetError, FleetSpec, FleetStartError
        from gcs.link import GcsLink, LinkError
        from gcs.runlog import RunFolder

        m = self.mission
        try:
            spec = FleetSpec.from_mission(m, speedup=self.speedup, gcs_port=self.gcs_port, api_ports=self.api_ports,
                                          signing_key=self.signing_key_file)
        except FleetError as error:
            return _fail(str(error))
        gcs_port = spec.vehicles[0].gcs_port
        self.model = FleetModel()
        try:
            try:
                self.folder = RunFolder.create(self.runs_dir, self.mission_path, info={
                    "command": "concord up", "argv": sys.argv[1:], "speedup": self.speedup,
                    "default_mission": self.default, "gcs_port": gcs_port,
                    "vehicles": [{"sysid": v.sysid, "kind": v.kind, "api_port": v.api_port} for v in spec.vehicles],
                })
            except OSError as error:
                return _fail(f"cannot make a run folder in {self.runs_dir}: {error}", 1)
            listen = f"udpin:{ports.LOOPBACK}:{gcs_port}"
            try:
                self.link = GcsLink(listen, signing_key=self.signing_key, tlog=self.folder.tlog,
                                    heartbeat_period_s=1.0 / self.speedup)
            except LinkError as error:
                self.warn(f"cannot listen on the GCS port: {error} (another ground station? try --gcs-port free)")
                return 1
            self.coordinator = Coordinator(m, self.link, self.model, speedup=self.speedup, override=self.override)
            which = "the embedded default mission " if self.default else ""
            self.say(f"{which}{m.name} ({m.protocol}, {len(m.agents)} agents, {m.duration_s:g} s) "
                     f"from {self.mission_path}")
            for condition in self.coordinator.conditions:
                self.say(condition.line())
            self.folder.write_json("conditions.json", [c.as_dict() for c in self.coordinator.conditions])
            if self.coordinator.failing_conditions() and not self.override:
                self.say("not started: the mission's conditions fail (--override runs it anyway)")
                return 1
            self.fleet = Fleet(spec, on_exit=self._exits.put)
            kinds = ", ".join(f"{v.sysid} {v.kind}" for v in spec.vehicles)
            self.say(f"starting {len(spec)} vehicle processes ({kinds}) at {self.speedup:g}x; "
                     f"ground station on udp {ports.LOOPBACK}:{gcs_port}")
            try:
                self.fleet.start()
            except FleetStartError as error:
                self.warn(str(error))
                return 1
            self.say(f"{len(self.fleet)} vehicles ready in {self.fleet.start_s:.1f} s")
            try:
                self._drive()
            except ConditionsFailed as error:  # prepare() checks them again (checked above already)
                self.warn(f"not started: {error}")
        except KeyboardInterrupt:
            self.interrupted = True
        finally:
            code = self._finish()
        return code

    def _drive(self) -> None:
        """Prepare, start and run the mission to its end, then let the vehicles confirm it."""
        from gcs.coordinator import FINAL_STATES

        c = self.coordinator
        now = time.monotonic()
        self._pump(now)
        deadline = now + self.mission.duration_s / self.speedup + SLACK_WALL_S
        c.prepare(now)
        c.start(now)
        self._report(now)
        while c.state not in FINAL_STATES:
            now = self._wait()
            self._pump(now)
            c.step(now)
            self._report(now)
            if c.state in FINAL_STATES:
                break
            if not self.fleet.running:
                self.warn("every vehicle process has exited")
                c.abort(now)
                return
            if now > deadline:
                self.say(f"{SLACK_WALL_S:g} s of wall time over the mission's duration: aborting")
                c.abort(now)
                break
        end = time.monotonic() + LINGER_S
        while time.monotonic() < end and self.fleet.running and not self._settled():
            now = self._wait()
            self._pump(now)
            c.step(now)
            self._report(now)

    def _settled(self) -> bool:
        """Every vehicle has confirmed the end of the mission and shows the mode asked for."""
        return all(v.ended is None and v.want_mode is None and v.land_at is None
                   for v in self.coordinator.vehicles.values())

    def _wait(self) -> float:
        """Wait for the link's socket to be readable, at most :data:`STEP_S` (less when a
        sample or a delivery, or our heartbeat, is due sooner); the time then."""
        import select

        now = time.monotonic()
        timeout = min(STEP_S, max(0.001, self.link.heartbeat_period_s / 2))
        due = self.coordinator.next_due()
        if due is not None:
            timeout = max(0.0, min(timeout, due - now))
        try:
            select.select([self.link.fileno()], [], [], timeout)
        except InterruptedError:
            pass
        return time.monotonic()

    def _pump(self, now: float) -> None:
        """Take in everything received, tick the link, and report its events and the
        processes that exited."""
        link, model, c = self.link, self.model, self.coordinator
        while True:
            for sysid, msg in link.poll(now):
                model.update(sysid, msg, now)
                c.handle(sysid, msg, now)
            if not link.more:
                break
        for event in link.tick(now):
            agent = {a.id: a for a in self.mission.agents}.get(event.sysid)
            who = f"vehicle {event.sysid} ({agent.kind})" if agent else f"system {event.sysid} (not in the mission)"
            what = {"new": "heard on the GCS link", "lost": "link lost", "recovered": "link recovered"}[event.kind]
            self.say(f"{who}: {what}" + (f", {event.detail}" if event.detail else ""))
        while True:
            try:
                v = self._exits.get_nowait()
            except Empty:
                break
            tail = v.stderr_tail(1)
            self.say(f"vehicle {v.describe()} exited with status {v.returncode}"
                     + (f" (its stderr ends: {tail})" if tail else ""))

    def _report(self, now: float) -> None:
        """Print the coordinator's new events, and a status line when one is due."""
        c = self.coordinator
        for event in c.events[self._shown_events:]:
            line = event.line().strip()
            key = (event.sysid, event.level, "".join(ch for ch in event.text if not ch.isdigit()))
            last = self._repeats.get(key)
            relayed = event.level == "warning" and event.text.startswith(f"vehicle {event.sysid}: ")
            if relayed and last is not None and now - last < REPEAT_QUIET_S:
                if self.folder is not None:  # said again within the window: the log has it, stdout not
                    self.folder.log_event(line)
                self._quieted += 1
                continue
            self._repeats[key] = now
            self.say(line)
        self._shown_events = len(c.events)
        new_sample = c.synchronous and c.k is not None and c.k != self._last_k
        if now >= self._next_status or (new_sample and now - self._last_status >= MIN_STATUS_GAP_S):
            line = status_line(c, self.model, now)
            if line is not None:
                self._next_status, self._last_status = now + PROGRESS_EVERY_S, now
                self._last_k = c.k
                self.say(line)

    # --- the end -----------------------------------------------------------------------------

    def _finish(self) -> int:
        """Stop every process, close the link, write the run folder; the exit status."""
        self._stopping_processes = True
        try:
            if self.fleet is not None:
                self.fleet.stop()
            if self.link is not None:
                self.link.close()
        finally:
            self._stopping_processes = False
            self._processes_stopped = True
        c = self.coordinator
        if self.folder is None:
            return 1
        reached = False
        try:
            if c is not None:
                if self._shown_events < len(c.events):
                    self._report(time.monotonic())
                if self.interrupted:
                    self.say("interrupted: every vehicle process stopped")
                reached = c.reached_at is not None
                self._write_results()
                self.say(verdict_line(c, self.interrupted))
        except KeyboardInterrupt:
            self.say("interrupted again: the run folder may be incomplete")
        finally:
            self.folder.close()
            print(self.folder.path, file=self.out, flush=True)
        return 0 if reached else 1

    def _write_results(self) -> None:
        """summary.json, record.json and the figures of ``concord mission report``."""
        from gcs.coordinator import CoordinatorError

        c, folder = self.coordinator, self.folder
        recorded = True
        try:
            summary = c.summary()
        except CoordinatorError:  # never started: nothing recorded
            recorded = False
            summary = {"name": self.mission.name, "protocol": self.mission.protocol, "model": "mavlink",
                       "duration_s": self.mission.duration_s, "reached": False, "time_to_consensus_s": None,
                       "conditions": [x.as_dict() for x in c.conditions], "state": c.state,
                       "mission_id": c.mission_id, "speedup": self.speedup, "override": c.override_used,
                       "lost": sorted(c.lost)}
            if c.error:
                summary["error"] = c.error
        summary["reached_at_s"] = c.reached_at
        summary["interrupted"] = self.interrupted
        if self.link is not None:
            summary["link"] = {k: self.link.counters[k] for k in ("rx_frames", "tx_frames", "kernel_dropped",
                                                                  "bad_crc", "tx_errors")}
        folder.write_json("summary.json", summary)
        events = [e.as_dict() for e in c.events]
        if recorded:
            folder.write_json("record.json", c.record())
            from concord.report import write_report

            try:
                written = write_report(c.run(), folder.path, summary, c.conditions)
            except (OSError, ValueError) as error:
                self.warn(f"the figures could not be written: {error}")
            else:
                self.say("figures: " + ", ".join(p.name for p in written))
        else:
            folder.write_json("record.json", {"mission": self.mission.name, "state": c.state, "error": c.error,
                                              "events": events})


__all__ = ["DEFAULT_MISSION", "Session", "add_up_parser", "default_mission_path", "status_line", "up_command",
           "verdict_line"]
