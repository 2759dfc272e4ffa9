"""PX4's own MAVSDK test suite against Concord quadrotors: ``python -m tests.campaign px4 SUITE_DIR``.

SUITE_DIR is a copy of PX4-Autopilot's ``test/mavsdk_tests`` (BSD-3, kept outside this
repository; docs/testing.md says how to get one). The campaign runs it the way PX4's CI
runs it against SIH, and changes nothing the suite asserts:

- a venv of the suite's own ``requirements.txt`` (``mavsdk==4.0.6``, pytest) and pymavlink
  (what ``test_mavlink_param_validation.py`` imports), built once under ``--venv``;
- the tests PX4 CI's markers select (``--markers``, default ``multicopter or offboard or
  offboard_attitude``), collected file by file, so that a file of the suite that does not
  collect is that file's error, not the others';
- per test a fresh ``concord sitl quad`` (``--speedup``), its API link sending to a free
  loopback port, and the test run alone with the suite's own options
  ``--url udpin://127.0.0.1:PORT --speed-factor S`` under a wall-time limit;
- the validation script against a fresh vehicle of its own, each of its checks a row.

It prints a line per test as it ends, then one per file (passed of run) and the total:
passed / (run − not applicable), where a test is not applicable only when
:data:`NOT_APPLICABLE` names it with the hardware Concord does not simulate. What the
suite itself cannot run (a file that does not collect, a fixture its conftest lacks) is a
:data:`SUITE_ERROR`: listed with why, outside the share, and a failed row of its own.
"""

from __future__ import annotations

import argparse
import hashlib
import re
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

from tests.campaign.results import Results

ROOT = Path(__file__).resolve().parents[2]
PX4_CI_MARKERS = "multicopter or offboard or offboard_attitude"  #: what PX4's SIH CI runs for a quadrotor
VALIDATION = "test_mavlink_param_validation.py"
#: test node id (or file) → the hardware it needs that Concord does not simulate
NOT_APPLICABLE: dict[str, str] = {}
_CHECK = re.compile(r"^\s*\[(PASS|FAIL)\]\s+(.*)$")
_COLOUR = re.compile(r"\x1b\[[0-9;]*m")  #: the script colours PASS and FAIL for a terminal
_MISSING_FIXTURE = re.compile(r"fixture '(\w+)' not found")
#: the outcome of a test the suite itself cannot run (a file that does not collect, a fixture
#: its conftest lacks: a copy mixing versions): reported, and left out of the share
SUITE_ERROR = "suite error"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("suite", type=Path, help="a copy of PX4-Autopilot's test/mavsdk_tests")
    parser.add_argument("--speedup", type=float, default=1.0, help="the vehicles' --speedup (default 1)")
    parser.add_argument("--markers", default=PX4_CI_MARKERS, help=f"pytest -m expression (default: {PX4_CI_MARKERS})")
    parser.add_argument("-k", dest="keyword", default=None, help="pytest -k expression: only these tests")
    parser.add_argument("--venv", type=Path, default=None,
                        help="where the suite's venv lives (default: ~/.cache/concord/px4-suite-<hash>)")
    parser.add_argument("--vehicle-arg", action="append", default=[],
                        help="one more argument for concord sitl quad, e.g. --vehicle-arg=--param=MPC_XY_CRUISE=2")
    parser.add_argument("--timeout", type=float, default=900.0, help="wall seconds a test may take (default 900)")


@dataclass
class Outcome:
    """One test's (or check's) end: ``passed``, ``failed``, ``skipped``, ``error``,
    :data:`SUITE_ERROR` or ``not applicable``, and why."""

    node: str
    result: str
    why: str = ""
    wall_s: float = 0.0


def suite_venv(suite: Path, where: Path | None) -> Path:
    """The suite's venv (its requirements and pymavlink), made if it is not there yet."""
    requirements = suite / "requirements.txt"
    pins = requirements.read_text() if requirements.exists() else "mavsdk\npytest\n"
    if where is None:
        tag = hashlib.sha256(pins.encode()).hexdigest()[:12]
        where = Path.home() / ".cache" / "concord" / f"px4-suite-{tag}"
    python = where / "bin" / "python"
    if not python.exists():
        print(f"making the suite's venv in {where} ({', '.join(pins.split())} and pymavlink)", flush=True)
        subprocess.run([sys.executable, "-m", "venv", str(where)], check=True)
        wanted = ["-r", str(requirements)] if requirements.exists() else ["mavsdk", "pytest"]
        subprocess.run([str(python), "-m", "pip", "install", "-q", *wanted, "pymavlink"], check=True)
    return python


