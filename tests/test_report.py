"""The report's figures: what each draws, and that the summary reads the same series."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from concord import report
from mission.files.missionfile import load_mission
from mission.maths.criteria import VehicleRun
from mission.vocabulary import Kind

EXAMPLES = "mission/examples"


def _run(mission, n_steps: int = 50) -> VehicleRun:
    """A synthetic run of ``mission``'s agents: robots turning, quadrotors near hover."""
    t = np.linspace(0.0, 5.0, n_steps)
    n = len(mission.agents)
    quad = np.array([a.kind == Kind.QUAD for a in mission.agents])
    positions = np.cumsum(np.full((n_steps, n, 2), 0.01), axis=0)
    duties = np.full((n_steps, n, 4), np.nan)
    duties[:, quad] = 7.8
    duties[10, quad, 0] = 10.0  # one sample at full throttle
    wheels = np.full((n_steps, n, 2), np.nan)
    wheels[:, ~quad] = 0.1
    attitudes = np.full((n_steps, n, 3), np.nan)
    attitudes[:, quad] = 0.01
    refs = np.full((n_steps, n, 2), np.nan)
    refs[:, quad] = 0.0
    run = VehicleRun(mission, t, positions, velocities=np.gradient(positions, t, axis=0),
                     headings=np.zeros((n_steps, n)), attitudes=attitudes, wheel_speeds=wheels, duties=duties)
    run.attitude_refs = refs  # what the batched simulator records too
    return run


def test_figures_for_a_mixed_fleet(tmp_path):
    mission = load_mission(f"{EXAMPLES}/ch6-ismc.toml")
    run = _run(mission)
    for figure in (report.velocities, report.wheels, report.attitude, report.pwm, report.trajectories):
        path = figure(run, tmp_path / f"{figure.__name__}.png")
        assert path is not None and path.stat().st_size > 5000


def test_figures_a_fleet_does_not_have_are_not_drawn(tmp_path):
    robots = load_mission(f"{EXAMPLES}/ch3-first-order.toml")
    run = _run(robots)
    assert report.pwm(run, tmp_path / "pwm.png") is None  # no quadrotor
    assert report.wheels(run, tmp_path / "wheels.png") is not None
    ideal = dataclasses.replace(run, velocities=None)  # an ideal first-order run: no velocity state to draw
    assert report.velocities(ideal, tmp_path / "v.png") is None


def test_ideal_second_order_velocities_come_from_the_positions(tmp_path):
    from mission.maths.ideal import simulate_ideal

    run = simulate_ideal(load_mission(f"{EXAMPLES}/ch3-second-order.toml"))
    assert report.velocities(run, tmp_path / "v.png") is not None


def test_savings_in_time_splits_the_checks_where_the_vehicles_met():
    from mission.protocols.event_triggered.savings import savings_in_time

    checks = [{"t_s": t, "kind": "check", "agent": 1, "x": fx, "y": False}
              for t, fx in ((4.0, True), (8.0, True), (12.0, False), (16.0, True), (20.0, False))]
    events = [{"t_s": 0.0, "kind": "broadcast", "agent": 1, "x": True, "y": True}, *checks]
    assert savings_in_time(events, 14.0) == {"first_saving_s": 12.0, "checks_before": 3, "broadcasts_before": 2,
                                             "checks_after": 2, "broadcasts_after": 1}
    assert savings_in_time(events, None)["checks_after"] == 0
    assert savings_in_time(checks[:2], None)["first_saving_s"] is None


def test_savings_onset_on_ideal_agents_of_chapter_4():
    """At (4.11)'s largest σ (2.48 for h = 4 s) every check broadcasts; at twice it the
    trigger saves a quarter (the issue's measure: savings only from σ ≈ 5)."""
    from mission.protocols.event_triggered.savings import savings_onset

    onset = savings_onset(load_mission(f"{EXAMPLES}/ch4-event-triggered.toml"), factors=(1.0, 2.0))
    assert onset["bound_sigma"] == pytest.approx(2.477, abs=1e-3)
    assert [row["ratio"] for row in onset["table"]][0] == 1.0
    assert onset["onset_sigma"] == pytest.approx(2 * onset["bound_sigma"]) and onset["onset_ratio"] < 0.8


