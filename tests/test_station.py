"""gcs.station.Station without vehicle processes: a real GcsLink on a free loopback port,
a pymavlink codec playing vehicle 1 (a rover), the fleet model and a coordinator.

What the station adds to its parts: one event log (the coordinator's events merged in
order with the link's and the operator's, a vehicle's repeated warnings left out), the
operator's actions refused with a message (start with failing conditions, a vehicle not
heard, a robot told to take off, a parameter it never reported, a mode that does not
exist), and the snapshot the app draws (every agent of the mission, heard or not, the
edges of the graph in force, the conditions).
"""

from __future__ import annotations

import socket
import time
from pathlib import Path

import pytest

from gcs.coordinator import Coordinator
from gcs.fleet_model import FleetModel
from gcs.link import GcsLink
from gcs.station import REPEAT_QUIET_S, Station, StationError
from mission.dialect import concord as M
from mission.files.missionfile import parse_mission
from mission.wire.modes import Mode

EXAMPLES = Path(__file__).resolve().parents[1] / "mission" / "examples"


def ch6(dwell_s: float = 5.0):
    """The Chapter 6 example, its dwell changed (1 s fails Section 6.3.2's bound)."""
    text = (EXAMPLES / "ch6-ismc.toml").read_text().replace("period_s = 5.0", f"period_s = {dwell_s}")
    return parse_mission(text, "ch6.toml")


class Rover:
    """Vehicle 1 on its own socket: sends what a rover's autopilot would, reads what comes."""

    def __init__(self, address) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(1.0)
        self.address = address
        self.codec = M.MAVLink(None, 1, 1)

    def send(self, msg) -> None:
        self.sock.sendto(bytes(msg.pack(self.codec)), self.address)

    def heartbeat(self) -> None:
        self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GROUND_ROVER, M.MAV_AUTOPILOT_PX4, 1,
                                              Mode.HOLD.custom_mode, M.MAV_STATE_STANDBY, 3))

    def received(self) -> list:
        """The ground station's messages to us so far (waits up to a second for the first)."""
        parser, out = M.MAVLink(None, 255, 0), []
        try:
            while True:
                for msg in parser.parse_buffer(self.sock.recv(65536)) or []:
                    out.append(msg)
                self.sock.settimeout(0.05)
        except TimeoutError:
            pass
        self.sock.settimeout(1.0)
        return out


@pytest.fixture
def station():
    """A station for ``ch6(dwell 1 s)`` (its conditions fail), vehicle 1 heard."""
    link = GcsLink("udpin:127.0.0.1:0")
    model = FleetModel()
    coordinator = Coordinator(ch6(1.0), link, model)
    st = Station(link, model, coordinator)
    rover = Rover(link.address)
    rover.heartbeat()
    deadline = time.monotonic() + 5
    while 1 not in link.stats and time.monotonic() < deadline:
        st.wait(time.monotonic())
        st.pump(time.monotonic())
    assert 1 in link.stats
    yield st, rover
    link.close()
    rover.sock.close()


def test_a_failing_condition_refuses_the_start_until_the_operator_overrides(station):
    st, _ = station
    c = st.coordinator
    with pytest.raises(StationError, match=r"conditions fail \(Section 6.3.2\); shift\+S starts anyway"):
        st.start(time.monotonic())
    assert c.state == "idle" and not c.override
    st.start(time.monotonic(), override=True)
    assert c.state == "preparing" and c.outcome.override_used
    texts = [e.text for e in st.events]
    assert "override: running although conditions fail: Section 6.3.2" in texts
    assert [e.seq for e in st.events] == list(range(len(st.events)))


def test_vehicle_actions_are_refused_with_a_reason(station):
    st, rover = station
    now = time.monotonic()
    for action, args, says in [
        (st.arm, (7,), "vehicle 7 has not been heard"),
        (st.takeoff, (1,), "vehicle 1 is a ground robot: it does not take off"),
        (st.set_mode, (1, "WARP"), "no mode 'WARP'"),
        (st.set_param, (1, "NAV_ACC_RAD", 0.3), "has not reported a parameter 'NAV_ACC_RAD'"),
    ]:
        with pytest.raises(StationError, match=says):
            action(now, *args)
    assert not [e for e in st.events if e.text.startswith("operator:")]


def test_an_action_goes_to_the_vehicle_and_into_the_log(station):
    st, rover = station
    st.arm(time.monotonic(), 1)
    st.rtl(time.monotonic(), 1)
    commands = [m for m in rover.received() if m.get_type() == "COMMAND_LONG"]
    assert [m.command for m in commands] == [M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE]
    assert commands[0].param1 == 1 and (commands[1].param2, commands[1].param3) == Mode.RETURN.value
    assert [(e.text, e.sysid) for e in st.events[-2:]] == [("operator: arm", 1), ("operator: mode RTL", 1)]