def collect(python: Path, suite: Path, markers: str, keyword: str | None) -> tuple[list[str], list[Outcome]]:
    """The test node ids the markers select, file by file; a file that does not collect is an error."""
    nodes, errors = [], []
    for file in sorted(suite.glob("test_*.py")):
        if file.name == VALIDATION:
            continue
        argv = [str(python), "-m", "pytest", "--collect-only", "-q", "-m", markers, file.name]
        if keyword:
            argv += ["-k", keyword]
        done = subprocess.run(argv, cwd=suite, capture_output=True, text=True, timeout=120)
        found = [line.strip() for line in done.stdout.splitlines() if "::" in line and not line.startswith(" ")]
        if done.returncode not in (0, 5):  # 5: nothing selected
            errors.append(Outcome(file.name, SUITE_ERROR, "does not collect: " + _first_error(done.stdout)))
        nodes += found
    return nodes, errors


def _first_error(text: str) -> str:
    for line in text.splitlines():
        if line.startswith("E ") or "Error" in line or "not found in `markers`" in line:
            return line.lstrip("E ").strip()[:200]
    return text.strip().splitlines()[-1][:200] if text.strip() else "?"


def free_port() -> int:
    """A UDP port on 127.0.0.1 that nobody holds now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Vehicle:
    """A fresh ``concord sitl quad`` whose API link sends to ``port`` (a free one unless
    given), as PX4's CI starts a fresh PX4."""

    def __init__(self, speedup: float, extra: list[str], port: int | None = None) -> None:
        self.port = port or free_port()
        argv = [sys.executable, "-m", "concord", "sitl", "quad", "--speedup", f"{speedup:g}",
                "--api-url", f"udpout:127.0.0.1:{self.port}", "--gcs-url", f"udpout:127.0.0.1:{free_port()}", *extra]
        self.proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()
        if "ready" not in line:
            self.stop()
            raise RuntimeError(f"concord sitl quad did not start: {line.strip() or self.proc.stderr.read()[-300:]}")

    def stop(self) -> None:
        """SIGTERM, then SIGKILL after 10 s."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def run_test(python: Path, suite: Path, node: str, args: argparse.Namespace) -> Outcome:
    """One test alone against a fresh vehicle, with the suite's own --url and --speed-factor;
    its outcome and message read from pytest's JUnit XML."""
    start = time.monotonic()
    try:
        vehicle = Vehicle(args.speedup, args.vehicle_arg)
    except RuntimeError as error:  # a vehicle that does not start fails its test, not the campaign
        return Outcome(node, "failed", " ".join(str(error).split())[-240:], time.monotonic() - start)
    with tempfile.TemporaryDirectory(prefix="concord-px4-") as tmp:
        report = Path(tmp) / "junit.xml"
        argv = [str(python), "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={report}", node,
                "--url", f"udpin://127.0.0.1:{vehicle.port}", "--speed-factor", f"{args.speedup:g}"]
        try:
            done = subprocess.run(argv, cwd=suite, capture_output=True, text=True, timeout=args.timeout)
        except subprocess.TimeoutExpired:
            return Outcome(node, "failed", f"over {args.timeout:g} s of wall time", time.monotonic() - start)
        finally:
            vehicle.stop()
        wall = time.monotonic() - start
        try:
            case = ElementTree.parse(report).find(".//testcase")
        except (OSError, ElementTree.ParseError):
            case = None
    if case is None:
        return Outcome(node, "error", _first_error(done.stdout + done.stderr), wall)
    for tag, result in (("failure", "failed"), ("error", "error"), ("skipped", "skipped")):
        found = case.find(tag)
        if found is not None:
            why = " ".join((found.get("message") or "").split())
            if result == "error" and _MISSING_FIXTURE.search(why):
                result, why = SUITE_ERROR, f"the suite has no fixture {_MISSING_FIXTURE.search(why).group(1)}"
            return Outcome(node, result, why[:240], wall)
    return Outcome(node, "passed", "", wall)


