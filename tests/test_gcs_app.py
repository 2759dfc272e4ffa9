"""The ground station's terminal app (gcs.app) under Textual's Pilot, against the
FakeService and a RecordedService: each view shows what it should at 80×24 and 200×50,
each key and each command-palette entry calls the service's action, and nothing raises at
80×24 with an empty, a half-known or a failing service."""

from __future__ import annotations

import asyncio
import json
import math
import time
from dataclasses import asdict, replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from textual.widgets import TabbedContent

from gcs.app import FakeService, FleetService, FleetSnapshot, RecordedService, make_app
from gcs.app import canvas as canvas_module
from gcs.app.canvas import CELL_ASPECT, TRACE_STYLES, Canvas, Trace, draw_arena, draw_chart, fit_scale, heading_glyph
from gcs.app.service import ACTIONS, ServiceError, demo_series, demo_snapshot
from gcs.app.snapshot import EventRow, MissionSnapshot, SeriesData, VehicleRow
from gcs.app.widgets import ArenaMap, EventLog, FindVehicle, FleetTable, ModePicker, ParamEditor
from gcs.app.widgets.dialogs import parse_value

SIZES = [(80, 24), (200, 50)]


def screen_text(app) -> str:
    """What the terminal shows now, as plain text."""
    return "\n".join(strip.text for strip in app.screen._compositor.render_strips())


def drive(service, size, script, refresh_hz: float = 20.0):
    """Run ``script(app, pilot)`` (a coroutine function) in the app over ``service`` (without
    animations: the pilot would wait for each to end)."""
    app = make_app(service, refresh_hz=refresh_hz)
    app.animation_level = "none"

    async def main():
        async with app.run_test(size=size) as pilot:
            await pilot.pause()
            await script(app, pilot)

    asyncio.run(main())
    return app


async def view(app, pilot, key: str) -> str:
    """Press a view's key and return the screen."""
    await pilot.press(key)
    await pilot.pause()
    return screen_text(app)


@pytest.mark.parametrize("size", SIZES)
def test_fleet_view_lists_every_vehicle(size):
    async def script(app, pilot):
        text = await view(app, pilot, "1")
        assert app.query_one(TabbedContent).active == "fleet"
        for column in ("id", "kind", "mode", "arm", "batt", "x,y,z m", "hdg°", "link", "loss", "consensus"):
            assert column in text
        for line in ("  1 rover Offboard  yes  87% -0.60,-0.46,0.0   29  0.2s  0.0% RUNNING k12",
                     "  4 quad  Offboard  yes  64% +0.48,+0.48,0.3 -135  LOST  4.0% RUNNING k11"):
            assert line in text  # every column, at 80 columns too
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
        words = " ".join(text.split())  # a narrow screen wraps a condition's details
        for part in ("square", "formation", "running", "t = 61.50 s of 120 s", "k = 12",
                     "t_k = 60.00 s", "next sample in 3.50 s", "graph G2 of 4",
                     "broadcasts 48 (periodic sampling: 48)", "max‖x_i − x_j‖ = 1.270 m",
                     "✓ Theorem 3.1", "G0: root 1, G1: root 2", "✓ Lemma 3.1", "β = 0.25 < bound 0.5",
                     "✗ Section 3.3.1", "takes 1.34 s > shortest period 1.00 s"):
            assert part in words, part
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


@pytest.mark.parametrize("agreed, says", [
    (False, "consensus not reached: the vehicles met at t = 8.30 s, but the protocol diverges"),
    (True, "consensus reached at t = 8.30 s"),
])
def test_mission_view_says_both_verdicts_at_the_end(agreed, says):
    snap = demo_snapshot()
    line = "protocol agreement: " + ("yes, each exchange contracts" if agreed else "no, each exchange spreads")
    snap = replace(snap, mission=replace(snap.mission, state="done", reached_at_s=8.3, agreed=agreed, agreement=line))

    async def script(app, pilot):
        text = " ".join((await view(app, pilot, "3")).split())
        assert says in text and line in text
        assert ("consensus reached" in text) is agreed
    drive(FakeService(snap), (200, 50), script)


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
        await pilot.pause(0.15)  # several refreshes
        assert "vehicle 4 recovered" in screen_text(app)
        assert len(app.query_one(EventLog).lines) == 7
    drive(service, size, script)


def test_a_long_event_wraps_under_its_text_not_under_its_time():
    """At 80 columns the times stay a column of their own."""
    service = FakeService()
    words = " ".join(f"word{n}" for n in range(40))
    service.current = replace(service.current, events=(EventRow(0, "warning", words, mission_s=60.1, sysid=4),))

    async def script(app, pilot):
        lines = [line for line in (await view(app, pilot, "4")).splitlines() if "word" in line]
        assert lines[0].startswith("   60.10  [4] word0 ") and len(lines) >= 3
        assert all(line.startswith(" " * 10 + "word") for line in lines[1:])
        assert " ".join(" ".join(lines).split()).endswith("word39")
    drive(service, (80, 24), script)


