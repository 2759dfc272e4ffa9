"""The ground station's terminal app (gcs.app) under Textual's Pilot, against the
FakeService and a RecordedService: each view shows what it should at 80×24 and 200×50,
each key and each command-palette entry calls the service's action, and nothing raises at
80×24 with an empty, a half-known or a failing service."""

from __future__ import annotations

import asyncio
import json
import math
from dataclasses import replace

import pytest
from textual.widgets import TabbedContent

from gcs.app import FakeService, FleetService, FleetSnapshot, RecordedService, make_app
from gcs.app.canvas import CELL_ASPECT, draw_arena, fit_scale, heading_glyph
from gcs.app.service import ServiceError, demo_snapshot
from gcs.app.snapshot import EventRow, MissionSnapshot, VehicleRow
from gcs.app.widgets import EventLog, FleetTable

SIZES = [(80, 24), (200, 50)]


def screen_text(app) -> str:
    """What the terminal shows now, as plain text."""
    return "\n".join(strip.text for strip in app.screen._compositor.render_strips())


def drive(service, size, script, refresh_hz: float = 20.0):
    """Run ``script(app, pilot)`` (a coroutine function) in the app over ``service``."""
    app = make_app(service, refresh_hz=refresh_hz)

    async def main():
        async with app.run_test(size=size) as pilot:
            await pilot.pause()
            await script(app, pilot)

    asyncio.run(main())
    return app


async def view(app, pilot, key: str) -> str:
    """Press a view's key and return the screen."""
    await pilot.press(key)
    await pilot.pause(0.1)
    return screen_text(app)


@pytest.mark.parametrize("size", SIZES)
def test_fleet_view_lists_every_vehicle(size):
    async def script(app, pilot):
        text = await view(app, pilot, "1")
        assert app.query_one(TabbedContent).active == "fleet"
        for column in ("id", "kind", "mode", "arm", "batt", "x,y,z m", "hdg°", "link", "loss", "consensus"):
            assert column in text
        for line in ("1   rover  Offboard  yes  87%   -0.60,-0.46,0.0  29    0.2s  0.0%  RUNNING k12",
                     "4   quad   Offboard  yes  64%   +0.48,+0.48,0.3  -135  LOST  4.0%  RUNNING k11"):
            assert line in text
    drive(FakeService(), size, script)


@pytest.mark.parametrize("size", SIZES)
def test_map_view_draws_agents_targets_edges_and_scale(size):
    async def script(app, pilot):
        text = await view(app, pilot, "2")
        for agent in ("↗1", "↖2", "↓3", "↙4"):  # heading arrow + id
            assert agent in text
        assert "+" in text and "·" in text and "." in text
        assert "1 m" in text and "robot Ø 0.34 m" in text
        if size == (200, 50):  # a disc covers several columns: drawn to scale
            assert text.count("░") > 20
    drive(FakeService(), size, script)


@pytest.mark.parametrize("size", SIZES)
def test_mission_view_shows_protocol_sampling_and_every_condition(size):
    async def script(app, pilot):
        text = await view(app, pilot, "3")
        for part in ("ch6-ismc", "heterogeneous-ismc", "running", "t = 61.50 s of 120 s", "k = 12",
                     "t_k = 60.00 s", "next sample in 3.50 s", "graph G2 of 4",
                     "broadcasts 48 (periodic sampling: 48)", "max‖x_i − x_j‖ = 1.270 m",
                     "✓ Theorem 6.1 (6.12)", "τ_d = 5.00 s ≥ 1.84 s", "✓ Assumption 6.2",
                     "✗ Lemma 6.3 (6.20)", "k_s = 0.20 < 0.25"):
            assert part in text, part
        assert any(block in text for block in "▁▂▃▄▅▆▇█")  # the disagreement over time
    drive(FakeService(), size, script)


def test_mission_view_event_triggered_shows_broadcasts_saved():
    snap = demo_snapshot()
    snap = replace(snap, mission=replace(snap.mission, protocol="event-triggered", synchronous=False,
                                         broadcasts=31, periodic_broadcasts=120, k=None))

    async def script(app, pilot):
        text = await view(app, pilot, "3")
        assert "broadcasts 31 (periodic sampling: 120, 89 saved)" in text
        assert "k = " not in text
    drive(FakeService(snap), (80, 24), script)


