"""The fleet launcher (gcs.launcher), `concord fleet up` and the sitl_fleet fixture.

Most tests run a fake vehicle (tests/fake_vehicle.py) that starts in milliseconds; the
last ones start real `concord sitl` processes on loopback when that command exists.
"""

import dataclasses
import math
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.launcher import (
    FREE_PORT_RANGE,
    Fleet,
    FleetError,
    FleetSpec,
    FleetStartError,
    VehicleSpec,
    child_environment,
    client_url,
    free_udp_ports,
    grid_layout,
    plan_problems,
)
from gcs.launcher.plan import FLEET_GCS_BYTES_S
from mission.files.missionfile import load_mission, parse_mission
from mission.wire import ports
from mission.wire.ports import parse_link_url
from mission.wire.vehicle_args import PARENT_PID_ENV, parse_param, process_ended
from tests.missions import ring_mission

ROOT = Path(__file__).resolve().parents[1]
FAKE = [sys.executable, str(ROOT / "tests" / "fake_vehicle.py")]
EXAMPLES = ROOT / "mission" / "examples"


gone = process_ended  #: a zombie waiting for its reaper counts


def all_gone(pids, timeout_s: float = 5.0) -> bool:
    """Wait up to ``timeout_s`` for every pid to end."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(gone(p) for p in pids):
            return True
        time.sleep(0.05)
    return all(gone(p) for p in pids)


@pytest.fixture
def fake_env(monkeypatch):
    """Set $FAKE_VEHICLE for the fake vehicles started by the test."""

    def set_(value: str) -> None:
        monkeypatch.setenv("FAKE_VEHICLE", value)

    monkeypatch.delenv("FAKE_VEHICLE", raising=False)
    return set_


# --- the port plan ------------------------------------------------------------------


def test_port_rule_matches_px4_and_steps_over_the_gcs_port():
    assert [ports.api_port(n) for n in (0, 1, 9, 10, 11)] == [14540, 14541, 14549, 14551, 14552]
    assert ports.default_sysid(0) == 1 and ports.default_sysid(243) == 244 and ports.default_sysid(244) == 246
    assert ports.api_url(3) == "udpout:127.0.0.1:14543" and ports.gcs_url() == "udpout:127.0.0.1:14550"
    with pytest.raises(ValueError):
        ports.api_port(-1)


@given(st.integers(0, ports.MAX_VEHICLES - 1), st.integers(0, ports.MAX_VEHICLES - 1))
def test_no_two_instances_share_a_port_or_a_sysid(a, b):
    assert ports.api_port(a) != ports.GCS_PORT
    assert ports.sysid_problem(ports.default_sysid(a)) is None
    assert ports.api_port(a) < 65536
    if a != b:
        assert ports.api_port(a) != ports.api_port(b)
        assert ports.default_sysid(a) != ports.default_sysid(b)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, ports.MAX_VEHICLES), st.data())
def test_any_fleet_up_to_250_plans_without_collisions(n, data):
    quads = data.draw(st.integers(0, n))
    if n == 0:
        with pytest.raises(FleetError, match="at least one vehicle"):
            FleetSpec.from_counts(0, 0)
        return
    spec = FleetSpec.from_counts(quads, n - quads)
    vs = spec.vehicles
    assert [v.kind for v in vs] == ["quad"] * quads + ["rover"] * (n - quads)
    assert [v.instance for v in vs] == list(range(n))
    assert len({v.sysid for v in vs}) == n and all(ports.sysid_problem(v.sysid) is None for v in vs)
    assert len({v.api_port for v in vs}) == n and ports.GCS_PORT not in {v.api_port for v in vs}
    assert {v.gcs_port for v in vs} == {ports.GCS_PORT}
    assert plan_problems(vs) == []


def test_the_port_rule_with_another_first_port_or_gcs_port():
    assert [ports.api_port(n, 20000, 20002) for n in range(4)] == [20000, 20001, 20003, 20004]
    assert [ports.api_port(n, 20000, 14550) for n in range(3)] == [20000, 20001, 20002]  # GCS port below
    spec = FleetSpec.from_counts(12, 0, gcs_port=14545)
    assert [v.api_port for v in spec.vehicles] == [*range(14540, 14545), *range(14546, 14553)]
    assert {v.gcs_url for v in spec.vehicles} == {"udpout:127.0.0.1:14545"}
    spec = FleetSpec.from_counts(1, 2, api_ports=30000)
    assert [v.api_url for v in spec.vehicles] == [f"udpout:127.0.0.1:{30000 + n}" for n in range(3)]
    assert {v.gcs_port for v in spec.vehicles} == {ports.GCS_PORT}


def _bindable(port: int) -> bool:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def test_free_ports_are_free_distinct_and_away_from_px4s():
    import socket

    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    try:
        first = FleetSpec.from_counts(3, 2, gcs_port="free", api_ports="free")
        second = FleetSpec.from_counts(1, 0, gcs_port="free", api_ports="free")
        low, high = FREE_PORT_RANGE
        for spec in (first, second):
            used = {v.api_port for v in spec.vehicles} | {v.gcs_port for v in spec.vehicles}
            assert len({v.gcs_port for v in spec.vehicles}) == 1  # one GCS port for the fleet
            assert len(used) == len(spec) + 1 and all(low <= p < high for p in used)
            assert all(_bindable(p) for p in used)
            assert plan_problems(spec.vehicles) == []
        ports_of = [{v.api_port for v in s.vehicles} | {s.vehicles[0].gcs_port} for s in (first, second)]
        assert not ports_of[0] & ports_of[1]  # one process never hands out a port twice
        assert taken.getsockname()[1] not in free_udp_ports(200)
    finally:
        taken.close()
    assert free_udp_ports(0) == []
    given_gcs = FleetSpec.from_counts(0, 3, gcs_port=14550, api_ports="free")
    assert {v.gcs_port for v in given_gcs.vehicles} == {14550}
    assert len({v.api_port for v in given_gcs.vehicles}) == 3
    fixed_api = FleetSpec.from_counts(2, 0, gcs_port="free")
    assert [v.api_port for v in fixed_api.vehicles] == [14540, 14541]
    mission = parse_mission((EXAMPLES / "ch6-ismc.toml").read_text(), "ch6-ismc.toml")
    from_file = FleetSpec.from_mission(mission, gcs_port="free", api_ports="free")
    assert len({v.api_port for v in from_file.vehicles} | {from_file.vehicles[0].gcs_port}) == 5
    assert ports.GCS_PORT not in {v.gcs_port for v in from_file.vehicles}


@pytest.mark.parametrize(("choice", "message"), [
    ({"gcs_port": "any"}, "gcs_port must be a UDP port number or 'free', got 'any'"),
    ({"gcs_port": None}, "gcs_port must be"),
    ({"gcs_port": 70000}, "gcs_port must be"),
    ({"api_ports": True}, "api_ports must be"),
    ({"api_ports": 65534}, "3 API ports from 65534 do not fit below 65536"),
])  # fmt: skip
def test_bad_port_choices_are_refused(choice, message):
    with pytest.raises(FleetError, match=message):
        FleetSpec.from_counts(2, 1, **choice)


def test_a_fleet_beyond_250_is_planned_on_networks_of_250():
    """Issue 32: network k's vehicles have the first 250 system ids and send to GCS port P + k;
    no API port is any network's GCS port."""
    spec = FleetSpec.from_counts(500, 500, gcs_port=14550)
    vs = spec.vehicles
    assert plan_problems(vs) == [] and len({(v.network, v.sysid) for v in vs}) == 1000
    for network in range(4):
        on = [v for v in vs if v.network == network]
        assert len(on) == 250 and {v.gcs_port for v in on} == {14550 + network}
        assert sorted(v.sysid for v in on) == [ports.default_sysid(i) for i in range(250)]
    assert not {v.api_port for v in vs} & set(range(14550, 14554)) and len({v.api_port for v in vs}) == 1000
    free = FleetSpec.from_counts(0, 251, gcs_port="free", api_ports="free")
    first = free.vehicles[0].gcs_port
    assert {v.gcs_port for v in free.vehicles} == {first, first + 1} and all(_bindable(p) for p in (first, first + 1))
    assert {v.network for v in free.vehicles[250:]} == {1} and free.vehicles[250].sysid == 1
    world = FleetSpec.from_counts(0, 251, gcs_port="free").in_lockstep(port="free").world
    assert world is not None and world.port not in {first, first + 1} | {v.api_port for v in free.vehicles}
    assert "vehicle-1-1" in FleetSpec.from_counts(0, 251, state_dir="/s").vehicles[250].state_dir
    twice = [vehicle(), vehicle(instance=1, network=1, api_url="udpout:127.0.0.1:14541")]
    assert plan_problems(twice) == []  # one system id on two networks
    assert "duplicate system id 1 on network 1" in plan_problems(twice + [
        vehicle(instance=2, network=1, api_url="udpout:127.0.0.1:14542")])[0]