def test_event_log_keeps_every_event_while_hidden_and_says_what_a_burst_left_out():
    """The events come while another view is shown: the log takes them at once (not a
    second later), and a burst larger than a snapshot carries leaves a line with its count."""
    service = FakeService()
    base = service.current.events

    async def script(app, pilot):
        await view(app, pilot, "1")
        log = app.query_one(EventLog)
        first = EventRow(len(base), "info", "while hidden", mission_s=61.0)
        service.current = replace(service.current, events=base + (first,))
        await pilot.pause(0.3)  # below HIDDEN_REFRESH_S
        assert log.last_seq == first.seq
        burst = tuple(EventRow(first.seq + 1 + n, "info", f"burst {n}", mission_s=62.0) for n in range(300))
        service.current = replace(service.current, events=burst[-200:])
        await pilot.pause(0.3)
        await view(app, pilot, "4")
        text = "\n".join(strip.text for strip in log.lines)
        assert "while hidden" in text and "burst 299" in text and "burst 99\n" not in text and "burst 100" in text
        assert "… 100 events not shown here (the run folder's events.log has them)" in " ".join(text.split())
        assert log.last_seq == burst[-1].seq
    drive(service, (200, 50), script)


def test_event_log_keeps_its_newest_lines_only(monkeypatch):
    """A long run's events: the log holds the newest EVENT_LINES lines (its memory, and what
    a full garbage collection scans, stay bounded), the oldest dropped."""
    from gcs.app.widgets import events

    monkeypatch.setattr(events, "EVENT_LINES", 50)
    service = FakeService()

    async def script(app, pilot):
        log = app.query_one(EventLog)
        for chunk in range(3):
            rows = tuple(EventRow(100 * chunk + n, "info", f"event {100 * chunk + n}", mission_s=1.0)
                         for n in range(100))
            service.current = replace(service.current, events=rows)
            await pilot.pause(0.3)
        await view(app, pilot, "4")
        text = "\n".join(strip.text for strip in log.lines)
        assert len(log.lines) == 50 and "event 299" in text and "event 250" in text and "event 249" not in text
    drive(service, (200, 50), script)


def test_the_map_redraws_only_when_what_it_shows_changes():
    """A new snapshot of a fleet standing still (a new object, a new link age) draws
    nothing; a vehicle that moves draws the map again, and so does a change of theme."""
    service = FakeService()

    async def script(app, pilot):
        await view(app, pilot, "2")
        arena = app.query_one(ArenaMap)
        await pilot.pause(0.2)
        draws = arena.draws
        still = tuple(replace(v, link_age_s=(v.link_age_s or 0.0) + 1.0) for v in service.current.vehicles)
        service.current = replace(service.current, vehicles=still)
        await pilot.pause(0.3)
        assert arena.draws == draws
        moved = (replace(still[0], pos_enu_m=(still[0].xy[0] + 0.5, still[0].xy[1], 0.0)),) + still[1:]
        service.current = replace(service.current, vehicles=moved)
        await pilot.pause(0.3)
        assert arena.draws == draws + 1
        app.theme = "textual-light"  # a new theme: drawn again in its colours
        await pilot.pause(0.3)
        assert arena.draws == draws + 2
    drive(service, (200, 50), script)


def test_views_follow_new_snapshots():
    service = FakeService()

    async def script(app, pilot):
        rows = list(service.current.vehicles)
        rows[0] = replace(rows[0], battery_pct=42.0, mode="Hold")
        service.current = replace(service.current, vehicles=tuple(rows))
        await pilot.pause(0.15)
        text = screen_text(app)
        assert "42%" in text and "Hold" in text
        service.current = replace(service.current, vehicles=tuple(rows[1:]))
        await pilot.pause(0.15)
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
        for key, tab in (("2", "map"), ("3", "mission"), ("4", "events"), ("5", "plots"), ("6", "vehicle"),
                         ("1", "fleet")):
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


def test_command_palette_runs_an_action():
    service = FakeService()

    async def script(app, pilot):
        await pilot.press("ctrl+p")
        await pilot.pause()
        await pilot.press(*"Return to")
        await pilot.pause()
        await pilot.press("enter")
        await pilot.pause()
    drive(service, (80, 24), script)
    assert service.calls == [("rtl", 1)]


def test_command_palette_offers_every_action_and_view():
    service = FakeService()
    actions = [("Start mission", ("start",)), ("Override: start mission anyway", ("start", True)),
               ("Pause or resume mission", ("pause",)), ("Abort mission", ("abort",)), ("Arm vehicle", ("arm", 1)),
               ("Disarm vehicle", ("disarm", 1)), ("Take off", ("takeoff", 1)), ("Land vehicle", ("land", 1)),
               ("Return to launch", ("rtl", 1)), ("Request parameters", ("fetch_params", 1))]

    async def script(app, pilot):
        commands = {c.title: c.callback for c in app.get_system_commands(app.screen)}
        for title, _ in actions:
            commands[title]()
        for title, dialog in (("Set mode", ModePicker), ("Edit parameter", ParamEditor)):
            commands[title]()
            await pilot.pause()
            assert isinstance(app.screen, dialog), title
            await pilot.press("escape")
        commands["Next vehicle"]()
        await pilot.pause()
        assert app.selected == 2
        commands["Previous vehicle"]()
        await pilot.pause()
        assert app.selected == 1
        commands["Replay faster"]()
        commands["Replay slower"]()
        await pilot.pause()
        assert [n.message for n in app._notifications][-2:] == ["not a recording: no replay speed"] * 2
        for tab, title in (("plots", "Plots"), ("vehicle", "Vehicle")):
            commands[f"Show {title.lower()} view"]()
            await pilot.pause()
            assert app.query_one(TabbedContent).active == tab
    drive(service, (80, 24), script)
    assert service.calls == [call for _, call in actions]