@pytest.mark.parametrize("size", SIZES)
def test_event_log_shows_events_and_appends_new_ones_once(size):
    service = FakeService()

    async def script(app, pilot):
        text = await view(app, pilot, "4")
        for event in service.current.events:
            assert event.text in text
        assert "58.20  [4] vehicle 4 lost" in text
        new = EventRow(6, "info", "vehicle 4 recovered", mission_s=60.1, sysid=4)
        service.current = replace(service.current, events=service.current.events + (new,))
        await pilot.pause(0.3)  # several refreshes
        assert "vehicle 4 recovered" in screen_text(app)
        assert len(app.query_one(EventLog).lines) == 7
    drive(service, size, script)


def test_views_follow_new_snapshots():
    service = FakeService()

    async def script(app, pilot):
        rows = list(service.current.vehicles)
        rows[0] = replace(rows[0], battery_pct=42.0, mode="Hold")
        service.current = replace(service.current, vehicles=tuple(rows))
        await pilot.pause(0.3)
        text = screen_text(app)
        assert "42%" in text and "Hold" in text
        service.current = replace(service.current, vehicles=tuple(rows[1:]))
        await pilot.pause(0.3)
        assert "42%" not in screen_text(app)
    drive(service, (80, 24), script)


@pytest.mark.parametrize("size", SIZES)
def test_keys_call_the_service(size):
    service = FakeService()

    async def script(app, pilot):
        await pilot.press("s")
        await pilot.press("p")  # running: pause
        await pilot.pause()
        assert "paused" in screen_text(app)
        await pilot.press("p")  # paused: resume
        await pilot.press("a")
        await pilot.press("m", "l", "d")  # the selected vehicle: the first row
        await pilot.press("down")  # select vehicle 2
        await pilot.pause()
        await pilot.press("m")
        await pilot.pause()
    drive(service, size, script)
    assert service.calls == [("start",), ("pause",), ("resume",), ("abort",),
                             ("arm", 1), ("land", 1), ("disarm", 1), ("arm", 2)]


def test_view_keys_switch_tabs():
    async def script(app, pilot):
        tabs = app.query_one(TabbedContent)
        for key, tab in (("2", "map"), ("3", "mission"), ("4", "events"), ("1", "fleet")):
            await pilot.press(key)
            await pilot.pause()
            assert tabs.active == tab
    drive(FakeService(), (80, 24), script)


def test_q_quits():
    async def script(app, pilot):
        await pilot.press("q")
        await pilot.pause()
        assert app._exit
    drive(FakeService(), (80, 24), script)


@pytest.mark.parametrize("command, call", [("Start mission", ("start",)), ("Abort mission", ("abort",)),
                                           ("Pause or resume", ("pause",)), ("Arm vehicle", ("arm", 1)),
                                           ("Land vehicle", ("land", 1)), ("Disarm vehicle", ("disarm", 1))])
def test_command_palette_runs_each_action(command, call):
    service = FakeService()

    async def script(app, pilot):
        await pilot.press("ctrl+p")
        await pilot.pause()
        await pilot.press(*command)
        await pilot.pause(0.5)
        await pilot.press("enter")
        await pilot.pause(0.2)
    drive(service, (80, 24), script)
    assert service.calls == [call]


def test_command_palette_switches_views():
    async def script(app, pilot):
        await pilot.press("ctrl+p")
        await pilot.pause()
        await pilot.press(*"Show map view")
        await pilot.pause(0.5)
        await pilot.press("enter")
        await pilot.pause(0.2)
        assert app.query_one(TabbedContent).active == "map"
    drive(FakeService(), (80, 24), script)


def test_a_refused_action_is_shown_not_raised():
    service = FakeService(fail=["start"])

    async def script(app, pilot):
        await pilot.press("s")
        await pilot.pause(0.2)
        assert [n.message for n in app._notifications] == ["cannot start now"]
        assert app.is_running
    drive(service, (80, 24), script)
    assert service.calls == [("start",)]


class _Broken(FakeService):
    def snapshot(self):
        raise RuntimeError("worker died")


def test_a_failing_snapshot_is_reported_once():
    async def script(app, pilot):
        await pilot.pause(0.3)
        assert app.is_running
        assert len(app._notifications) == 1
    drive(_Broken(), (80, 24), script)


EMPTY = FleetSnapshot()
HALF_KNOWN = FleetSnapshot(
    vehicles=(VehicleRow(7), VehicleRow(8, "quad", lost=True, diameter_m=0.34)),
    mission=MissionSnapshot(state="preparing", synchronous=False, edges=((7, 8), (8, 9))),
    events=(EventRow(0, "error", "x" * 300),),
)


