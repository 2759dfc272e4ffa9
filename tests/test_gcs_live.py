"""The ground station live: ``concord up``'s session under the app's :class:`gcs.live.LiveService`,
on real vehicle processes on loopback at a speedup.

- the app (Textual's Pilot) over a live session: the fleet comes up and shows in the
  fleet table, the mission view shows the conditions, ``s`` starts the mission, ``p``
  pauses and resumes it, ``a`` aborts it, vehicle actions reach the vehicle, and quitting
  stops every process and writes the run folder;
- kill -9 of one robot mid-mission: shown lost within the link's 3 s, the mission goes on
  with the others, and the run folder's events.log records it;
- ``concord gcs`` on a pseudo-terminal, attached to a running ``concord fleet``-style fleet:
  its app shows the vehicles, arms one with ``m``, and when the ground station is killed
  (SIGKILL) the vehicle goes into its GCS-loss failsafe.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from gcs.app import make_app
from gcs.app.widgets import ModePicker
from gcs.link import LOST_AFTER_S
from gcs.live import LiveService
from gcs.session import Session
from mission.files.missionfile import load_mission
from tests.missions import ring_mission
from tests.terminal import terminal_app
from tests.test_gcs_app import screen_text

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "mission" / "examples" / "ch3-first-order.toml"  #: four robots: the quickest to start
SPEEDUP = 10.0  #: for the attached fleet (its GCS-loss failsafe in half a wall second)
#: the four-robot mission reaches consensus in about 13 simulated seconds: at 1x slow enough
#: to pause and abort it (and to lose a robot mid-mission) by hand
MISSION_SPEEDUP = 1.0


def wait_for(predicate, timeout_s: float, what: str, step_s: float = 0.05):
    """Poll ``predicate()`` until it is truthy (its value) or fail after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(step_s)
    pytest.fail(f"timed out after {timeout_s} s waiting for {what}")