def test_a_large_fleet_shares_one_telemetry_budget_unless_told_otherwise():
    """Issue 32 item 5: beyond 50 vehicles each gets its share of FLEET_GCS_BYTES_S as MAV_0_RATE."""
    assert all("MAV_0_RATE" not in v.params for v in FleetSpec.from_counts(25, 25).vehicles)
    shares = {(v.params["MAV_0_RATE"], v.params["MAV_1_RATE"]) for v in FleetSpec.from_counts(50, 50).vehicles}
    assert shares == {(FLEET_GCS_BYTES_S // 100,) * 2}
    assert {v.params["MAV_0_RATE"] for v in FleetSpec.from_counts(0, 100, params={"MAV_0_RATE": 0}).vehicles} == {0}
    mission = parse_mission(ring_mission(60), "ring.toml")
    assert {v.params["MAV_0_RATE"] for v in FleetSpec.from_mission(mission).vehicles} == {FLEET_GCS_BYTES_S // 60}


def test_more_vehicles_than_networks_hold_are_refused():
    with pytest.raises(FleetError, match="10001 vehicles: a fleet holds at most 10000"):
        FleetSpec.from_counts(5000, 5001)


@pytest.mark.parametrize("n", [1, 2, 4, 5, 50, 250])
def test_grid_starts_are_spread_out_and_centred(n):
    points = grid_layout(n)
    assert len(points) == n
    closest = min(
        (math.dist(p, q) for i, p in enumerate(points) for q in points[i + 1 :]), default=1.5
    )
    assert closest == pytest.approx(1.5)
    cols = math.ceil(math.sqrt(n))
    assert max(abs(x) for x, _ in points) <= 1.5 * (cols - 1) / 2 + 1e-9


def vehicle(**kw):
    """A VehicleSpec with defaults for the fields a test does not care about."""
    base = {"kind": "quad", "instance": 0, "sysid": 1}
    base.update(kw)
    return VehicleSpec(**base)


@pytest.mark.parametrize(
    ("vehicles", "problem"),
    [
        ([vehicle(), vehicle(instance=1, sysid=1)], "duplicate system id 1"),
        ([vehicle(sysid=245)], "245 is MAVSDK's own system id"),
        ([vehicle(sysid=255)], "255 is the ground station's system id"),
        ([vehicle(sysid=0)], "within 1..254, got 0"),
        ([vehicle(), vehicle(instance=0, sysid=2, api_url="udpout:127.0.0.1:14541")], "duplicate instance 0"),
        ([vehicle(), vehicle(instance=1, sysid=2, api_url="udpout:127.0.0.1:14540")], "duplicate API port 14540"),
        ([vehicle(api_url="udpout:127.0.0.1:14550")], "API port 14550 is the GCS port"),
        ([vehicle(api_url="14540")], "API link: expected udpin:HOST:PORT or udpout:HOST:PORT"),
        ([vehicle(kind="boat")], "kind must be quad or rover"),
        ([vehicle(speedup=0.0)], "speedup must be a positive number"),
        ([], "at least one vehicle"),
    ],
)
def test_bad_plans_are_refused_saying_why(vehicles, problem):
    assert any(problem in p for p in plan_problems(vehicles)), plan_problems(vehicles)
    with pytest.raises(FleetError, match=problem.replace(".", r"\.")):
        FleetSpec(tuple(vehicles))


def test_mission_fleet_takes_ids_kinds_and_starts_from_the_file():
    mission = parse_mission((EXAMPLES / "ch6-ismc.toml").read_text(), "ch6-ismc.toml")
    spec = FleetSpec.from_mission(mission, speedup=10.0, state_dir="/tmp/s")
    assert [(v.sysid, v.instance, v.kind) for v in spec.vehicles] == [
        (a.id, i, a.kind) for i, a in enumerate(mission.agents)
    ]
    assert [(v.x_m, v.y_m, v.heading_rad) for v in spec.vehicles] == [(a.x, a.y, a.heading_rad) for a in mission.agents]
    assert [v.controller for v in spec.vehicles] == [None, None, None, "ismc"]
    assert [v.api_port for v in spec.vehicles] == [14540, 14541, 14542, 14543]
    assert spec.vehicles[3].state_dir == "/tmp/s/vehicle-4"
    lqr = parse_mission((EXAMPLES / "ch5-lqr.toml").read_text())
    assert [v.controller for v in FleetSpec.from_mission(lqr).vehicles] == [None, None, None, "lqr"]
    ch4 = parse_mission((EXAMPLES / "ch4-event-triggered.toml").read_text())
    assert {v.controller for v in FleetSpec.from_mission(ch4).vehicles} == {None}


def test_parameters_by_kind_go_to_that_kind_over_the_fleet_s():
    by_kind = {"quad": {"COM_DISARM_PRFLT": 600, "COM_DL_LOSS_T": 90}, "rover": {}}
    counted = FleetSpec.from_counts(1, 1, params={"COM_DL_LOSS_T": 60}, params_by_kind=by_kind)
    assert [v.params for v in counted.vehicles] == [{"COM_DL_LOSS_T": 90, "COM_DISARM_PRFLT": 600},
                                                    {"COM_DL_LOSS_T": 60}]
    assert "--param=COM_DISARM_PRFLT=600" in counted.vehicles[0].argv() and \
        not any("COM_DISARM_PRFLT" in a for a in counted.vehicles[1].argv())
    mission = parse_mission((EXAMPLES / "ch6-ismc.toml").read_text())
    flown = FleetSpec.from_mission(mission, params_by_kind={"quad": {"COM_DISARM_PRFLT": 600}})
    assert [v.params for v in flown.vehicles] == [{} if v.kind == "rover" else {"COM_DISARM_PRFLT": 600}
                                                  for v in flown.vehicles]
    with pytest.raises(FleetError, match="parameters by kind: no kind boat"):
        FleetSpec.from_counts(1, params_by_kind={"boat": {"X": 1}})


def test_fleet_up_sets_parameters_by_kind():
    from concord.cli import build_parser
    from concord.fleet import _plan

    args = build_parser().parse_args(["fleet", "up", "--quads", "1", "--rovers", "1", "--free-run", "--param",
                                      "COM_DL_LOSS_T=60", "--quad-param", "COM_DISARM_PRFLT=600"])
    spec = _plan(args)
    assert [v.params for v in spec.vehicles] == [{"COM_DL_LOSS_T": 60, "COM_DISARM_PRFLT": 600}, {"COM_DL_LOSS_T": 60}]


def test_mission_with_a_reserved_id_is_refused_naming_the_agent():
    mission = parse_mission((EXAMPLES / "ch6-ismc.toml").read_text(), "m.toml")
    agents = mission.agents[:3] + (dataclasses.replace(mission.agents[3], id=245),)
    mission = dataclasses.replace(mission, agents=agents)
    with pytest.raises(FleetError, match=r"m\.toml: agents\[3\]\.id: 245 is MAVSDK's own system id"):
        FleetSpec.from_mission(mission)


def test_a_mission_of_more_than_250_agents_is_planned_on_networks_and_named_by_agent_ids():
    """Issue 32: agent n of the file is (n div 250, its default system id there); the station
    names each by its agent id, which need not be a system id."""
    mission = parse_mission(ring_mission(260, first_id=1001), "ring.toml")
    spec = FleetSpec.from_mission(mission, gcs_port="free", api_ports="free").in_lockstep(port="free")
    assert [v.network for v in spec.vehicles] == [0] * 250 + [1] * 10 and spec.vehicles[250].sysid == 1
    names = spec.names()
    assert names[(0, 1)] == 1001 and names[(1, 1)] == 1251 and sorted(names.values()) == list(mission.ids)
    first = spec.vehicles[0].gcs_port
    assert [parse_link_url(u)[2] for u in spec.gcs_urls] == [first, first + 1]
    small = parse_mission(ring_mission(4, first_id=300), "small.toml")
    with pytest.raises(FleetError, match=r"small\.toml: agents\[0\]\.id: .*a fleet of 250 or fewer uses agent ids"):
        FleetSpec.from_mission(small)


# --- command lines ------------------------------------------------------------------

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
arena = st.floats(-1e5, 1e5, allow_nan=False)  #: what concord sitl's --start takes
specs = st.builds(
    VehicleSpec,
    kind=st.sampled_from(["quad", "rover"]),
    instance=st.integers(0, 249),
    sysid=st.integers(1, 254).filter(lambda s: ports.sysid_problem(s) is None),
    x_m=arena,
    y_m=arena,
    heading_rad=st.floats(-math.pi, math.pi),
    controller=st.sampled_from([None, "ismc", "lqr"]),
    speedup=st.floats(0.01, 1000),
    home=st.none() | st.tuples(st.floats(-90, 90), st.floats(-180, 180), st.floats(-100, 5000)),
    params=st.dictionaries(
        st.text("ABCDEFGHIJKLMNOPQRSTUVWXYZ_0123456789", min_size=1, max_size=16),
        st.integers(-(2**31), 2**31) | finite,
        max_size=4,
    ),
    state_dir=st.none() | st.just("/tmp/state dir/vehicle-1"),
    signing_key=st.none() | st.just("/tmp/key.hex"),
)


@settings(max_examples=300)
@given(specs)
def test_argv_round_trip(spec):
    args = spec.argv()
    assert args[0] == spec.kind
    assert all(a.startswith("--") and "=" in a for a in args[1:])  # no value can pass for an option
    back = VehicleSpec.from_argv(args)
    assert back.heading_rad == pytest.approx(spec.heading_rad, abs=1e-12)
    assert back.params == spec.params
    assert VehicleSpec(**{**back.__dict__, "heading_rad": spec.heading_rad}) == spec


def test_argv_reads_like_the_concord_sitl_usage():
    spec = vehicle(kind="rover", instance=2, sysid=7, x_m=-1.5, y_m=0.25, heading_rad=math.pi / 2,
                   params={"COM_DL_LOSS_T": 60, "MIS_TAKEOFF_ALT": 1.5}, speedup=5.0)
    assert spec.argv() == [
        "rover", "--instance=2", "--sysid=7", "--gcs-url=udpout:127.0.0.1:14550",
        "--api-url=udpout:127.0.0.1:14542", "--speedup=5", "--start=-1.5,0.25,90",
        "--param=COM_DL_LOSS_T=60", "--param=MIS_TAKEOFF_ALT=1.5",
    ]  # fmt: skip


def test_from_argv_applies_the_concord_sitl_defaults_and_rejects_nonsense():
    spec = VehicleSpec.from_argv(["quad", "--instance", "11"])
    assert (spec.sysid, spec.api_port, spec.gcs_port) == (12, 14552, 14550)
    for bad in (["boat"], ["quad", "--start=1"], ["quad", "--param=X"], ["quad", "--speedup=fast"]):
        with pytest.raises(ValueError, match="argument"):
            VehicleSpec.from_argv(bad)


def test_client_urls():
    assert client_url("udpout:127.0.0.1:14541") == "udpin://127.0.0.1:14541"
    assert client_url("udpout:127.0.0.1:14541", "mavutil") == "udpin:127.0.0.1:14541"
    assert client_url("udpin:0.0.0.0:14541", "mavutil") == "udpout:0.0.0.0:14541"


def test_parse_param():
    assert parse_param("COM_DL_LOSS_T=60") == ("COM_DL_LOSS_T", 60)
    assert parse_param("MIS_TAKEOFF_ALT=-1.5") == ("MIS_TAKEOFF_ALT", -1.5)
    for bad in ("X", "=1", "X=", "X=one", "X=nan", "A-B=1", "ABCDEFGHIJKLMNOPQ=1"):
        with pytest.raises(ValueError):
            parse_param(bad)


def test_children_write_bytecode():
    env = child_environment({"PYTHONDONTWRITEBYTECODE": "1", "PATH": "/bin"})
    assert env == {"PATH": "/bin"}


# --- running fake fleets ------------------------------------------------------------


@pytest.mark.timeout(30)
def test_start_and_stop(fake_env):
    fake_env("")
    fleet = Fleet(FleetSpec.from_counts(2, 2, speedup=5), command=FAKE, ready_timeout_s=20)
    with fleet:
        assert [v.sysid for v in fleet.vehicles] == [1, 2, 3, 4]
        assert all(v.running and "ready" in v.ready_line for v in fleet.vehicles)
        assert fleet.vehicles[2].ready_line.startswith("concord sitl rover: system 3,")
        assert "5x" in fleet.vehicles[0].ready_line
        assert fleet.by_sysid(4).api_url == "udpin://127.0.0.1:14543"
        assert fleet.by_sysid(4).mavutil_url == "udpin:127.0.0.1:14543"
        assert fleet.by_sysid(4).gcs_url == "udpin:127.0.0.1:14550"
        assert fleet.by_sysid(4).gcs_mavsdk_url == "udpin://127.0.0.1:14550"
        assert (fleet.by_sysid(4).api_port, fleet.by_sysid(4).gcs_port) == (14543, 14550)
        pids = [v.pid for v in fleet.vehicles]
        t0 = time.monotonic()
    assert time.monotonic() - t0 < 2.0
    assert [v.returncode for v in fleet.vehicles] == [0, 0, 0, 0]  # SIGTERM, clean exit
    assert all_gone(pids)
    fleet.stop()  # twice is fine


@pytest.mark.timeout(30)
def test_a_vehicle_that_fails_stops_the_others_and_shows_its_stderr(fake_env):
    fake_env("fail=3,delay=0.3")
    fleet = Fleet(FleetSpec.from_counts(4, 1), command=FAKE, ready_timeout_s=20)
    with pytest.raises(FleetStartError) as info:
        fleet.start()
    message = str(info.value)
    assert message.startswith("vehicle system id 3 (quad, instance 2, pid ")
    assert "exited with status 3 before it was ready" in message
    assert "fake failure of system 3" in message and "--sysid=3" in message
    assert all(v.returncode is not None for v in fleet.vehicles)


@pytest.mark.timeout(30)
def test_a_vehicle_that_never_gets_ready_times_out(fake_env):
    fake_env("hang=2")
    fleet = Fleet(FleetSpec.from_counts(0, 3), command=FAKE, ready_timeout_s=1.5)
    t0 = time.monotonic()
    with pytest.raises(FleetStartError, match=r"system id 2 .* not ready after 1.5 s \(1 of 3 vehicles waiting"):
        fleet.start()
    assert time.monotonic() - t0 < 4.5
    assert all_gone([v.pid for v in fleet.vehicles])


@pytest.mark.timeout(30)
def test_a_missing_program_is_a_clear_error():
    fleet = Fleet(FleetSpec.from_counts(1, 0), command=["/nonexistent/concord-sitl"])
    with pytest.raises(FleetStartError, match="cannot start /nonexistent/concord-sitl"):
        fleet.start()


@pytest.mark.timeout(60)
def test_chatty_vehicles_never_block_on_a_full_pipe(fake_env):
    fake_env("spam=1000000")  # 1 MB on each of stdout and stderr, far beyond a pipe's 64 kB
    with Fleet(FleetSpec.from_counts(2, 1), command=FAKE, ready_timeout_s=40) as fleet:
        assert all(v.ready_line for v in fleet.vehicles)
        assert len(fleet.vehicles[0].stderr) == 40  # a bounded tail is kept


@pytest.mark.timeout(30)
def test_a_vehicle_that_ignores_sigterm_is_killed(fake_env):
    fake_env("ignore_term")
    fleet = Fleet(FleetSpec.from_counts(1, 1), command=FAKE, stop_timeout_s=0.5).start()
    t0 = time.monotonic()
    fleet.stop()
    assert time.monotonic() - t0 < 2.0
    assert [v.returncode for v in fleet.vehicles] == [-signal.SIGKILL] * 2


@pytest.mark.timeout(30)
def test_a_vehicle_that_dies_is_reported_and_the_others_keep_running(fake_env):
    fake_env("die=2:0.3")
    died = []
    with Fleet(FleetSpec.from_counts(3, 0), command=FAKE, on_exit=died.append) as fleet:
        deadline = time.monotonic() + 5
        while not died and time.monotonic() < deadline:
            time.sleep(0.05)
        assert [v.sysid for v in died] == [2] and died[0].returncode == 1
        assert "dying as asked" in died[0].stderr_tail()
        assert [v.sysid for v in fleet.running] == [1, 3]
    assert len(died) == 1  # the stop itself is not reported


@pytest.mark.timeout(30)
def test_a_fleet_started_from_a_short_lived_thread_survives_the_thread(fake_env):
    """PR_SET_PDEATHSIG fires when the forking *thread* ends; the launcher forks from its own."""
    fake_env("")
    box = []
    worker = threading.Thread(target=lambda: box.append(Fleet(FleetSpec.from_counts(1, 1), command=FAKE).start()))
    worker.start()
    worker.join()
    fleet = box[0]
    time.sleep(0.5)
    assert [v.returncode for v in fleet.vehicles] == [None, None]
    fleet.stop()


LAUNCHER = textwrap.dedent(
    """
    import sys, time
    from gcs.launcher import Fleet, FleetSpec
    fleet = Fleet(FleetSpec.from_counts(3, 2), command=sys.argv[1:]).start()
    print(" ".join(str(v.pid) for v in fleet.vehicles), flush=True)
    time.sleep(60)
    """
)


@pytest.mark.timeout(30)
@pytest.mark.parametrize("how", ["SIGKILL", "exit"])
def test_no_orphans_when_the_launcher_is_killed_or_exits(fake_env, how):
    fake_env("")
    script = LAUNCHER if how == "SIGKILL" else LAUNCHER.replace("time.sleep(60)", "sys.exit(0)")
    launcher = subprocess.Popen([sys.executable, "-c", script, *FAKE], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    pids = [int(p) for p in launcher.stdout.readline().split()]
    assert len(pids) == 5 and not any(gone(p) for p in pids)
    if how == "SIGKILL":
        launcher.kill()
    launcher.wait(10)
    assert all_gone(pids, 5.0), [p for p in pids if not gone(p)]


ORPHAN = textwrap.dedent(
    f"""
    import os, subprocess, sys
    env = {{**os.environ, "{PARENT_PID_ENV}": str(os.getpid())}}
    child = subprocess.Popen(sys.argv[1:], env=env, stdout=subprocess.DEVNULL)
    print(child.pid, flush=True)
    os._exit(0)  # gone before the child has started Python, let alone asked for its signal
    """
)


@pytest.mark.timeout(30)
def test_a_vehicle_whose_launcher_died_while_it_started_exits():
    launcher = subprocess.run([sys.executable, "-c", ORPHAN, *FAKE, "rover"], capture_output=True, text=True,
                              cwd=ROOT, timeout=20)
    child = int(launcher.stdout.split()[0])
    assert all_gone([child], 10.0), "the orphan runs on"


def test_a_launcher_that_lives_on_keeps_its_vehicle_though_a_wrapper_forked_it():
    """A wrapper that forks (its child's parent is not the launcher) is no orphaning."""
    code = "from mission.wire.vehicle_args import ask_for_death_signal as a; import os; a(); print(os.environ.get(%r))"
    done = subprocess.run([sys.executable, "-c", code % PARENT_PID_ENV], capture_output=True, text=True, cwd=ROOT,
                          env={**child_environment(), PARENT_PID_ENV: "1"}, timeout=30)
    assert done.returncode == 0 and done.stdout.strip() == "None"  # and its own children do not see it


AT_FORK = textwrap.dedent(
    """
    import os, sys
    from gcs.launcher import Fleet, FleetSpec
    os.register_at_fork(after_in_child=lambda: open(sys.argv[1], "a").write("forked with Python\\n"))
    with Fleet(FleetSpec.from_counts(1, 1), command=sys.argv[2:]) as fleet:
        pass
    """
)


@pytest.mark.timeout(30)
def test_the_launcher_forks_without_running_python_in_the_child(tmp_path, fake_env):
    """No preexec_fn: a library's fork handlers (gRPC's, under MAVSDK) never run in a vehicle's fork."""
    fake_env("")
    marks = tmp_path / "at-fork"
    done = subprocess.run([sys.executable, "-c", AT_FORK, str(marks), *FAKE], capture_output=True, text=True,
                          cwd=ROOT, timeout=25)
    assert done.returncode == 0, done.stderr
    assert not marks.exists(), marks.read_text()


# --- the fork server -------------------------------------------------------------


def _parent(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


@pytest.mark.timeout(60)
def test_real_vehicles_are_forked_from_one_server_and_their_ends_are_reported():
    """With the default command the vehicles come from the fork server: its children,
    each in its own process group; one killed is reported with its signal, the rest
    run on; stopping the fleet ends them and the server."""
    died = []
    spec = FleetSpec.from_counts(1, 2, gcs_port="free", api_ports="free")
    with Fleet(spec, on_exit=died.append) as fleet:
        server = fleet.fork_server
        assert server is not None and server.running
        pids = [v.pid for v in fleet.vehicles]
        assert all(_parent(p) == server.pid and os.getpgid(p) == p for p in pids)
        assert all(v.ready_line.startswith("concord sitl ") for v in fleet.vehicles)
        titles = [Path(f"/proc/{p}/cmdline").read_bytes().decode() for p in pids]  # what ps and pgrep show
        assert all(f" -m concord sitl {v.kind} --instance={v.instance} --sysid={v.sysid} " in t
                   for v, t in zip(fleet.vehicles, titles)), titles
        os.kill(pids[1], signal.SIGKILL)
        deadline = time.monotonic() + 5
        while not died and time.monotonic() < deadline:
            time.sleep(0.05)
        assert [v.sysid for v in died] == [2] and died[0].returncode == -signal.SIGKILL
        assert [v.sysid for v in fleet.running] == [1, 3]
    assert all_gone(pids + [server.pid], 5.0)
    assert [v.returncode for v in fleet.vehicles] == [0, -signal.SIGKILL, 0]  # the others stopped on SIGTERM


@pytest.mark.timeout(60)
def test_a_fleet_in_two_hosts_is_eight_vehicles_and_a_dead_host_reports_each_of_its_own():
    """hosts=2: eight vehicles in two processes forked from the server, cut by work (the two
    quadrotors and a robot, the five other robots), each its own system with its own ready line and GCS socket
    (the roster has eight addresses) and
    heard on the GCS port; a host killed is each of its vehicles reported ended, the other
    host's run on; stopping ends the rest, each vehicle with its own counts line."""
    from gcs.link import GcsLink

    died = []
    spec = FleetSpec.from_counts(2, 6, speedup=5.0, gcs_port="free", api_ports="free")
    with Fleet(spec, on_exit=died.append, hosts=2) as fleet:
        assert [[v.sysid for v in h.vehicles] for h in fleet.hosts] == [[1, 2, 3], [4, 5, 6, 7, 8]]
        assert [len({v.pid for v in h.vehicles}) for h in fleet.hosts] == [1, 1]
        assert len({v.pid for v in fleet.vehicles}) == 2 and _parent(fleet.vehicles[0].pid) == fleet.fork_server.pid
        assert [int(v.ready_line.split("system ")[1].split(",")[0]) for v in fleet.vehicles] == list(range(1, 9))
        assert len(set(fleet.roster().values())) == 8 and None not in fleet.roster().values()
        title = Path(f"/proc/{fleet.vehicles[0].pid}/cmdline").read_bytes().decode()
        assert " -m sitl.host --vehicle quad --instance=0 " in title, title
        link = GcsLink(f"udpin:127.0.0.1:{fleet.vehicles[0].gcs_port}")
        heard: set[int] = set()
        deadline = time.monotonic() + 20
        while len(heard) < 8 and time.monotonic() < deadline:
            time.sleep(0.05)
            heard |= {sysid for sysid, _ in link.poll(time.monotonic())}
        link.close()
        assert heard == set(range(1, 9))
        os.kill(fleet.hosts[1].pid, signal.SIGKILL)
        deadline = time.monotonic() + 5
        while len(died) < 5 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert sorted(v.sysid for v in died) == list(range(4, 9)) and all(v.returncode == -signal.SIGKILL for v in died)
        assert [v.sysid for v in fleet.running] == [1, 2, 3]
    assert [v.returncode for v in fleet.vehicles] == [0, 0, 0] + [-signal.SIGKILL] * 5
    assert all(v.counts() is not None for v in fleet.vehicles[:3])  # each read its own counts line
    assert all(any(line.startswith(f"concord sitl system {v.sysid}: counts ") for line in v.stdout)
               for v in fleet.vehicles[:3])


def test_hosts_are_cut_from_the_plan_by_work_not_by_count():
    """In lockstep every host waits for the busiest: a quadrotor in a host is about 2.4 robots."""
    from types import SimpleNamespace

    from gcs.launcher.placement import cut_into_hosts

    def cut(kinds: str, hosts: int) -> list[str]:
        fleet = [SimpleNamespace(spec=SimpleNamespace(kind="quad" if k == "q" else "rover"), k=k) for k in kinds]
        return ["".join(v.k for v in run) for run in cut_into_hosts(fleet, hosts)]

    assert cut("rrrrr", 2) == ["rrr", "rr"]  # even work: as even in count, the longer first
    assert cut("q" * 25 + "r" * 25, 2) == ["q" * 18, "q" * 7 + "r" * 25]
    assert cut("qqrrrrrr", 2) == ["qqr", "rrrrr"]
    assert cut("qqrrrrr", 2) == ["qq", "rrrrr"]
    assert cut("qqq", 5) == ["q", "q", "q"]  # no empty host


def test_hosts_need_the_default_vehicle_command():
    with pytest.raises(FleetError, match="default vehicle command"):
        Fleet(FleetSpec.from_counts(0, 3), command=FAKE, hosts=2)
    with pytest.raises(FleetError, match="at least 1"):
        Fleet(FleetSpec.from_counts(0, 3), hosts=0)


@pytest.mark.timeout(60)
def test_no_forked_vehicle_outlives_a_launcher_killed_outright():
    script = LAUNCHER.replace("command=sys.argv[1:]", "").replace(
        'print(" ".join(str(v.pid) for v in fleet.vehicles), flush=True)',
        'print(" ".join(str(v.pid) for v in [*fleet.vehicles, fleet.fork_server]), flush=True)')
    script = script.replace("FleetSpec.from_counts(3, 2)",
                            "FleetSpec.from_counts(1, 1, gcs_port='free', api_ports='free')")
    launcher = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    pids = [int(p) for p in launcher.stdout.readline().split()]
    assert len(pids) == 3 and not any(gone(p) for p in pids)
    launcher.kill()
    launcher.wait(10)
    assert all_gone(pids, 5.0), [p for p in pids if not gone(p)]


def test_a_vehicle_whose_end_comes_with_its_spawn_answer_is_seen_ended():
    """The server's answer and the child's end can be read in one pump, before the
    launcher has made the child's handle: the end must not be lost (the handle would
    then say "running" until the server went)."""
    import json
    import socket

    from gcs.launcher import ForkServer

    server = ForkServer()
    server.sock, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    try:
        theirs.send(json.dumps({"spawned": 0, "pid": 424242}).encode())
        theirs.send(json.dumps({"exited": 424242, "status": 2}).encode())
        child = server.spawn(["rover"])
        assert child.poll() == 2 and child.wait(0.1) == 2
        data, fds, _, _ = socket.recv_fds(theirs, 1 << 16, 2)
        assert json.loads(data) == {"spawn": 0, "argv": ["rover"], "program": "sitl"} and len(fds) == 2
        for fd in fds:
            os.close(fd)
        child.stdout.close(), child.stderr.close()
    finally:
        server.sock.close(), theirs.close()


def test_a_fork_server_that_cannot_load_is_a_clear_start_error(monkeypatch):
    monkeypatch.setattr("gcs.launcher.fleet.default_fork_server_command",
                        lambda: [sys.executable, "-c", "import sys; sys.exit('no vehicle code here')"])
    fleet = Fleet(FleetSpec.from_counts(0, 1, gcs_port="free", api_ports="free"), ready_timeout_s=5)
    with pytest.raises(FleetStartError, match="fork server"):
        fleet.start()
    assert fleet.running == []


# --- concord fleet up ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([], "no vehicles"),
        (["--quads", "-1"], "argument --quads: expected a whole number from 0 to 10000"),
        (["--quads", "two"], "argument --quads"),
        (["--quads", "5000", "--rovers", "5001"], "10001 vehicles: a fleet holds at most 10000"),
        (["--quads", "1", "--speedup", "0"], "argument --speedup"),
        (["--quads", "1", "--speedup", "nan"], "argument --speedup"),
        (["--quads", "1", "--param", "COM_DL_LOSS_T"], "argument --param: expected NAME=VALUE"),
        (["--quads", "1", "--param", "X=abc"], "X: expected a number"),
        (["--quads", "1", "--rover-param", "COM_DL_LOSS_T"], "argument --rover-param: expected NAME=VALUE"),
        (["--quads", "1", "--signing-key", "/nonexistent/key"], "--signing-key: cannot read /nonexistent/key"),
        (["--quads", "1", "--colour", "red"], "unrecognized arguments: --colour red"),
        (["--mission", "/nonexistent.toml"], "invalid mission: /nonexistent.toml: file: cannot read"),
        (["--mission", str(EXAMPLES / "ch6-ismc.toml"), "--quads", "1"], "either --mission FILE or --quads"),
        (["--quads", "1", "--gcs-port", "0"], "argument --gcs-port: expected a UDP port (1 to 65535) or 'free'"),
        (["--quads", "1", "--api-ports", "any"], "argument --api-ports: expected a UDP port"),
        (["--quads", "3", "--api-ports", "65534"], "3 API ports from 65534 do not fit below 65536"),
        (["--quads", "3", "--hosts", "0"], "argument --hosts: expected 'auto', 'each' or a number of processes"),
    ],
)
def test_fleet_up_bad_flags_exit_2_with_one_line(capsys, argv, message):
    from concord.cli import main

    try:
        code = main(["fleet", "up", *argv])
    except SystemExit as exit_:
        code = exit_.code
    out, err = capsys.readouterr()
    assert code == 2, err
    assert out == ""
    assert len(err.splitlines()) == 1, err
    assert err.startswith("concord fleet up: error: ") and message in err


def test_fleet_up_bad_flags_as_a_user_runs_them():
    result = subprocess.run(
        [sys.executable, "-m", "concord", "fleet", "up", "--rovers", "1", "--speedup", "-2"],
        capture_output=True, text=True, cwd=ROOT, timeout=30, env=child_environment(),
    )  # fmt: skip
    assert (result.returncode, result.stdout) == (2, "")
    assert result.stderr == (
        "concord fleet up: error: argument --speedup: expected 'max' or a speedup above 0 and at most 1000, got '-2'\n"
    )


def test_fleet_up_invalid_mission_file_names_the_field(tmp_path, capsys):
    from concord.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text((EXAMPLES / "ch6-ismc.toml").read_text().replace('kind = "quad"', 'kind = "boat"'))
    assert main(["fleet", "up", "--mission", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "agents[3].kind" in err


def fleet_up(*argv, env=None):
    """Start `concord fleet up` with the fake vehicle; read up to its 'ready' line.
    Its faulthandler is on, so :func:`finish` can show where a hung launcher is stuck."""
    env = {**child_environment(), "CONCORD_SITL_COMMAND": " ".join(FAKE), "PYTHONFAULTHANDLER": "1", **(env or {})}
    proc = subprocess.Popen(
        [sys.executable, "-m", "concord", "fleet", "up", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=env,
    )
    lines = []
    for line in proc.stdout:
        lines.append(line.rstrip("\n"))
        if " ready in " in line:
            break
    return proc, lines


def finish(proc, timeout_s: float = 10.0):
    """``proc.communicate()``; if the launcher has not ended in ``timeout_s``, fail with
    the stack of each of its threads (SIGABRT makes its faulthandler print them)."""
    try:
        return proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        out, err = proc.communicate(timeout=10)
        pytest.fail(f"concord fleet up still running {timeout_s:g} s after the signal; its stderr:\n{err}")


def world_pid(lines):
    """The world's pid, from the World line."""
    (line,) = [line for line in lines if line.startswith("World:")]
    return int(line.rsplit("pid ", 1)[1].rstrip(")"))


def table_pids(lines):
    """The pid column of the endpoint table."""
    rows = [line.split() for line in lines]
    return [int(r[-1]) for r in rows if r and r[0].isdigit() and r[-1].isdigit()]


@pytest.mark.timeout(30)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_fleet_up_prints_the_table_and_stops_cleanly_on_a_signal(sig):
    proc, lines = fleet_up("--quads", "2", "--rovers", "1", "--speedup", "4", "--param", "COM_DL_LOSS_T=60")
    assert lines[0] == "starting 3 vehicles ..."
    assert lines[1].split()[:2] == ["sysid", "kind"]
    rows = [line.split() for line in lines[2:5]]
    assert [(r[0], r[1]) for r in rows] == [("1", "quad"), ("2", "quad"), ("3", "rover")]
    assert "udpin://127.0.0.1:14542" in lines[4] and "udpin:127.0.0.1:14550" in lines[4]
    assert lines[5] == 'MAVSDK:    await mavsdk.add_any_connection("udpin://127.0.0.1:14540")'
    assert lines[-3].startswith("World:     udpout:127.0.0.1:4560 "
                                "(one clock, lockstep at most 4x; robots collide; pid ")
    keys = lines[-2].split()  # the run's fresh keys, for concord gcs --keys: owner only, gone at the end
    assert lines[-2].startswith("Keys:      every frame signed with a fresh key; signing.key, world.key in /tmp/")
    folder = Path(keys[keys.index("--keys") + 1])
    assert (sorted(p.name for p in folder.iterdir()) == ["signing.key", "world.key"]
            and folder.stat().st_mode & 0o777 == 0o700)
    assert "3 vehicles ready in" in lines[-1] and "in lockstep, at most 4x; Ctrl-C stops them all" in lines[-1]
    pids = table_pids(lines)
    assert len(pids) == 3 and not any(gone(p) for p in pids)
    pids.append(world_pid(lines))  # the world stops with them
    proc.send_signal(sig)
    out, err = finish(proc)
    assert proc.returncode == 0, err
    assert out.splitlines()[-2:] == ["stopping 3 vehicles ...", "stopped"]
    assert all_gone(pids, 1.0) and not folder.exists()


@pytest.mark.timeout(30)
def test_fleet_up_on_ports_of_ones_choice():
    proc, lines = fleet_up("--quads", "1", "--rovers", "1", "--gcs-port", "free", "--api-ports", "24000")
    try:
        rows = [line.split() for line in lines[2:4]]
        gcs = rows[0][-2]
        assert gcs.startswith("udpin:127.0.0.1:") and gcs != "udpin:127.0.0.1:14550" and rows[1][-2] == gcs
        assert [r[-3] for r in rows] == ["udpin://127.0.0.1:24000", "udpin://127.0.0.1:24001"]
        assert f"every vehicle sends to UDP 127.0.0.1:{gcs.rsplit(':', 1)[1]}" in lines[6]
    finally:
        proc.send_signal(signal.SIGINT)
        finish(proc)
    assert proc.returncode == 0


@pytest.mark.timeout(30)
def test_fleet_up_killed_leaves_no_vehicle_behind():
    proc, lines = fleet_up("--mission", str(EXAMPLES / "ch6-ismc.toml"))
    pids = table_pids(lines)
    assert [line.split()[0] for line in lines[2:6]] == ["1", "2", "3", "4"] and len(pids) == 4
    world = world_pid(lines)
    proc.kill()
    proc.communicate(timeout=10)
    assert all_gone(pids + [world], 5.0)


@pytest.mark.timeout(30)
def test_fleet_up_reports_a_dead_vehicle_and_keeps_the_rest():
    proc, lines = fleet_up("--rovers", "3", env={"FAKE_VEHICLE": "die=2:1.0"})  # after the world is up
    pids = table_pids(lines)
    time.sleep(2.0)
    assert [gone(p) for p in pids] == [False, True, False]
    proc.send_signal(signal.SIGINT)
    out, err = finish(proc)
    assert proc.returncode == 0
    assert "vehicle system id 2 (rover, instance 1, pid" in err and "exited with status 1; 2 of 3 still running" in err
    assert "dying as asked" in err
    assert out.splitlines()[-2] == "stopping 2 vehicles ..."


def test_fleet_up_exits_1_when_it_cannot_make_the_state_folder(tmp_path):
    (tmp_path / "file").write_text("")
    result = subprocess.run(
        [sys.executable, "-m", "concord", "fleet", "up", "--quads", "1", "--state-dir", str(tmp_path / "file")],
        capture_output=True, text=True, cwd=ROOT, timeout=20,
        env={**child_environment(), "CONCORD_SITL_COMMAND": " ".join(FAKE)},
    )  # fmt: skip
    assert result.returncode == 1
    assert result.stderr.splitlines() == [
        f"concord fleet up: cannot make the state folder {tmp_path / 'file' / 'vehicle-1'}: Not a directory"]


@pytest.mark.timeout(30)
def test_fleet_up_exits_1_when_a_vehicle_fails_to_start():
    env = {**child_environment(), "CONCORD_SITL_COMMAND": " ".join(FAKE), "FAKE_VEHICLE": "fail=1"}
    result = subprocess.run(
        [sys.executable, "-m", "concord", "fleet", "up", "--quads", "2"],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=20,
    )  # fmt: skip
    assert result.returncode == 1
    assert "concord fleet up: vehicle system id 1 (quad, instance 0" in result.stderr
    assert "fake failure of system 1" in result.stderr


# --- the pytest plugin --------------------------------------------------------------


@pytest.mark.timeout(30)
def test_sitl_fleet_fixture_with_the_fake_vehicle(sitl_fleet, fake_env, tmp_path):
    fake_env("")
    fleet = sitl_fleet(quads=1, rovers=2, speedup=5.0, params={"COM_DL_LOSS_T": 60}, command=FAKE,
                       state_dir=tmp_path)  # fmt: skip
    assert [(v.sysid, v.kind) for v in fleet.vehicles] == [(1, "quad"), (2, "rover"), (3, "rover")]
    assert (tmp_path / "vehicle-3").is_dir()
    other = sitl_fleet(mission=EXAMPLES / "ch6-ismc.toml", command=FAKE)  # ports clash with the first: fine for fakes
    assert [v.sysid for v in other.vehicles] == [1, 2, 3, 4]
    assert "--controller=ismc" in other.vehicles[3].spec.argv()
    assert {v.gcs_port for v in fleet.vehicles + other.vehicles} == {ports.GCS_PORT}
    assert [v.api_port for v in other.vehicles] == [14540, 14541, 14542, 14543]  # PX4's, by default


@pytest.mark.timeout(30)
def test_sitl_fleet_free_ports_and_a_spec_of_ones_own(sitl_fleet, fake_env):
    fake_env("")
    a = sitl_fleet(quads=2, ports="free", command=FAKE)
    b = sitl_fleet(mission=EXAMPLES / "ch6-ismc.toml", ports="free", command=FAKE)
    used = [v.api_port for v in a.vehicles + b.vehicles] + [a.vehicles[0].gcs_port, b.vehicles[0].gcs_port]
    assert len(set(used)) == len(used) and ports.GCS_PORT not in used and ports.API_BASE_PORT not in used
    assert f"GCS udpout:127.0.0.1:{b.vehicles[2].gcs_port}, API udpout:127.0.0.1:{b.vehicles[2].api_port}" in (
        b.vehicles[2].ready_line)
    planned = FleetSpec((dataclasses.replace(FleetSpec.from_counts(0, 1).vehicles[0], sysid=9),))
    c = sitl_fleet(spec=planned, command=FAKE)
    assert c.spec is planned and c.vehicles[0].ready_line.startswith("concord sitl rover: system 9,")
    with pytest.raises(ValueError, match="ports must be one of"):
        sitl_fleet(ports="px4")
    with pytest.raises(TypeError, match="takes the plan as it is"):
        sitl_fleet(spec=planned, speedup=2.0)


def test_the_plugin_is_registered():
    from importlib.metadata import entry_points

    assert [e.value for e in entry_points(group="pytest11") if e.name == "concord"] == ["gcs.pytest_plugin"]


# --- real vehicles ------------------------------------------------------------------


def _have_sitl() -> bool:
    """Whether `concord sitl` exists yet."""
    result = subprocess.run(
        [sys.executable, "-m", "concord", "sitl", "--help"], capture_output=True, cwd=ROOT, timeout=60,
        env=child_environment(),
    )
    return result.returncode == 0


needs_sitl = pytest.mark.skipif(not _have_sitl(), reason="`concord sitl` does not exist yet")


@needs_sitl
@pytest.mark.timeout(90)
def test_real_quad_and_rover_send_heartbeats_on_their_api_ports_with_their_kind_s_parameters(sitl_fleet):
    """A quad-only parameter given by kind reaches the quad, and the robot (which would
    refuse it and not start) starts without it."""
    from pymavlink import mavutil

    from tests.sitl_process import read_param

    fleet = sitl_fleet(quads=1, rovers=1, speedup=5.0, params={"COM_DL_LOSS_T": 60},
                       params_by_kind={"quad": {"COM_DISARM_PRFLT": 600}}, ports="free")
    for v in fleet.vehicles:
        link = mavutil.mavlink_connection(v.mavutil_url, source_system=255, dialect="common")
        try:
            beat = link.wait_heartbeat(timeout=15)
            assert beat is not None, f"no heartbeat from {v.describe()} on {v.mavutil_url}"
            assert beat.get_srcSystem() == v.sysid
            assert beat.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
            assert read_param(link, "COM_DL_LOSS_T").param_value == 60
            if v.kind == "quad":
                assert read_param(link, "COM_DISARM_PRFLT").param_value == 600
        finally:
            link.close()
    assert all(v.running for v in fleet.vehicles)


@needs_sitl
@pytest.mark.timeout(60)
def test_real_vehicle_accepts_every_flag_the_launcher_writes(tmp_path):
    spec = FleetSpec.from_counts(
        1, 1, speedup=2.0, state_dir=tmp_path, home=(43.07, -89.4, 270.0), controller="lqr", spacing_m=2.0,
        gcs_port="free", api_ports="free",
    )
    with Fleet(spec, ready_timeout_s=45) as fleet:
        assert all(v.running for v in fleet.vehicles)
        assert fleet.vehicles[0].ready_line.startswith("concord sitl quad")


@needs_sitl
@pytest.mark.timeout(90)
def test_real_fleet_up_from_a_mission_reaches_the_gcs_port_and_stops_on_ctrl_c():
    from pymavlink import mavutil

    (gcs_port,) = free_udp_ports(1)  # (not PX4's 14550: a QGroundControl may be running)
    gcs_link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255, dialect="common")
    proc = None
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "concord", "fleet", "up", "--mission", str(EXAMPLES / "ch6-ismc.toml"),
             "--speedup", "5", f"--gcs-port={gcs_port}", "--api-ports=free"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=child_environment(),
        )  # fmt: skip
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if " ready in " in line:
                break
        assert " ready in " in lines[-1], "".join(lines) + proc.stderr.read()
        pids = table_pids(lines)
        kinds = {}
        deadline = time.monotonic() + 20
        while len(kinds) < 4 and time.monotonic() < deadline:
            beat = gcs_link.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            if beat is not None:
                kinds[beat.get_srcSystem()] = beat.type
        rover, quad = mavutil.mavlink.MAV_TYPE_GROUND_ROVER, mavutil.mavlink.MAV_TYPE_QUADROTOR
        assert kinds == {1: rover, 2: rover, 3: rover, 4: quad}
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=15)
        assert proc.returncode == 0, err
        assert all_gone(pids, 1.0)
    finally:
        gcs_link.close()
        if proc is not None and proc.poll() is None:
            proc.kill()


def test_a_payload_goes_from_the_mission_to_the_vehicle_command_line():
    from mission.files.missionfile import examples_dir

    spec = FleetSpec.from_mission(load_mission(examples_dir() / "ch6-ismc-payload.toml"))
    quad = next(v for v in spec.vehicles if v.kind == "quad")
    assert "--payload-kg=0.17" in quad.argv() and "--payload-offset=0.2313,-0.2313,0" in quad.argv()
    back = VehicleSpec.from_argv(quad.argv())
    assert (back.payload_kg, back.payload_offset_m) == (0.17, (0.2313, -0.2313, 0.0))
    assert not any(a.startswith("--payload") for v in spec.vehicles if v.kind == "rover" for a in v.argv())


def test_argv_carries_the_airframe_and_a_kind_takes_only_its_own():
    spec = VehicleSpec.from_argv(["quad", "--airframe=x500"])
    assert spec.airframe == "x500" and "--airframe=x500" in spec.argv()
    assert VehicleSpec.from_argv(spec.argv()) == spec
    with pytest.raises(ValueError, match="x500 is not a rover.s .a rover is qbot."):
        VehicleSpec.from_argv(["rover", "--airframe=x500"])