def test_a_refused_action_is_shown_not_raised():
    service = FakeService(fail=["start"])

    async def script(app, pilot):
        await pilot.press("s")
        await pilot.pause()
        assert [n.message for n in app._notifications] == ["cannot start now"]
        assert app.is_running
    drive(service, (80, 24), script)
    assert service.calls == [("start",)]


class _Broken(FakeService):
    def snapshot(self):
        raise RuntimeError("worker died")


def test_a_failing_snapshot_is_reported_once():
    async def script(app, pilot):
        await pilot.pause(0.2)  # several refreshes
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
        await pilot.press(*"2345", "right_square_bracket", "6", "r", "enter", "escape", "o", "escape")
        await pilot.press("s", "p", "m", "t")
        await pilot.pause()
    drive(FakeService(snapshot), (80, 24), script)


def test_the_services_meet_the_interface():
    assert isinstance(FakeService(), FleetService)
    assert isinstance(RecordedService([(0.0, EMPTY)]), FleetService)
    for name in ACTIONS:
        assert all(callable(getattr(cls, name)) for cls in (FleetService, FakeService, RecordedService)), name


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
        await pilot.pause(0.15)
        assert "k = 4" in screen_text(app)
        await pilot.press("p")
        now[0] = 8.5
        await pilot.pause(0.15)
        assert "k = 4" in screen_text(app) and "paused" in screen_text(app)
        await pilot.press("p")
        await pilot.pause()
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


def test_ids_on_the_map_only_where_they_fit_whole():
    """Vehicles 12 and 7 a cell apart: 12's id would cover 7's arrow, so only its arrow is
    drawn, and 7 keeps its id; a vehicle at the right edge shows no cut id."""
    def row(sysid, x):
        return VehicleRow(sysid, "rover", pos_enu_m=(x, 0.0, 0.0), heading_rad=0.0)
    snap = FleetSnapshot(vehicles=(row(12, 0.05), row(7, 0.15), row(31, 0.97)), arena_m=(0.0, 1.0, -0.1, 0.1))
    text = draw_arena(snap, 10, 3).to_text().plain
    line = next(line for line in text.splitlines() if "→" in line)
    assert line.startswith("→→7") and "12" not in text and "3" not in line and line.count("→") == 3


@settings(max_examples=60, deadline=None)
@given(cx=st.floats(-3, 3), cy=st.floats(-3, 3), radius=st.floats(0.01, 2.0),
       width=st.integers(1, 60), height=st.integers(1, 30))
def test_a_disc_fills_exactly_the_cells_whose_centres_it_covers(cx, cy, radius, width, height):
    canvas = Canvas(width, height, (-2.0, 2.0, -1.0, 1.0))
    canvas.disc((cx, cy), radius, "o")
    dx, dy = 4.0 / width, 2.0 / height
    expected = {(row, col) for row in range(height) for col in range(width)
                if (-2.0 + (col + 0.5) * dx - cx) ** 2 + (1.0 - (row + 0.5) * dy - cy) ** 2 <= radius ** 2}
    filled = {(row, col) for row in range(height) for col in range(width) if canvas.chars[row][col] == "o"}
    assert filled == expected