async def until(pilot, predicate, timeout_s: float, what: str):
    """The Pilot's :func:`wait_for`: let the app run while waiting."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        await pilot.pause(0.1)
    events = "\n".join(e.line() for e in pilot.app.service.snapshot().events[-15:])
    pytest.fail(f"timed out after {timeout_s} s waiting for {what}; the last events:\n{events}")


@pytest.fixture
def live(tmp_path):
    """A ``concord up`` session for the four-robot mission at :data:`MISSION_SPEEDUP`,
    opened, under a LiveService (the fleet starts on its worker); closed at teardown."""
    session = Session(load_mission(MISSION), MISSION, speedup=MISSION_SPEEDUP,
                      runs_dir=tmp_path / "runs",
                      gcs_port="free", api_ports="free", app=True)
    assert session.open() is None
    service = LiveService(session)
    yield session, service
    service.close(timeout=60)
    if session.fleet is not None:
        session.fleet.stop()


def mission_state(service) -> str:
    return service.snapshot().mission.state


def heard(service, n: int) -> bool:
    """At least ``n`` vehicles have said what they are (a HEARTBEAT came)."""
    return sum(v.kind is not None and v.mode != "-" for v in service.snapshot().vehicles) >= n


@pytest.mark.timeout(150)
def test_the_app_runs_a_mission_on_real_vehicles(live):
    session, service = live
    app = make_app(service, refresh_hz=10.0)

    async def main():
        async with app.run_test(size=(80, 24)) as pilot:
            await until(pilot, lambda: heard(service, 4), 60, "the four robots on the link")
            await pilot.press("1")
            await pilot.pause(0.3)
            text = screen_text(app)
            for sysid in (1, 2, 3, 4):
                assert f"  {sysid} rover" in text, text
            await pilot.press("3")
            await pilot.pause(0.3)
            text = screen_text(app)
            assert "first-order" in text and "✓" in text and "✗" not in text, text
            await pilot.press("s")
            await until(pilot, lambda: mission_state(service) == "running", 60, "the mission running")
            await until(pilot, lambda: service.snapshot().mission.k is not None, 20, "the first sample")
            await pilot.pause(0.3)
            assert "running" in screen_text(app)
            await pilot.press("2")
            await pilot.pause(0.3)
            text = screen_text(app)
            assert all(f"{i}" in text for i in (1, 2, 3, 4)) and "robot Ø 0.34 m" in text, text
            await pilot.press("p")
            await until(pilot, lambda: mission_state(service) == "paused", 10, "paused")
            await pilot.press("p")
            await until(pilot, lambda: mission_state(service) == "running", 10, "resumed")
            await pilot.press("5")
            await pilot.pause(0.8)
            text = screen_text(app)
            assert "x(t), m" in text and "wheel speed, m/s" in text, text
            await pilot.press("a")
            await until(pilot, lambda: mission_state(service) == "aborted", 20, "aborted")
            await pilot.press("4")
            await pilot.pause(0.3)
            assert "abort" in screen_text(app).lower()
            await vehicle_actions(app, pilot, service)
            await pilot.press("q")

    asyncio.run(main())
    service.close(timeout=60)
    assert service.done.is_set()
    assert not session.fleet.running, "quitting stops every process"
    folder = session.output.folder.path
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["reached"] is False and summary["state"] == "aborted"
    events = (folder / "events.log").read_text()
    assert "vehicles ready" in events and "paused" in events and "abort" in events
    assert (folder / "traffic.tlog").stat().st_size > 10_000


def row(service, sysid: int):
    return service.snapshot().vehicle(sysid)


async def vehicle_actions(app, pilot, service) -> None:
    """On vehicle 2 through the vehicle view: its parameters fetched and one edited, a
    mode picked, return to launch, takeoff refused (a robot), disarm and arm."""
    await pilot.press("1", "down")  # the fleet table's cursor to vehicle 2
    await pilot.press("6")
    await pilot.pause(0.3)
    assert "vehicle   2 · rover" in screen_text(app), screen_text(app)
    await pilot.press("r")
    await until(pilot, lambda: row(service, 2).params_total
                and len(row(service, 2).params) == row(service, 2).params_total, 10, "vehicle 2's parameters")
    await pilot.pause(0.3)
    total = row(service, 2).params_total
    assert f"{total} of {total} received" in screen_text(app)
    name, value = row(service, 2).params[0]
    await pilot.press("enter")  # edits the first parameter
    await pilot.pause(0.2)
    await pilot.press("ctrl+u", *str(int(value) + 1), "enter")
    await until(pilot, lambda: dict(row(service, 2).params)[name] == int(value) + 1, 10, f"{name} set")
    await pilot.press("o")  # the mode picker
    await pilot.pause(0.2)
    assert isinstance(app.screen, ModePicker) and "vehicle 2: mode" in screen_text(app)
    labels = [line.strip() for line in screen_text(app).splitlines()]
    assert any("RTL" in line for line in labels)
    await pilot.press("escape", "h")  # return to launch
    await until(pilot, lambda: row(service, 2).mode == "RTL", 10, "vehicle 2 in RTL")
    await pilot.press("t")
    await pilot.pause(0.3)
    assert "vehicle 2 is a ground robot: it does not take off" in [n.message for n in app._notifications]
    await pilot.press("d")
    await until(pilot, lambda: not row(service, 2).armed, 10, "vehicle 2 disarmed")
    await pilot.press("m")
    await until(pilot, lambda: row(service, 2).armed, 10, "vehicle 2 armed")
    events = [e.text for e in service.snapshot().events if e.sysid == 2]
    for said in ("operator: request parameters", f"operator: set {name} = {int(value) + 1}", "operator: mode RTL",
                 "operator: disarm", "operator: arm"):
        assert said in events, events


@pytest.mark.timeout(150)
def test_a_robot_killed_mid_mission_is_shown_lost_and_the_mission_goes_on(live):
    session, service = live
    wait_for(lambda: heard(service, 4), 60, "the four robots")
    service.start()
    wait_for(lambda: mission_state(service) == "running" and service.snapshot().mission.k is not None, 60,
             "the mission running")
    victim = next(v for v in session.fleet.vehicles if v.sysid == 4)
    os.kill(victim.process.pid, signal.SIGKILL)
    killed = time.monotonic()
    wait_for(lambda: service.snapshot().vehicle(4).lost, LOST_AFTER_S + 2, "vehicle 4 shown lost")
    shown_after = time.monotonic() - killed
    print(f"vehicle 4 shown lost {shown_after:.2f} s after kill -9 (link time-out {LOST_AFTER_S} s)")
    assert shown_after <= LOST_AFTER_S + 0.2
    k = service.snapshot().mission.k
    wait_for(lambda: (service.snapshot().mission.k or 0) >= k + 2, 20, "two more samples without vehicle 4")
    snap = service.snapshot()
    assert snap.mission.state == "running"
    assert all(4 not in edge for edge in snap.mission.edges), snap.mission.edges
    assert any("link lost" in e.text and e.sysid == 4 for e in snap.events)
    service.abort()
    service.close(timeout=60)
    events = (session.output.folder.path / "events.log").read_text()
    assert "vehicle 4 (rover): link lost" in events and "exited with status -9" in events


@pytest.mark.timeout(120)
def test_concord_gcs_attaches_and_killing_it_puts_the_vehicle_in_failsafe(sitl_fleet, tmp_path):
    fleet = sitl_fleet(quads=0, rovers=1, speedup=SPEEDUP, ports="free")
    vehicle = fleet.vehicles[0]
    argv = [sys.executable, "-m", "concord", "gcs", "--listen", f"udpin:127.0.0.1:{vehicle.gcs_port}",
            "--speedup", str(SPEEDUP), "--runs-dir", str(tmp_path / "runs")]
    with terminal_app(argv) as app:
        app.wait_for(b"IDLE k0", 40)  # its row in the fleet table
        app.type(b"m")  # arm the selected (the only) vehicle
        time.sleep(1.0)
        app.kill()  # the ground station dies: no more heartbeats
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{vehicle.gcs_port}", source_system=254)
    texts = []
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and not any("GCS link lost" in t for t in texts):
        msg = listener.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
        if msg is not None:
            texts.append(msg.text)
    assert any("GCS link lost" in t for t in texts), texts
    heartbeat = listener.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
    assert heartbeat.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED, "armed by the app's m"
    listener.close()


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--listen", "bogus"], "--listen: expected udpin:HOST:PORT"),
        (["--mission", "/no/such/mission.toml"], "invalid mission"),
        (["--speedup", "0"], "--speedup"),
        ([], "needs a terminal"),  # stdin is not a tty under pytest's capture
        (["--networks", "0"], "--networks: expected a whole number from 1 to 40"),
        (["--networks", "2", "--listen", "udpin:127.0.0.1:65535"], "--networks 2: needs --listen udpin:HOST:PORT"),
        (["--mission", "{ring_260}"], "260 agents are on 2 MAVLink networks of 250: give --networks 2"),
    ],
)
def test_concord_gcs_refuses_bad_arguments_in_one_line(argv, says, tmp_path):
    ring = tmp_path.parent / f"{tmp_path.name}-ring.toml"
    ring.write_text(ring_mission(260))
    argv = [str(ring) if a == "{ring_260}" else a for a in argv]
    done = subprocess.run([sys.executable, "-m", "concord", "gcs", *argv, "--runs-dir", str(tmp_path)],
                          capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert done.returncode == 2 and done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], done.stderr
    assert not any(tmp_path.iterdir()), "nothing written"


@pytest.mark.timeout(150)
def test_concord_gcs_with_a_fleet_s_keys_joins_its_world_and_runs_the_mission(tmp_path):
    """The documented way to a signed fleet of one's own: ``concord fleet up`` names its key
    folder; ``concord gcs --keys DIR --world URL --mission FILE`` signs with its key, joins
    its world with the world's, and the mission reaches consensus (``s``, then ``q``)."""
    from gcs.launcher import child_environment, free_udp_ports

    mission = Path(__file__).resolve().parents[1] / "mission" / "examples" / "ch6-ismc.toml"
    (gcs_port,) = free_udp_ports(1)
    fleet = subprocess.Popen([sys.executable, "-m", "concord", "fleet", "up", "--mission", str(mission),
                              "--speedup", "5", "--gcs-port", str(gcs_port),
                              "--api-ports", "free", "--world-port", "free"],
                             stdout=subprocess.PIPE, text=True, env=child_environment())
    try:
        lines = []
        for line in fleet.stdout:
            lines.append(line)
            if " ready in " in line:
                break
        (keys,) = [line for line in lines if line.startswith("Keys:")]
        words = keys.split()
        folder, world = words[words.index("--keys") + 1], words[words.index("--world") + 1]
        argv = [sys.executable, "-m", "concord", "gcs", "--listen", f"udpin:127.0.0.1:{gcs_port}", "--keys", folder,
                "--world", world, "--mission", str(mission), "--speedup", "5", "--runs-dir", str(tmp_path / "runs")]
        with terminal_app(argv, cols=120, rows=40) as app:
            app.wait_for(b"IDLE k0", 40, count=4)  # every vehicle heard: signed, admitted
            app.type(b"s")
            app.wait_for(b"DONE", 60, count=4)
            app.type(b"q")
            out, code = app.finish(60)
        summary = json.loads((Path(out.strip().splitlines()[-1].strip()) / "summary.json").read_text())
        assert code == 0 and summary["reached"] and summary["lockstep"], out[-2000:]
        assert summary["link"]["unsigned"] == 0 and summary["link"]["bad_signature"] == 0
    finally:
        fleet.terminate()
        fleet.wait(20)