def run_validation(python: Path, suite: Path, args: argparse.Namespace) -> list[Outcome]:
    """``test_mavlink_param_validation.py`` against a fresh vehicle: one outcome per check."""
    script = suite / VALIDATION
    if not script.exists():
        return []
    try:
        vehicle = Vehicle(args.speedup, args.vehicle_arg)
    except RuntimeError as error:
        return [Outcome(VALIDATION, "failed", " ".join(str(error).split())[-240:])]
    try:
        done = subprocess.run([str(python), script.name, "--url", f"udpin:127.0.0.1:{vehicle.port}"], cwd=suite,
                              capture_output=True, text=True, timeout=args.timeout)
    except subprocess.TimeoutExpired:
        return [Outcome(VALIDATION, "failed", f"over {args.timeout:g} s of wall time")]
    finally:
        vehicle.stop()
    lines = _COLOUR.sub("", done.stdout).splitlines()
    out = []
    for n, line in enumerate(lines):
        match = _CHECK.match(line)
        if match:
            detail = lines[n + 1].strip() if n + 1 < len(lines) and not _CHECK.match(lines[n + 1]) else ""
            out.append(Outcome(f"{VALIDATION}::{match.group(2).strip()}",
                               "passed" if match.group(1) == "PASS" else "failed", detail[:240]))
    return out or [Outcome(VALIDATION, "error", _first_error(done.stdout + done.stderr))]


def run(args: argparse.Namespace) -> Results:
    suite = args.suite.resolve()
    results = Results(f"px4: PX4's mavsdk_tests ({suite}) against concord sitl quad at {args.speedup:g}x, "
                      f"markers '{args.markers}'")
    if not (suite / "conftest.py").exists():
        results.add("suite", f"no conftest.py in {suite}", "PX4-Autopilot's test/mavsdk_tests", False)
        return results
    python = suite_venv(suite, args.venv)
    nodes, outcomes = collect(python, suite, args.markers, args.keyword)
    print(f"{len(nodes)} tests selected; each against a fresh vehicle", flush=True)
    for node in nodes:
        outcome = Outcome(node, "not applicable", NOT_APPLICABLE[node]) if node in NOT_APPLICABLE else \
            run_test(python, suite, node, args)
        outcomes.append(outcome)
        print(f"  {outcome.result:>7}  {node}  ({outcome.wall_s:.0f} s)  {outcome.why}", flush=True)
    if args.keyword is None:
        for outcome in run_validation(python, suite, args):
            outcomes.append(outcome)
            print(f"  {outcome.result:>7}  {outcome.node}  {outcome.why}", flush=True)
    tally(results, outcomes)
    return results


def tally(results: Results, outcomes: list[Outcome]) -> None:
    """A row per file (passed of those that ran against a vehicle, and the suite's own
    errors) and the total share."""
    files: dict[str, list[Outcome]] = {}
    for o in outcomes:
        files.setdefault(o.node.split("::")[0], []).append(o)
    total = applicable = suite_errors = 0
    for name, rows in sorted(files.items()):
        passed = sum(o.result == "passed" for o in rows)
        broken = sum(o.result == SUITE_ERROR for o in rows)
        counted = sum(o.result not in ("not applicable", SUITE_ERROR) for o in rows)
        total, applicable, suite_errors = total + passed, applicable + counted, suite_errors + broken
        value = f"{passed}/{counted}" + (f" (+{broken} the suite cannot run)" if broken else "")
        results.add(name, value, "all", passed == counted and not broken)
        why = "; ".join(sorted({o.why for o in rows if o.result in ("failed", "error", SUITE_ERROR) and o.why}))
        if why:
            results.add(f"  {name}: why", why[:160], "", True)
    share = total / applicable if applicable else 0.0
    results.add("total (tests and checks)", f"{total}/{applicable} ({100 * share:.0f} %)", "≥ 90 %", share >= 0.9)
    if suite_errors:
        results.add("the suite's own errors (not counted)", suite_errors, "0", False)