def _chart_oracle(traces, width, height):
    """Cells (row, col) → (braille char, style) of a chart's lines, one dot at a time: the
    specification draw_chart's rasteriser meets."""
    points = [(t, v) for tr in traces for t, v in zip(tr.t, tr.v) if math.isfinite(t) and math.isfinite(v)]
    rows = height - 2
    if rows < 1 or not points:
        return {}
    t0, t1 = min(p[0] for p in points), max(p[0] for p in points)
    v0, v1, labels = canvas_module._value_axis(min(p[1] for p in points), max(p[1] for p in points), rows)
    gutter = max(len(text) for text in labels.values()) + 1
    plot_cols = max(1, width - gutter)
    bits, owner = {}, {}
    for style, tr in ((tr.style, tr) for tr in traces):
        runs, run = [], []
        for t, v in zip(tr.t, tr.v):
            if math.isfinite(t) and math.isfinite(v):
                run.append(((t - t0) / max(t1 - t0, 1e-9) * (2 * plot_cols - 1), (v1 - v) / (v1 - v0) * (4 * rows - 1)))
            elif run:
                runs, run = runs + [run], []
        for dots in runs + ([run] if run else []):
            for a, b in zip(dots, dots[1:] or dots):
                steps = max(1, math.ceil(max(abs(b[0] - a[0]), abs(b[1] - a[1]))))
                for n in range(steps + 1):
                    x, y = round(a[0] + n / steps * (b[0] - a[0])), round(a[1] + n / steps * (b[1] - a[1]))
                    key = (1 + y // 4, gutter + x // 2)
                    bits[key] = bits.get(key, 0) | canvas_module.BRAILLE_BITS[y % 4][x % 2]
                    owner[key] = style
    return {key: (chr(0x2800 + bits[key]), owner[key]) for key in bits if key[1] < width}


values = st.one_of(st.floats(-3, 3), st.just(math.nan), st.just(math.inf), st.just(1.0))


@settings(max_examples=80, deadline=None)
@given(data=st.lists(st.lists(st.tuples(st.floats(-5, 50), values), max_size=30), max_size=5),
       width=st.integers(1, 90), height=st.integers(1, 14))
def test_chart_lines_are_the_dots_of_every_segment(data, width, height):
    """draw_chart's vectorised rasteriser puts the dots a dot-by-dot drawing of every
    segment puts (a non-finite value breaks a line; the last trace colours a shared cell)."""
    traces = [Trace(str(k), TRACE_STYLES[k], tuple(sorted(t for t, _ in pts)), tuple(v for _, v in pts))
              for k, pts in enumerate(data)]
    canvas = draw_chart("t", traces, width, height)
    drawn = {(row, col): (canvas.chars[row][col], canvas.styles[row][col])
             for row in range(canvas.height) for col in range(canvas.width) if "⠀" <= canvas.chars[row][col] <= "⣿"}
    assert drawn == _chart_oracle(traces, canvas.width, canvas.height)


def test_a_chart_legend_says_how_many_traces_it_leaves_out():
    traces = [Trace(str(k), "cyan", (0.0, 1.0), (0.0, float(k))) for k in range(1, 201)]
    legend = draw_chart("x(t), m", traces, 80, 6).to_text().plain.splitlines()[0]
    shown = legend.count("━")
    assert legend.rstrip().endswith(f"… +{200 - shown}") and len(legend) == 80 and shown >= 10
    assert "…" not in draw_chart("x(t), m", traces[:3], 80, 6).to_text().plain


@settings(max_examples=60, deadline=None)
@given(points=st.lists(st.tuples(st.floats(-3, 3) | st.just(math.nan), st.floats(-2, 2)), max_size=60),
       width=st.integers(1, 60), height=st.integers(1, 30))
def test_trail_cells_are_the_distinct_cells_of_its_points(points, width, height):
    canvas = Canvas(width, height, (-2.0, 2.0, -1.0, 1.0))
    expected = {canvas.cell(x, y) for x, y in points} - {None}
    got = {tuple(c) for c in canvas.cells(np.array(points, dtype=float).reshape(-1, 2)).tolist()}
    assert got == expected


def test_a_canvas_as_strips_is_its_text_each_run_styled_over_the_widget_s_style():
    """What the map and the charts hand Textual: the rows of to_text, and each cell in its
    own style over the widget's (its background shows through)."""
    from rich.style import Style

    canvas = draw_arena(demo_snapshot(), 60, 20)
    base = Style.parse("white on blue")
    strips = canvas.to_strips(base)
    assert [strip.text for strip in strips] == canvas.to_text().plain.splitlines()
    assert all(strip.cell_length == 60 for strip in strips)
    for row, strip in enumerate(strips):
        col = 0
        for segment in strip:
            assert segment.style == base + Style.parse(canvas.styles[row][col])
            assert set(canvas.styles[row][col:col + len(segment.text)]) == {canvas.styles[row][col]}
            col += len(segment.text)
    assert any(segment.style.color != base.color for strip in strips for segment in strip)


def test_heading_glyphs():
    assert [heading_glyph(a * math.pi / 4) for a in range(8)] == list("→↗↑↖←↙↓↘")
    assert heading_glyph(-math.pi / 2) == "↓" and heading_glyph(math.nan) == "●"


def test_fleet_table_selected_sysid_and_failures():
    assert FleetTable().selected_sysid is None
    with pytest.raises(ServiceError):
        FakeService(fail=["land"]).land(1)


# --- the plots view -------------------------------------------------------------------------


async def _step_to(app, pilot, sysid: int) -> None:
    """Press ] until vehicle ``sysid`` is selected."""
    while app.selected != sysid:
        await pilot.press("right_square_bracket")
        await pilot.pause()


@pytest.mark.parametrize("size", SIZES)
def test_plots_view_charts_a_robot_then_a_quadrotor(size):
    async def script(app, pilot):
        text = await view(app, pilot, "5")
        for part in ("vehicle 1 (rover) · x(t), y(t): every vehicle", "x(t), m  ━ 1 ━ 2 ━ 3 ━ 4", "1.49┤",
                     "-1.85┤", "y(t), m", "1.95┤", "-1.34┤", "wheel speed, m/s  ━ left ━ right", "0.048┤",
                     "0.0 s", "61.5 s"):
            assert part in text, part
        assert "roll and pitch" not in text and any("⠁" <= c <= "⣿" for c in text)  # braille dots
        await _step_to(app, pilot, 4)  # redrawn from the same series
        text = screen_text(app)
        for part in ("vehicle 4 (quad)", "x(t), m", "roll and pitch, °  ━ roll ━ pitch", "2.29┤", "-2.29┤"):
            assert part in text, part
        assert "wheel speed" not in text
        if size == (80, 24):  # four charts need more than a screen: they scroll
            await pilot.press("end")
            await pilot.pause()
            text = screen_text(app)
        for part in ("PWM duty, %  ━ m1 ━ m2 ━ m3 ━ m4", "7.450┤", "7.050┤"):  # 1490 and 1410 µs of 20 ms
            assert part in text, part
    drive(FakeService(), size, script)


def test_series_are_read_only_while_the_plots_are_shown_at_most_twice_a_second():
    service = FakeService()

    async def script(app, pilot):
        await pilot.pause(0.2)
        assert service.series_calls == 0
        began = time.monotonic()
        await view(app, pilot, "5")
        await pilot.pause(0.8)
        assert 2 <= service.series_calls <= 1 + 2 * (time.monotonic() - began)
        await view(app, pilot, "1")
        seen = service.series_calls
        await pilot.pause(0.2)
        assert service.series_calls == seen
    drive(service, (80, 24), script)


def test_plots_view_without_series_says_so():
    async def script(app, pilot):
        assert "no history yet" in await view(app, pilot, "5")
        assert "no data" in screen_text(app)
    drive(FakeService(EMPTY), (80, 24), script)


# --- the vehicle view -----------------------------------------------------------------------


@pytest.mark.parametrize("size", SIZES)
def test_vehicle_view_shows_the_selected_vehicle_and_its_parameters(size):
    service = FakeService()

    async def script(app, pilot):
        await pilot.press("r")  # the fleet view: not bound
        text = await view(app, pilot, "6")
        for part in ("vehicle   1 · rover", "mode      Offboard", "armed     yes", "in air    no", "failsafe  no",
                     "battery   87% · 12.10 V", "position  -0.60 -0.46 +0.00 m", "velocity  +0.10 +0.06 +0.00 m/s",
                     "roll +0.0° pitch +0.0° yaw +28.6°", "link      48.0 Hz · loss 0.0%", "heard     0.2 s ago",
                     "consensus RUNNING k12", "INFO offboard control on", "parameters: 10 of 10 received",
                     "r requests all · Enter edits", "name", "value"):
            assert part in text, part
        assert "BAT1_CAPACITY   5000" in text and "RR_ROT_SPEED    0.2" in text
        await pilot.press("right_square_bracket")
        await pilot.pause()
        assert "parameters: 4 of 10 received" in screen_text(app) and app.selected == 2
        await pilot.press("right_square_bracket")
        await pilot.pause()
        text = screen_text(app)
        assert "vehicle   3 · rover" in text and "no parameters yet" in text and "no messages" in text
        await pilot.press("right_square_bracket")
        await pilot.pause()
        text = screen_text(app)
        for part in ("vehicle   4 · quad", "in air    yes", "failsafe  YES", "heard     3.9 s ago · LOST",
                     "roll +2.0° pitch -1.5° yaw -135.2°", "WARNING low battery: 11.4 V",
                     "CRITICAL offboard setpoints lost: holding", "parameters: 12 of 16 received"):
            assert part in text, part
        assert "[] Vehicle" in text and "r Params" in text  # the footer names the keys
        await pilot.press("right_square_bracket")  # wraps round
        await pilot.pause()
        assert app.selected == 1 and app.fleet_table.selected_sysid == 1
        await pilot.press("left_square_bracket", "r")
        await pilot.pause()
        assert app.selected == 4
    drive(service, size, script)
    assert service.calls == [("fetch_params", 4)]


@pytest.mark.parametrize("size", SIZES)
def test_vehicle_view_names_the_vehicle_actions_in_its_footer(size):
    """m, d, t, l, h, o act on the selected vehicle from every view; the vehicle view's
    footer says so (at 80 columns the last ones scroll off, as the footer does)."""
    service = FakeService()

    async def script(app, pilot):
        footer = (await view(app, pilot, "6")).splitlines()[-1]
        for key in ("m Arm", "d Disarm", "t Take off", "l Land", "h RTL"):
            assert key in footer, key
        assert ("o Mode" in footer) is (size[0] >= 100)
        await pilot.press("m", "t")
        await pilot.pause()
        assert "m Arm" not in (await view(app, pilot, "1")).splitlines()[-1]  # the fleet view's own footer
    drive(service, size, script)
    assert service.calls[:2] == [("arm", 1), ("takeoff", 1)]


@pytest.mark.parametrize("size", SIZES)
def test_enter_on_a_parameter_edits_it(size):
    service = FakeService()

    async def script(app, pilot):
        await view(app, pilot, "6")
        await pilot.press("down", "enter")  # BAT1_N_CELLS
        await pilot.pause()
        assert isinstance(app.screen, ParamEditor)
        text = screen_text(app)
        assert "vehicle 1: BAT1_N_CELLS = 3" in text and "Enter sets · Escape cancels" in text
        await pilot.press("x", "enter")  # the input's text was selected: typing replaces it
        await pilot.pause()
        assert isinstance(app.screen, ParamEditor) and "not a number: 'x'" in screen_text(app)
        await pilot.press("ctrl+u", "4", "enter")
        await pilot.pause()
        assert not isinstance(app.screen, ParamEditor)
        assert "BAT1_N_CELLS    4" in screen_text(app)  # the vehicle's echo
        await pilot.press("enter", "escape")  # cancelled
        await pilot.pause()
        assert not isinstance(app.screen, ParamEditor)
        service.fail.add("set_param")
        await pilot.press("up", "enter", "ctrl+u", "7", "enter")  # refused
        await pilot.pause()
        assert [n.message for n in app._notifications] == ["cannot set_param now"]
    drive(service, size, script)
    assert service.calls == [("set_param", 1, "BAT1_N_CELLS", 4.0), ("set_param", 1, "BAT1_CAPACITY", 7.0)]


def test_parse_value():
    assert parse_value(" 1e-3 ") == 0.001 and parse_value("-4") == -4.0
    for text, message in (("abc", "not a number: 'abc'"), ("", "not a number: ''"), ("nan", "not a finite number")):
        with pytest.raises(ValueError, match=message):
            parse_value(text)


# --- the mode picker and the new keys ---------------------------------------------------------


@pytest.mark.parametrize("size", SIZES)
def test_mode_picker_sets_the_mode_picked(size):
    service = FakeService()

    async def script(app, pilot):
        await pilot.press("o")
        await pilot.pause()
        assert isinstance(app.screen, ModePicker)
        text = screen_text(app)
        assert "vehicle 1: mode" in text and "Enter picks · Escape cancels" in text
        for label in ("MANUAL", "ALTCTL", "POSCTL", "TAKEOFF", "LOITER", "MISSION", "RTL", "LAND", "FOLLOWME",
                      "OFFBOARD", "CONSENSUS"):
            assert label in text
        await pilot.press("s", "q")  # the app's keys wait while the picker is open
        await pilot.press("up", "up", "enter")  # from OFFBOARD, its current mode, past FOLLOWME
        await pilot.pause()
        assert not isinstance(app.screen, ModePicker)
        assert "  1 rover LAND" in screen_text(app)
        await pilot.press("o", "escape")
        await pilot.pause()
        assert not isinstance(app.screen, ModePicker)
    drive(service, size, script)
    assert service.calls == [("set_mode", 1, "LAND")]


@pytest.mark.parametrize("size", SIZES)
def test_takeoff_rtl_start_with_override_and_speed_keys(size):
    snap = demo_snapshot()
    service = FakeService(replace(snap, mission=replace(snap.mission, state="ready")))

    async def script(app, pilot):
        await pilot.press("down", "down", "down", "t", "h")  # vehicle 4, the quadrotor
        await pilot.press("s")
        await pilot.pause()
        assert list(app._notifications)[-1].message == (
            "not started: the mission's conditions fail (Section 3.3.1); shift+S starts anyway (recorded)")
        text = await view(app, pilot, "3")
        assert "state ready" in text and "override" not in text
        await pilot.press("S", "plus")
        await pilot.pause()
        text = screen_text(app)
        assert "state running" in text and "override" in text
        assert list(app._notifications)[-1].message == "not a recording: no replay speed"
    drive(service, size, script)
    assert service.calls == [("takeoff", 4), ("rtl", 4), ("start",), ("start", True)]


def test_shift_s_as_a_key_code_starts_anyway_too():
    snap = demo_snapshot()
    service = FakeService(replace(snap, mission=replace(snap.mission, state="ready")))

    async def script(app, pilot):
        await pilot.press("shift+s")
        await pilot.pause()
    drive(service, SIZES[0], script)
    assert service.calls == [("start", True)]


@pytest.mark.parametrize("size", SIZES)
def test_speed_keys_on_a_recording(size):
    now = [0.0]
    rec = RecordedService(_recording(), clock=lambda: now[0])

    async def script(app, pilot):
        assert "square · running · replay ×1" in screen_text(app)
        await pilot.press("plus", "plus")
        await pilot.pause()
        assert rec.speed == 4.0 and "replay ×4" in screen_text(app)
        now[0] = 1.0  # 4 recorded seconds
        assert "k = 4" in await view(app, pilot, "3")
        await pilot.press("minus", "minus", "minus", "minus")
        await pilot.pause()
        assert rec.speed == 0.25 and "replay ×1/4" in screen_text(app)
    drive(rec, size, script)


def test_recorded_service_speed_keeps_the_position():
    now = [0.0]
    rec = RecordedService(_recording(), clock=lambda: now[0])
    now[0] = 2.0
    rec.faster()
    assert rec.speed == 2.0 and rec.position_s() == pytest.approx(2.0)
    now[0] = 3.0
    assert rec.position_s() == pytest.approx(4.0)
    rec.pause()
    rec.slower()
    rec.slower()
    now[0] = 10.0
    assert rec.speed == 0.5 and rec.position_s() == pytest.approx(4.0)
    rec.resume()
    now[0] = 12.0
    assert rec.position_s() == pytest.approx(5.0)
    for _ in range(12):
        rec.faster()
    assert rec.speed == 64.0
    for _ in range(12):
        rec.slower()
    assert rec.speed == 1 / 16
    assert rec.calls == [("pause",), ("resume",)]


# --- snapshots and series as data -------------------------------------------------------------


def _json(data):
    return json.dumps(asdict(data), allow_nan=True)


def test_new_snapshot_fields_round_trip():
    snap = demo_snapshot()
    back = FleetSnapshot.from_dict(json.loads(json.dumps(snap.as_dict(), allow_nan=True)))
    assert back == snap
    quad = back.vehicle(4)
    assert quad.attitude_rad == (0.035, -0.026, -2.36) and quad.in_air and quad.failsafe
    assert quad.params_total == 16 and len(quad.params) == 12 and quad.params[0] == ("BAT1_CAPACITY", 5000.0)
    assert quad.texts[-1] == "CRITICAL offboard setpoints lost: holding"
    assert FleetSnapshot.from_dict({"vehicles": [{"sysid": 3}]}).vehicles[0].params == ()
    for series in demo_series(snap, 20):
        again = SeriesData.from_dict(json.loads(_json(series)))
        assert _json(again) == _json(series) and isinstance(again.pwm_us, tuple)


def test_demo_series_and_thinning():
    series = {s.sysid: s for s in demo_series(demo_snapshot(), 50)}
    assert sorted(series) == [1, 2, 3, 4]
    rover, quad = series[1], series[4]
    assert len(rover.t_s) == 50 and rover.t_s[-1] == 61.5 and (rover.x_m[-1], rover.y_m[-1]) == (-0.6, -0.46)
    assert rover.pwm_us == () and all(math.isnan(r) for r in rover.roll_rad)
    assert len(quad.pwm_us) == 4 and all(len(c) == 50 for c in quad.pwm_us)
    assert all(math.isnan(w) for w in quad.wheel_left_mps)
    thin = quad.thinned(7)
    assert len(thin.t_s) == 7 and thin.t_s[0] == 0.0 and thin.t_s[-1] == 61.5 and len(thin.pwm_us[2]) == 7
    assert quad.thinned(100) is quad
    assert demo_series(EMPTY) == () and demo_series(HALF_KNOWN) == ()


def test_recorded_series_from_json_and_in_the_plots(tmp_path):
    frames = _recording()
    path = tmp_path / "recording.json"
    rows = [{"t_s": t, "snapshot": s.as_dict(), "series": [asdict(x) for x in demo_series(s, 30)]}
            for t, s in frames]
    path.write_text(json.dumps(rows, allow_nan=True))
    now = [0.0]
    rec = RecordedService.from_json(path, clock=lambda: now[0])
    assert [len(s.t_s) for s in rec.series()] == [30] * 4 and len(rec.series(10)[0].t_s) == 10
    assert RecordedService(frames).series() == ()

    async def script(app, pilot):
        text = await view(app, pilot, "5")
        assert "vehicle 1 (rover)" in text and "x(t), m" in text and "60.0 s" in text  # the recorded series
    drive(rec, (80, 24), script)


def test_numbers_that_round_to_zero_show_no_sign():
    from gcs.app.widgets.fleet import number

    assert [number(v, ".0f") for v in (-0.3, -0.0, 0.4, -1.2)] == ["0", "0", "0", "-1"]
    assert number(-0.004, "+.2f") == "+0.00" and number(float("nan"), ".1f", " m") == "-"


def test_the_header_counts_the_fleet_by_kind_and_lost():
    from gcs.app.app import fleet_counts

    assert fleet_counts(demo_snapshot()) == "4 vehicles, 1 lost (1 quad, 3 rovers)"
    assert fleet_counts(HALF_KNOWN) == "2 vehicles, 1 lost (1 quad, 1 not heard)"
    assert fleet_counts(EMPTY) == "0 vehicles"

    async def script(app, pilot):
        await pilot.pause()
        assert app.sub_title.endswith(" · 4 vehicles, 1 lost (1 quad, 3 rovers)")
    drive(FakeService(), (80, 24), script)


@pytest.mark.parametrize("size", SIZES)
def test_slash_finds_a_vehicle_by_its_id(size):
    async def script(app, pilot):
        await pilot.press("slash", "3", "enter")
        await pilot.pause()
        assert app.selected == 3 and app.fleet_table.selected_sysid == 3
        await pilot.press("slash", "9", "9", "enter")
        await pilot.pause()
        assert app.selected == 3 and any("no vehicle 99" in n.message for n in app._notifications)
        await pilot.press("slash", "3", "0", "0", "enter")  # not an id: said in the dialog, which stays
        await pilot.pause()
        assert isinstance(app.screen, FindVehicle) and "1–255, not 300" in screen_text(app)
        await pilot.press("escape")
        await pilot.pause()
        assert not isinstance(app.screen, FindVehicle) and app.selected == 3
    drive(FakeService(), size, script)


@pytest.mark.parametrize("size", SIZES)
def test_g_orders_and_f_filters_the_fleet_table(size):
    """g: by id, lost first, by kind, by state; f: all, quads, rovers, lost. The header line
    says which, and how many rows of the fleet are shown."""
    def ids(app) -> list[int]:
        return [r[0] for r in app.fleet_table._rows]

    async def script(app, pilot):
        await view(app, pilot, "1")
        assert ids(app) == [1, 2, 3, 4]
        await pilot.press("g")
        await pilot.pause()
        assert ids(app) == [4, 1, 2, 3]  # the lost quadrotor first
        assert "order: lost first (g) · showing all: 4 of 4 (f)" in screen_text(app)
        await pilot.press("g", "f")  # by kind: quad < rover; then only the quadrotors
        await pilot.pause()
        assert ids(app) == [4] and "showing quads: 1 of 4" in screen_text(app)
        await pilot.press("f")
        await pilot.pause()
        assert ids(app) == [1, 2, 3]
        await pilot.press("slash", "4", "enter")  # hidden by the filter: shown again, and found
        await pilot.pause()
        assert app.selected == 4 and app.fleet_table.shown == "all" and 4 in ids(app)
        await pilot.press("g", "g")  # by state, then back to by id
        await pilot.pause()
        assert ids(app) == [1, 2, 3, 4] and "order:" not in screen_text(app)
    drive(FakeService(), size, script)


def test_an_app_told_to_freeze_its_survivors_does_so_once_it_has_mounted():
    """concord up's app moves its widgets and caches out of the collector's sight after
    mounting (a full collection then scans less); apps not told to leave the collector be."""
    import gc

    gc.unfreeze()
    for after, frozen in ((0.05, True), (None, False)):
        app = make_app(FakeService(), freeze_after_s=after)

        async def main(app=app):
            async with app.run_test(size=(80, 24)) as pilot:
                await pilot.pause(0.3)

        asyncio.run(main())
        assert (gc.get_freeze_count() > 0) is frozen
        gc.unfreeze()


def test_no_collection_between_a_view_key_and_its_frame():
    """A view's key turns the collector off until the view is drawn (at 50 vehicles the
    median key->redraw fell from 41 to 36 ms, six pairs of runs); one turned off before
    stays off, and an app that ends before its frame leaves it on."""
    import gc

    async def script(app, pilot):
        assert gc.isenabled()
        app.action_view("map")
        assert not gc.isenabled()
        await pilot.pause()
        assert gc.isenabled() and app.tabs.active == "map"
        gc.disable()
        try:
            app.action_view("fleet")
            await pilot.pause()
            assert not gc.isenabled()
        finally:
            gc.enable()
        app.action_view("map")
        app.exit()
    drive(FakeService(), (80, 24), script)
    assert gc.isenabled()


def test_the_key_bar_follows_the_focus_as_text_without_widgets_of_its_own():
    """The footer is one line drawn from the focused view's bindings and the app's: no
    widget per key to rebuild at every change of view (Textual's Footer cost about a fifth
    of a core at 50 vehicles, tests/bench/bench_gcs_app.py)."""
    from gcs.app.widgets.keybar import KeyBar

    async def script(app, pilot):
        bar = app.query_one(KeyBar)
        await view(app, pilot, "6")
        assert ("m", "Arm") in bar.entries and ("[]", "Vehicle") in bar.entries and ("s", "Start") in bar.entries
        await view(app, pilot, "1")
        assert ("g", "Order") in bar.entries and ("m", "Arm") not in bar.entries
        assert not bar.children
        assert screen_text(app).splitlines()[-1].rstrip().endswith("^p palette")
    drive(FakeService(), (80, 24), script)


def test_a_readout_repaints_only_new_text_and_lays_out_only_a_new_height(monkeypatch):
    """The same text again costs nothing; a new text of the same height repaints without a
    layout of the screen; one more line lays the screen out, and the readout grows."""
    from textual.app import App
    from textual.screen import Screen

    from gcs.app.widgets.readout import Readout

    layouts = []
    refresh_layout = Screen._refresh_layout
    monkeypatch.setattr(Screen, "_refresh_layout",
                        lambda self, *a, **k: (layouts.append(1), refresh_layout(self, *a, **k)))
    readout = Readout("one line")

    class Host(App):
        def compose(self):
            yield readout

    async def main():
        async with Host().run_test(size=(30, 10)) as pilot:
            await pilot.pause()
            before = len(layouts)
            readout.show("one line")
            readout.show("another line")
            await pilot.pause()
            assert len(layouts) == before and readout.content == "another line" and readout.size.height == 1
            readout.show("two\nlines")
            await pilot.pause()
            assert len(layouts) > before and readout.size.height == 2

    asyncio.run(main())