@pytest.mark.parametrize("snapshot", [EMPTY, HALF_KNOWN, demo_snapshot()], ids=["empty", "half-known", "demo"])
def test_nothing_raises_at_80x24(snapshot):
    async def script(app, pilot):
        for key in "1234":
            await view(app, pilot, key)
        await pilot.press("s", "p", "p", "a", "m", "d", "l")
        await pilot.pause()
    drive(FakeService(snapshot), (80, 24), script)


def test_the_services_meet_the_interface():
    assert isinstance(FakeService(), FleetService)
    assert isinstance(RecordedService([(0.0, EMPTY)]), FleetService)


def _recording():
    base = demo_snapshot()
    return [(float(t), replace(base, mission=replace(base.mission, mission_s=float(t), k=t)))
            for t in range(0, 10, 2)]


def test_recorded_service_plays_back_on_its_clock():
    now = [100.0]
    rec = RecordedService(_recording(), speed=2.0, clock=lambda: now[0])
    assert rec.snapshot().mission.k == 0
    now[0] += 1.5  # 3 recorded seconds
    assert rec.snapshot().mission.k == 2
    rec.pause()
    now[0] += 10
    assert rec.snapshot().mission.k == 2 and rec.snapshot().mission.state == "paused"
    rec.resume()
    now[0] += 1.0
    assert rec.snapshot().mission.k == 4 and rec.snapshot().mission.state == "running"
    now[0] += 100
    assert rec.snapshot().mission.k == 8  # stays at the end
    rec.start()
    assert rec.snapshot().mission.k == 0
    rec.abort()
    assert rec.snapshot().mission.k == 8
    rec.arm(3)
    assert rec.calls[-1] == ("arm", 3)
    with pytest.raises(ValueError):
        RecordedService([])


def test_recorded_service_from_json(tmp_path):
    path = tmp_path / "recording.json"
    rows = [{"t_s": t, "snapshot": s.as_dict()} for t, s in _recording()]
    path.write_text(json.dumps(rows, allow_nan=True))
    rec = RecordedService.from_json(path, clock=lambda: 0.0)
    assert rec.snapshot() == _recording()[0][1]


def test_app_over_a_recording_and_its_pause_key():
    now = [0.0]
    rec = RecordedService(_recording(), clock=lambda: now[0])

    async def script(app, pilot):
        text = await view(app, pilot, "3")
        assert "k = 0" in text
        now[0] = 4.5
        await pilot.pause(0.3)
        assert "k = 4" in screen_text(app)
        await pilot.press("p")
        now[0] = 8.5
        await pilot.pause(0.3)
        assert "k = 4" in screen_text(app) and "paused" in screen_text(app)
        await pilot.press("p")
        await pilot.pause(0.3)
    drive(rec, (80, 24), script)
    assert rec.calls == [("pause",), ("resume",)]


def test_fit_scale_keeps_a_metre_square():
    x0, x1, y0, y1 = fit_scale([(-1, -1), (1, 1)], 80, 20)
    assert (x1 - x0) / 80 == pytest.approx((y1 - y0) / (20 * CELL_ASPECT))
    assert x0 <= -1.3 and x1 >= 1.3 and y0 <= -1.3 and y1 >= 1.3
    assert fit_scale([], 10, 10) == fit_scale([(0.0, 0.0)], 10, 10)
    assert all(math.isfinite(v) for v in fit_scale([(math.nan, 1.0)], 10, 10))


def test_discs_drawn_only_when_the_zoom_allows():
    robot = VehicleRow(1, "rover", pos_enu_m=(0.0, 0.0, 0.0), heading_rad=0.0, diameter_m=0.34)
    near = FleetSnapshot(vehicles=(robot,), arena_m=(-0.5, 0.5, -0.5, 0.5))
    far = replace(near, arena_m=(-20.0, 20.0, -20.0, 20.0))
    assert "░" in draw_arena(near, 60, 20).to_text().plain
    assert "░" not in draw_arena(far, 60, 20).to_text().plain
    assert "→1" in draw_arena(far, 60, 20).to_text().plain


def test_heading_glyphs():
    assert [heading_glyph(a * math.pi / 4) for a in range(8)] == list("→↗↑↖←↙↓↘")
    assert heading_glyph(-math.pi / 2) == "↓" and heading_glyph(math.nan) == "●"


def test_fleet_table_selected_sysid_and_failures():
    assert FleetTable().selected_sysid is None
    with pytest.raises(ServiceError):
        FakeService(fail=["land"]).land(1)
