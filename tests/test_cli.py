"""The concord command: mission check and mission simulate, as a user runs them."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from concord.cli import main
from mission.files.missionfile import load_mission

EXAMPLES = Path(__file__).resolve().parents[1] / "mission" / "examples"
NAMES = [p.stem for p in sorted(EXAMPLES.glob("*.toml"))]
CH4 = str(EXAMPLES / "ch4-event-triggered.toml")


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("name", NAMES)
def test_check_every_example(capsys, name):
    code, out, err = run(capsys, "mission", "check", str(EXAMPLES / f"{name}.toml"))
    lines = out.strip().splitlines()
    assert code == 0, out + err
    assert len(lines) >= 3 and all(line.startswith("✓ ") for line in lines[1:])


def test_check_prints_the_ch4_numbers(capsys):
    code, out, _ = run(capsys, "mission", "check", CH4)
    assert code == 0
    assert "2·4 + 1.5·2.4 = 11.6 < 1/0.08536 = 11.72" in out
    assert "3.6 < h = 4 s" in out


def test_check_exits_1_when_a_condition_fails(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(Path(CH4).read_text().replace("sigma = 2.4", "sigma = 3.0"))
    code, out, _ = run(capsys, "mission", "check", str(bad))
    assert code == 1
    assert "✗ Theorem 4.1 (4.11)" in out


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("name = ", "syntax"),
        ('name = "x"\nprotocol = "telepathy"', "protocol"),
        (Path(CH4).read_text().replace("[event]", "[sampling]"), "sampling"),
        (Path(CH4).read_text().replace("[event]", "[unused]"), "event"),
        (Path(CH4).read_text().replace("[1, 4, 0.025]", "[1, 9, 0.025]"), "topology.graphs[0].edges[1]"),
        (Path(CH4).read_text().replace('kind = "rover"', 'kind = "boat"', 1), "agents[0].kind"),
        (Path(CH4).read_text().replace("h_s = 4.0", 'h_s = "four"'), "event.h_s"),
        ("colour = 1\n" + Path(CH4).read_text(), "colour"),
    ],
)
@pytest.mark.parametrize("action", [["check"], ["simulate", "--ideal"]])
def test_invalid_file_exit_2_names_file_and_field(capsys, tmp_path, text, field, action):
    path = tmp_path / "mission.toml"
    path.write_text(text)
    code, out, err = run(capsys, "mission", action[0], str(path), *action[1:])
    assert code == 2
    assert out == ""
    assert f"{path}: {field}" in err
    assert "Traceback" not in err


def test_missing_file(capsys, tmp_path):
    code, _, err = run(capsys, "mission", "check", str(tmp_path / "nope.toml"))
    assert code == 2 and "nope.toml: file: cannot read" in err


@pytest.mark.parametrize("name", NAMES)
def test_simulate_json_every_example(capsys, name):
    code, out, _ = run(capsys, "mission", "simulate", str(EXAMPLES / f"{name}.toml"), "--ideal", "--json")
    assert code == 0
    summary = json.loads(out)
    for key in ("reached", "time_to_consensus_s", "initial_average", "final", "max_pairwise_distance_m", "broadcasts"):
        assert key in summary
    assert summary["reached"] is True
    assert ("event_checks" in summary) == (name == "ch4-event-triggered")
    assert all(c["holds"] for c in summary["conditions"])


def test_simulate_human_output_and_csv(capsys, tmp_path):
    out_dir = tmp_path / "run"
    code, out, _ = run(capsys, "mission", "simulate", CH4, "--ideal", "--out", str(out_dir))
    assert code == 0
    assert "consensus: yes" in out and "physical rendezvous (spread below 0.05 m): yes" in out and "checks" in out
    assert "protocol agreement: yes, each exchange contracts" in out
    header = (out_dir / "positions.csv").read_text().splitlines()[0]
    assert header == "t_s,x_1_m,y_1_m,x_2_m,y_2_m,x_3_m,y_3_m,x_4_m,y_4_m"
    assert "broadcast" in (out_dir / "events.csv").read_text()
    assert json.loads((out_dir / "summary.json").read_text())["reached"] is True


def test_simulate_with_vehicles_reports_the_limits(capsys):
    """Also while a world of someone else's holds the default world port: the simulation
    has no sockets (it once refused, the port being "taken", exit 2)."""
    import socket

    from mission.wire import ports

    held = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        held.bind((ports.LOOPBACK, ports.WORLD_PORT))
    except OSError:
        pass  # held by another process already: the case itself
    try:
        code, out, _ = run(capsys, "mission", "simulate", str(EXAMPLES / "ch3-first-order.toml"), "--json")
    finally:
        held.close()
    assert code == 0
    summary = json.loads(out)
    assert summary["model"] == "vehicles" and summary["reached"] is True
    assert summary["max_wheel_speed_mps"] <= 0.5
    assert summary["min_robot_separation_m"] >= 0.339


def test_bad_flags_are_usage_errors(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["mission", "simulate", CH4, "--speed"])
    assert exit_info.value.code == 2
    assert "unrecognized arguments" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv",
    [[], ["mission"], ["mission", "check"], ["mission", "simulate"], ["mission", "report"], ["sweep"], ["flight-test"],
     ["up"]],
)
def test_help_for_every_command(capsys, argv):
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--help"])
    assert exit_info.value.code == 0
    assert "usage: concord" in capsys.readouterr().out


def test_bare_concord_greets_with_every_command_in_one_line_each(capsys):
    code, out, err = run(capsys)
    assert code == 0 and err == ""
    listed = [line.split()[0] for line in out.splitlines() if line.startswith("  ")]
    assert listed == ["up", "gcs", "replay", "export", "mission", "sweep", "flight-test", "fleet", "sitl", "world"]
    assert "concord up" in out


def test_version_is_the_installed_one(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"concord {version('concord-fleet')}"


def test_an_unknown_command_is_one_line(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["bogus"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and err.count("\n") == 1 and "invalid choice: 'bogus'" in err


def test_console_script_runs():
    exe = shutil.which("concord", path=str(Path(sys.executable).parent))
    assert exe, "the concord console script is installed beside the interpreter"
    done = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "mission" in done.stdout and "up" in done.stdout
    done = subprocess.run(
        [sys.executable, "-m", "concord", "mission", "check", CH4], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0 and done.stdout.count("✓") == 3


def test_report_writes_the_figures(capsys, tmp_path):
    code, out, _ = run(capsys, "mission", "report", CH4, "--ideal", "--out", str(tmp_path))
    assert code == 0
    names = {Path(line).name for line in out.split()}
    assert {"trajectories.png", "positions.png", "broadcasts.png", "summary.md"} <= names
    for name in names:
        assert (tmp_path / name).stat().st_size > 1000
    text = (tmp_path / "summary.md").read_text()
    assert "✓ Theorem 4.1 (4.11)" in text and '"reached": true' in text
    assert load_mission(CH4).description.splitlines()[0] in text  # the mission's own account of itself


def test_flight_test_json_and_plot(capsys, tmp_path):
    png = tmp_path / "flight.png"
    code, out, _ = run(capsys, "flight-test", "--controller", "lqr", "--json", "--plot", str(png))
    assert code == 0
    result = json.loads(out)
    assert {"mse_x", "mse_y", "mse_theta", "mse_phi"} <= set(result)
    assert 0.05 <= result["duty_min"] <= result["duty_max"] <= 0.10
    assert png.stat().st_size > 10000


def test_flight_test_table_beside_the_thesis(capsys):
    code, out, _ = run(capsys, "flight-test", "--table", "--seeds", "2", "--json")
    assert code == 0
    table = json.loads(out)
    rows = table["rows"]
    assert table["plant"] == "lab" and [r["case"] for r in rows] == ["a", "b", "c", "d"]
    assert rows[0]["thesis_mse_x"] == 0.1855 and rows[3]["thesis_mse_phi"] == 0.0040
    assert all(r["seeds"] == [0, 1] and len(r["runs"]["mse_x"]) == 2 and r["mse_x_sd"] >= 0 for r in rows)
    assert rows[2]["mse_y"] > 1.8 * rows[3]["mse_y"]  # case c: the payload throws the LQR off; d: the ISMC not
    assert [(c["claim"], c["measure"], c["axis"]) for c in table["claims"]] == [
        (claim, measure, axis) for claim, measure in (("b < a", "mse"), ("d < a", "mse"), ("d < c", "mse"),
                                                      ("b < a", "overshoot")) for axis in ("x", "y")]
    assert all(r["overshoot_x_m"] >= 0 and len(r["runs"]["overshoot_y_m"]) == 2 for r in rows)
    laws = table["laws"]  # the LQR case flies the ISMC's nominal F alone: one F printed for both
    assert len(laws["F_x"]) == len(laws["F_y"]) == 5 and laws["rate_hz"] == 200.0 and laws["rho"] > 0
    code, out, _ = run(capsys, "flight-test", "--table", "--seeds", "2")
    assert code == 0 and "2 seeded flights per case" in out and " ± " in out and "b < a on MSE_x" in out
    assert "b < a on the overshoot in x" in out and "overshoot past x_d, y_d (Fig. 6.3)" in out and "saturated" in out
    assert "LQR u = u_o = −F X_e (6.7)" in out and "F_x = [" in out
    code, out, _ = run(capsys, "flight-test", "--table", "--seeds", "2", "--payload-kg", "0.05", "--latency-ms", "60",
                       "--json")
    rows = json.loads(out)["rows"]
    assert code == 0 and [r["payload_kg"] for r in rows] == [0.0, 0.0, 0.05, 0.05]


def test_flight_test_plant_choice(capsys, tmp_path):
    """The lab plant by default (0.3 kg on the cage tips the LQR over, and the figure marks
    where); --plant ideal flies the clean one and says so."""
    png = tmp_path / "c.png"
    code, out, _ = run(capsys, "flight-test", "--controller", "lqr", "--payload-kg", "0.3", "--plot", str(png))
    assert code == 0 and "lab plant" in out and "at (0.2313, -0.2313, 0.0) m" in out and "lost control" in out
    assert png.stat().st_size > 10000
    code, out, _ = run(capsys, "flight-test", "--controller", "lqr", "--payload-kg", "0.17", "--plant", "ideal")
    assert code == 0 and "ideal plant" in out and "lost control" not in out


@pytest.mark.parametrize(
    "argv",
    [["--payload-offset", "1,2"], ["--payload-offset", "a,b,c"], ["--payload-kg", "-1"], ["--controller", "pid"],
     ["--plant", "real"], ["--latency-ms", "-5"], ["--latency-ms", "soon"]],
)
def test_flight_test_bad_flags(capsys, argv):
    with pytest.raises(SystemExit) as exit_info:
        main(["flight-test", *argv])
    assert exit_info.value.code == 2
    assert "error" in capsys.readouterr().err


def test_simulate_with_vehicles_writes_their_series(capsys, tmp_path):
    code, out, _ = run(capsys, "mission", "simulate", str(EXAMPLES / "ch3-first-order.toml"), "--out", str(tmp_path))
    assert code == 0 and "robots' edges touching" in out
    header = (tmp_path / "vehicles.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["t_s", "v_l_1_mps", "v_r_1_mps", "heading_1_rad"]


def test_event_triggered_summary_states_the_broadcast_ratio(capsys, tmp_path):
    """Ch. 4: broadcasts against what sampling at every check would send (item 5 of the thesis issue)."""
    code, out, _ = run(capsys, "mission", "simulate", CH4, "--ideal", "--json")
    summary = json.loads(out)
    made, periodic = sum(summary["broadcasts"].values()), sum(summary["periodic_broadcasts"].values())
    assert code == 0 and summary["broadcast_ratio"] == pytest.approx(made / periodic) == pytest.approx(1.0)
    loose = tmp_path / "loose.toml"
    loose.write_text(Path(CH4).read_text().replace("sigma = 2.4", "sigma = 8.0"))
    code, out, _ = run(capsys, "mission", "simulate", str(loose), "--ideal")
    assert "ratio 0.69, the trigger saved 31 %" in out