def test_a_parameter_set_is_sent_with_the_type_the_vehicle_reported(station):
    st, rover = station
    rover.send(M.MAVLink_param_value_message(b"NAV_ACC_RAD", 0.2, M.MAV_PARAM_TYPE_REAL32, 2, 0))
    rover.send(M.MAVLink_param_value_message(b"BAT1_N_CELLS", 0.0, M.MAV_PARAM_TYPE_INT32, 2, 1))
    deadline = time.monotonic() + 5
    while len(st.model.vehicles[1].params) < 2 and time.monotonic() < deadline:
        st.wait(time.monotonic())
        st.pump(time.monotonic())
    with pytest.raises(StationError, match="BAT1_N_CELLS"):
        st.set_param(time.monotonic(), 1, "BAT1_N_CELLS", 4.5)  # an integer parameter
    st.set_param(time.monotonic(), 1, "NAV_ACC_RAD", 0.35)
    st.fetch_params(time.monotonic(), 1)
    sent = rover.received()
    sets = [m for m in sent if m.get_type() == "PARAM_SET"]
    assert [(m.param_id, round(m.param_value, 6), m.param_type) for m in sets] == [
        ("NAV_ACC_RAD", 0.35, M.MAV_PARAM_TYPE_REAL32)]
    assert any(m.get_type() == "PARAM_REQUEST_LIST" for m in sent)


def test_a_vehicles_repeated_warning_is_logged_once_within_the_quiet_time(station):
    st, _ = station
    c = st.coordinator
    t = time.monotonic()
    for dt, n in ((0.0, 5), (1.0, 9), (REPEAT_QUIET_S + 0.5, 12)):
        c.log.add(t + dt, "warning", f"vehicle 1: Falling behind: {n} late steps", sysid=1)
    c.log.add(t + 2.0, "warning", "vehicle 2: Falling behind: 3 late steps", sysid=2)
    st.step(t + 3.0)
    logged = [e.text for e in st.events if "Falling behind" in e.text]
    assert logged == ["vehicle 1: Falling behind: 5 late steps", "vehicle 1: Falling behind: 12 late steps",
                      "vehicle 2: Falling behind: 3 late steps"]
    assert st.quieted == 1


def test_the_snapshot_has_every_agent_the_graph_in_force_and_the_conditions(station):
    st, _ = station
    snap = st.snapshot(time.monotonic())
    assert [v.sysid for v in snap.vehicles] == [1, 2, 3, 4]
    assert [v.kind for v in snap.vehicles] == ["rover", "rover", "rover", "quad"]  # 2–4 from the mission
    heard = snap.vehicle(1)
    assert heard.mode == "LOITER" and heard.rate_hz >= 0 and not heard.lost and heard.diameter_m == 0.34
    assert snap.vehicle(4).diameter_m is None and snap.vehicle(2).mode == "-"
    g = st.coordinator.graphs.graph
    assert set(snap.mission.edges) == {(g.ids[j], g.ids[i]) for i in range(len(g.ids))
                                        for j in range(len(g.ids)) if g.adjacency[i, j] > 0}
    assert [(c.source, c.holds) for c in snap.mission.conditions] == [
        (c.source, c.holds) for c in st.coordinator.conditions]
    assert snap.mission.state == "idle" and snap.mission.graph_count == 4


class Driver:
    """A LiveService driver over the fixture's station: counts its calls, can fail."""

    def __init__(self, station: Station, fail_begin: bool = False, fail_tick: bool = False) -> None:
        self.station, self.fail_begin, self.fail_tick = station, fail_begin, fail_tick
        self.calls = {"begin": 0, "tick": 0, "end": 0}

    def begin(self) -> None:
        self.calls["begin"] += 1
        if self.fail_begin:
            raise OSError("no fleet today")

    def tick(self) -> None:
        self.calls["tick"] += 1
        self.station.wait(time.monotonic())
        self.station.pump(time.monotonic())
        self.station.step(time.monotonic())
        if self.fail_tick:
            raise RuntimeError("bad pass")

    def end(self) -> None:
        self.calls["end"] += 1


def test_the_live_service_runs_the_driver_and_brings_refusals_back(station):
    from gcs.app.service import ServiceError
    from gcs.live import LiveService

    st, rover = station
    driver = Driver(st)
    service = LiveService(driver)
    try:
        with pytest.raises(ServiceError, match="does not take off"):
            service.takeoff(1)
        with pytest.raises(ServiceError, match="shift\\+S starts anyway"):
            service.start()
        service.arm(1)  # accepted: the snapshot made after it shows it
        assert service.snapshot().events[-1].text == "operator: arm"
    finally:
        service.close(timeout=10)
    assert service.done.is_set() and driver.calls["begin"] == 1 and driver.calls["end"] == 1
    assert driver.calls["tick"] > 0
    with pytest.raises(ServiceError, match="closing"):
        service.arm(1)


def test_the_live_service_logs_a_failing_driver_and_goes_on(station):
    from gcs.live import LiveService

    st, _ = station
    driver = Driver(st, fail_begin=True, fail_tick=True)
    service = LiveService(driver)
    time.sleep(0.5)
    service.close(timeout=10)
    errors = [e.text for e in st.events if e.level == "error"]
    assert errors[0] == "OSError: no fleet today"
    assert errors[1:] == ["ground station error: RuntimeError: bad pass"]  # once per ERROR_QUIET_S
    assert driver.calls["tick"] > 5 and driver.calls["end"] == 1


def test_the_plots_start_at_mission_time_zero():
    """Rows every second for 192 s of idle and 10 s of mission: only the mission's rows are
    plotted, from t = 0 (issue 16: the axis began at −192 s)."""
    import numpy as np

    from gcs.station import mission_rows

    at = np.arange(0.0, 203.0)  # the mission started at 192 s, now is 202 s
    rows, t = mission_rows(at, now=202.0, tau_now=10.0)
    assert rows[0] == 192 and t[0] == 0.0 and t[-1] == pytest.approx(10.0)
    np.testing.assert_allclose(np.diff(t), 1.0)
    assert len(mission_rows(at[:100], 202.0, 10.0)[0]) == 0  # all before the start