def test_an_event_triggered_report_says_where_savings_begin(tmp_path):
    from mission.maths.ideal import simulate_ideal
    from mission.protocols.event_triggered.savings import savings_lines

    run = simulate_ideal(load_mission(f"{EXAMPLES}/ch4-event-triggered.toml"))
    lines = savings_lines(run, run.summary())
    assert lines[0].startswith("broadcast ratio to periodic sampling: 1.00 (")
    assert lines[1] == "the trigger never let a check pass without a broadcast"
    assert lines[2].startswith("before the vehicles met at t = 264.8 s, ")
    assert "savings begin at σ ≈ 4.95 (ratio 0.74), 2× the largest σ (4.11) admits, 2.48" in lines[3]


@pytest.mark.timeout(120)
def test_figs_6_9_and_6_10_numbers_in_docs_thesis_md_are_the_flown_run_s(tmp_path):
    """docs/thesis.md's account of Figs. 6.9–6.10 is ch6-ismc-payload's run: motors 1 and 4,
    beside the payload, work hardest (as in the lab), none saturates, and the figures are drawn."""
    import csv
    from pathlib import Path

    from concord.cli import main

    root = Path(__file__).resolve().parents[1]
    mission = root / "mission" / "examples" / "ch6-ismc-payload.toml"
    assert main(["mission", "simulate", str(mission), "--out", str(tmp_path / "series")]) == 0
    with open(tmp_path / "series" / "vehicles.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    duty = np.array([[float(r[f"duty{m}_4_pct"]) for m in (1, 2, 3, 4)] for r in rows])
    mean, top = duty.mean(axis=0), duty.max()
    assert min(mean[0], mean[3]) > max(mean[1], mean[2]) + 1.0 and top < 10.0
    def words(text: str) -> str:
        return " ".join(text.split())

    doc = words((root / "docs" / "thesis.md").read_text())
    assert (f"motors 1 and 4 at {mean[0]:.2f} % and {mean[3]:.2f} %, motors 2 and 3 at {mean[1]:.2f} % and "
            f"{mean[2]:.2f} %; the highest duty {top:.2f} %") in doc
    assert (f"at {mean[0]:.1f} % duty against {mean[1]:.1f} % for motors 2 and 3, at most {top:.1f} %"
            in words(load_mission(mission).description))
    assert main(["mission", "report", str(mission), "--out", str(tmp_path / "report")]) == 0
    for name in ("attitude.png", "pwm.png"):
        assert (tmp_path / "report" / name).stat().st_size > 10000


@pytest.mark.parametrize("name, samples", [("ch3-first-order", True), ("ch3-second-order", True),
                                           ("ch4-event-triggered", False), ("ch5-lqr", True),
                                           ("ch5-lqr-large", True), ("ch6-ismc", False)])
def test_docs_thesis_md_gives_each_example_s_recorded_numbers(name, samples):
    """docs/thesis.md's table of the consensus experiments is the examples' summaries as
    recorded (tests/data/before-protocols; test_protocols holds every run to them)."""
    from pathlib import Path

    from tests.recorded import recorded

    doc = (Path(__file__).resolve().parents[1] / "docs" / "thesis.md").read_text()
    (row,) = [line for line in doc.splitlines() if line.startswith(f"| `{name}`:")]
    summary = recorded(name, "vehicles")
    assert summary["reached"] and f"from t = {summary['time_to_consensus_s']:.1f} s" in row
    assert f"{summary['protocol_contraction']:.3f}" in row
    if samples:
        assert f"({summary['samples']} samples)" in row
    if "broadcast_ratio" in summary:
        assert f"(ratio {summary['broadcast_ratio']:.3f})" in row


def test_docs_thesis_md_figure_rows_are_the_examples_recorded_numbers():
    """The figure-by-figure table of docs/thesis.md quotes the examples' recorded summaries
    (flown, and ``--ideal`` for Section 5.6's simulations): each row's numbers, as written."""
    from pathlib import Path

    from tests.recorded import recorded

    doc = (Path(__file__).resolve().parents[1] / "docs" / "thesis.md").read_text()
    figures = doc[doc.index("## Every figure and claim of Chapters 3–6"):]

    def row(start: str) -> str:
        (line,) = [line for line in figures.splitlines() if line.startswith(f"| {start} |")]
        return line

    def flown(name: str) -> dict:
        return recorded(name, "vehicles")

    for name, figure in (("ch3-first-order", "Figs. 3.4, 3.5 (Alg. 3.1)"), ("ch4-event-triggered", "Figs. 4.6, 4.7")):
        assert f"from t = {flown(name)['time_to_consensus_s']:.1f} s" in row(figure)
        assert f"closest centres {flown(name)['min_robot_separation_m']:.3f} m" in row(figure)
    assert f"at most {flown('ch3-first-order')['max_wheel_speed_mps']:.3f} m/s" in row("Fig. 3.6")
    assert f"at most {flown('ch4-event-triggered')['max_wheel_speed_mps']:.3f} m/s" in row("Fig. 4.5")
    second, first = (flown(n)["time_to_consensus_s"] for n in ("ch3-second-order", "ch3-first-order"))
    assert f"from t = {second:.1f} s, against {first:.1f} s" in row("Figs. 3.7, 3.8 (Alg. 3.2)") and second > first
    ideal, large = recorded("ch5-lqr", "ideal"), recorded("ch5-lqr-large", "ideal")
    assert (f"within {1e3 * ideal['max_pairwise_distance_m']:.2f} mm by t = {ideal['time_to_consensus_s']:.1f} s"
            in row("Figs. 5.4, 5.5 (simulation)"))
    assert (f"within {1e3 * large['max_pairwise_distance_m']:.1f} mm by t = {large['time_to_consensus_s']:.1f} s"
            in row("Figs. 5.6, 5.7 (larger workspace, dwell 10 s)"))
    assert f"at their {flown('ch5-lqr-large')['max_wheel_speed_mps']:.3f} m/s limit" in row(
        "Figs. 5.6, 5.7 (larger workspace, dwell 10 s)")
    lqr = flown("ch5-lqr")
    assert f"from t = {lqr['time_to_consensus_s']:.1f} s; at most {lqr['max_wheel_speed_mps']:.3f} m/s" in row(
        "Figs. 5.9, 5.10")
    assert (f"{lqr['max_pairwise_distance_m']:.3f} m apart at most, against "
            f"{1e3 * ideal['max_pairwise_distance_m']:.2f} mm") in row("Remark 5.2")
    assert f"at most {lqr['max_tilt_deg']:.2f}°" in row("Fig. 5.11") and lqr["max_tilt_deg"] < 6.0
    low, high = lqr["pwm_duty_range"]
    assert f"{low:.2f}–{high:.2f} %" in row("Fig. 5.12") and 5.0 <= low < high <= 10.0
    assert f"from t = {flown('ch6-ismc-payload')['time_to_consensus_s']:.1f} s" in row("Figs. 6.7, 6.8")


@pytest.mark.parametrize("name, start, quoted", [
    ("ch4-event-triggered", "Section 4.5, (4.11)", "2·4 + 1.5·2.4 = 11.6 < 1/0.08536 = 11.72"),
    ("ch5-lqr", "Remark 5.1, (5.32)", "dwell 5 s ≥ T_0 = 3.56 s"),
])
def test_docs_thesis_md_quotes_the_conditions_mission_check_prints(capsys, name, start, quoted):
    """The figure table's rows on (4.11) and (5.32) quote ``concord mission check``'s lines."""
    from pathlib import Path

    from concord.cli import main

    root = Path(__file__).resolve().parents[1]
    assert main(["mission", "check", str(root / "mission" / "examples" / f"{name}.toml")]) == 0
    assert quoted in capsys.readouterr().out
    lines = (root / "docs" / "thesis.md").read_text().splitlines()
    (row,) = [line for line in lines if line.startswith(f"| {start} |")]
    assert quoted in row
