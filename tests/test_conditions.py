"""The conditions checkers: each holds on the thesis's scenarios and fails when it should."""

from pathlib import Path

import numpy as np
import pytest

from mission.files.missionfile import load_mission, parse_mission
from mission.maths.conditions import check_mission

EXAMPLES = Path(__file__).resolve().parents[1] / "mission" / "examples"


def example(name: str, *replacements: tuple[str, str]) -> str:
    text = (EXAMPLES / f"{name}.toml").read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    return text


def verdicts(text: str) -> dict[str, bool]:
    return {f"{c.source}: {c.statement}": c.holds for c in check_mission(parse_mission(text))}


def failing(text: str) -> list[str]:
    return [c.source for c in check_mission(parse_mission(text)) if not c.holds]


@pytest.mark.parametrize("name", [p.stem for p in sorted(EXAMPLES.glob("*.toml"))])
def test_examples_satisfy_every_condition(name):
    conditions = check_mission(parse_mission(example(name)))
    assert conditions and all(c.holds for c in conditions), [c.line() for c in conditions]
    for c in conditions:
        assert c.line().startswith("✓ ")
        assert c.as_dict()["holds"] is True


def test_ch4_numbers():
    conditions = check_mission(parse_mission(example("ch4-event-triggered")))
    bound = next(c for c in conditions if "(4.11)" in c.source)
    assert bound.numbers["left"] == pytest.approx(11.6)
    assert bound.numbers["right"] == pytest.approx(11.7157, abs=1e-4)
    assert bound.numbers["lambda_max"] == pytest.approx(0.0854, abs=5e-5)
    assert "11.6 < 1/0.08536 = 11.72" in bound.line()
    delay = next(c for c in conditions if "delays" in c.statement)
    assert delay.numbers["latest_start_s"] == 3.0


LEMMA_3_5, LEMMA_3_5_RHO = "Lemma 3.5 (3.16)–(3.17)", "Lemma 3.5 with the robots' ρ_i (3.16)–(3.17)"
NO_TREE = ("edges = [[1, 2], [2, 3], [3, 4]]", "edges = [[1, 2], [3, 4]]")


@pytest.mark.parametrize(
    ("name", "replacements", "fails"),
    [
        # a graph without a spanning tree, for each synchronous protocol
        ("ch3-first-order", [NO_TREE], ["Theorem 3.1"]),
        ("ch3-second-order", [NO_TREE], ["Theorem 3.2"]),
        ("ch5-lqr", [NO_TREE], ["Theorem 5.1"]),
        ("ch6-ismc", [NO_TREE], ["Theorem 6.1"]),
        # Theorem 3.2: switched graphs must be held for the next two samples
        ("ch3-second-order", [("switch_every = 3", "switch_every = 2")], ["Theorem 3.2"]),
        # Lemma 3.1: β above its bound
        ("ch3-first-order", [('beta = "auto"', "beta = 0.3")], ["Lemma 3.1"]),
        # Lemma 3.5: α too small (γ < 1), α too large, β too large: for ρ_i = 1 and for the robots
        ("ch3-second-order", [('alpha = "auto"', "alpha = 0.2")], [LEMMA_3_5, LEMMA_3_5_RHO]),
        ("ch3-second-order", [('alpha = "auto"', "alpha = 5.0")], [LEMMA_3_5, LEMMA_3_5_RHO]),
        ("ch3-second-order", [('beta = "auto"', "beta = 0.5")], [LEMMA_3_5, LEMMA_3_5_RHO]),
        # ... and for the robots only: turning at 0.3 m/s (0.89 s) leaves ρ_i ≥ 0.70 < 1 / γ = 0.73,
        # and h = 0.5 s with Γ = {3, 4} leaves ρ_i ≥ 0.64
        ("ch3-second-order", [("rotate_speed_mps = 0.5", "rotate_speed_mps = 0.3")], [LEMMA_3_5_RHO]),
        ("ch3-second-order", [("h_s = 1.0", "h_s = 0.5")], [LEMMA_3_5_RHO]),
        # Theorem 4.1: directed, disconnected; (4.11); delays
        ("ch4-event-triggered", [("undirected = true", "undirected = false")], ["Theorem 4.1", "Theorem 4.1 (4.11)"]),
        (
            "ch4-event-triggered",
            [("edges = [[1, 3, 0.025], [1, 4, 0.025], [2, 3, 0.025]]", "edges = [[1, 3, 0.025], [2, 4, 0.025]]")],
            ["Theorem 4.1"],
        ),
        ("ch4-event-triggered", [("sigma = 2.4", "sigma = 2.5")], ["Theorem 4.1 (4.11)"]),
        ("ch4-event-triggered", [("max_delay_s = 0.6", "max_delay_s = 1.0")], ["Theorem 4.1"]),
        # Theorem 5.1: dwell shorter than T_0
        ("ch5-lqr", [("period_s = 5.0", "period_s = 2.0")], ["Theorem 5.1 (5.32)"]),
        # Section 6.3.2: robots too slow to reach their targets within the dwell
        ("ch6-ismc", [("rotate_speed_mps = 0.4", "rotate_speed_mps = 0.1")], ["Section 6.3.2"]),
        # Section 3.3.1/3.3.2: a 90° turn at v̄ = 0.2 m/s (1.34 s) outlasts the 1 s period
        ("ch3-first-order", [("rotate_speed_mps = 0.4", "rotate_speed_mps = 0.2")], ["Section 3.3.1"]),
        # (3.35 s at 0.08 m/s outlasts 3 s)
        ("ch3-second-order", [("rotate_speed_mps = 0.5", "rotate_speed_mps = 0.08")], [LEMMA_3_5_RHO, "Section 3.3.2"]),
    ],
)
def test_condition_fails(name, replacements, fails):
    assert failing(example(name, *replacements)) == fails


def test_ch4_with_the_delay_just_inside_the_bound():
    text = example("ch4-event-triggered", ("max_delay_s = 0.6", "max_delay_s = 0.99"))
    assert failing(text) == []


def test_switching_event_graph_is_outside_theorem_4_1():
    text = example(
        "ch4-event-triggered",
        ('schedule = "fixed"', 'schedule = "cycle"'),
    ) + '\n[[topology.graphs]]\nundirected = true\nedges = [[1, 2, 0.025], [2, 3, 0.025], [3, 4, 0.025]]\n'
    conditions = check_mission(parse_mission(text))
    first = conditions[0]
    assert not first.holds and "fixed graph" in first.detail


def test_fixed_graph_never_switches():
    text = example(
        "ch3-second-order",
        ('schedule = "cycle"', 'schedule = "fixed"'),
        ("switch_every = 3", "switch_every = 1"),
    )
    text = text[: text.index("[[topology.graphs]]          # rooted at 4")]
    held = next(c for c in check_mission(parse_mission(text)) if "held" in c.statement)
    assert held.holds and "never switches" in held.detail


def test_turning_time_against_hand_worked_numbers():
    """ΔT = π d / (4 v̄) with d = 0.34 m: 1.3352 s at 0.2 m/s, 0.6676 s at 0.4 m/s."""
    def turn(speed: float, multiples: str = "[2, 3, 4]") -> object:
        text = example("ch3-first-order", ("rotate_speed_mps = 0.4", f"rotate_speed_mps = {speed}"),
                       ("multiples = [2, 3, 4]", f"multiples = {multiples}"))
        return next(c for c in check_mission(parse_mission(text)) if c.source == "Section 3.3.1")

    slow = turn(0.2)
    assert not slow.holds and slow.numbers["turn_s"] == pytest.approx(1.33518, abs=1e-5)
    assert slow.numbers["shortest_period_s"] == 1.0 and "1.34 s > shortest period m_k h = 1 s" in slow.detail
    assert turn(0.4).holds and turn(0.4).numbers["turn_s"] == pytest.approx(0.66759, abs=1e-5)
    assert turn(0.2, "[3, 4]").holds  # 1.34 s ≤ 1.5 s


def test_an_auto_rotate_speed_is_the_least_that_turns_in_time_and_the_check_names_its_limit():
    """rotate_speed_mps left out or "auto" (issue 34): v̄ = max(0.2, π d / (4 min(Γ) h)) up to the
    Qbot's 0.5 m/s, so the mission passes ΔT ≤ m_k h whenever a Qbot can; an explicit value overrides."""
    def turn(speed: str | None, multiples: str) -> object:
        line = "" if speed is None else f"rotate_speed_mps = {speed}"
        text = example("ch3-first-order", ("rotate_speed_mps = 0.4", line),
                       ("multiples = [2, 3, 4]", f"multiples = {multiples}"))
        mission = parse_mission(text)
        return mission, next(c for c in check_mission(mission) if c.source == "Section 3.3.1")

    mission, fits = turn(None, "[2, 3, 4]")  # h = 0.5 s: the shortest period is 1 s
    assert mission.protocol.rotate_speed_mps is None
    assert mission.protocol.rotate_speed() == pytest.approx(np.pi * 0.34 / 4.0)  # 0.267 m/s: a turn in 1 s
    assert fits.holds and "(auto: the least from 0.2 m/s up that fits, at most the Qbot's 0.5 m/s)" in fits.detail
    assert turn('"auto"', "[2, 3, 4]")[0].protocol == mission.protocol
    roomy, slow_enough = turn(None, "[4, 5]")  # 2 s: the Qbot's usual 0.2 m/s turns in 1.34 s
    assert roomy.protocol.rotate_speed() == 0.2 and slow_enough.holds
    too_short, fails = turn(None, "[1, 2]")  # 0.5 s: even 0.5 m/s takes 0.53 s
    assert too_short.protocol.rotate_speed() == 0.5
    assert not fails.holds and "(auto: the Qbot's limit 0.5 m/s, and still too slow)" in fails.detail
    explicit, refused = turn("0.2", "[2, 3, 4]")
    assert explicit.protocol.rotate_speed() == 0.2 and not refused.holds and "auto" not in refused.detail


def test_turning_time_needs_robots():
    text = example("ch3-first-order").replace('kind = "rover"', 'kind = "quad"')
    condition = next(c for c in check_mission(parse_mission(text)) if c.source == "Section 3.3.1")
    assert condition.holds and condition.detail == "no robots"


# --- no finite mission makes a checker raise ------------------------------------------

import tomllib  # noqa: E402

from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from mission.files.missionfile import MissionError, mission_from_data  # noqa: E402

#: the numbers each protocol's conditions read, by dotted path into the mission file
NUMBERS = {
    "ch3-first-order": ["sampling.h_s", "sampling.beta", "sampling.rotate_speed_mps"],
    "ch3-second-order": ["sampling.h_s", "sampling.beta", "sampling.alpha", "sampling.rotate_speed_mps"],
    "ch4-event-triggered": ["event.h_s", "event.sigma", "event.max_delay_s"],
    "ch5-lqr": ["dwell.period_s", "dwell.rotate_speed_mps"],
    "ch6-ismc": ["dwell.period_s", "dwell.rotate_speed_mps"],
}
finite = (
    st.floats(min_value=1e-6, max_value=1e3)  # mostly what validates
    | st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
    | st.sampled_from([0.0, 1e-9, 0.25, 0.5, 1.0, 4 / 3, 2.0, 4.0])  # α m h = 2 at α = 2, 4/3, 1 with h = 0.5
)

speeds = st.floats(min_value=1e-3, max_value=0.5) | finite  # v̄ ≤ 0.5 m/s validates
places = st.floats(min_value=-20.0, max_value=20.0) | finite


def _set(data: dict, path: str, value) -> None:
    *parents, last = path.split(".")
    for key in parents:
        data = data[key]
    data[last] = value


@pytest.mark.parametrize("name", sorted(NUMBERS))
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_no_finite_mission_makes_a_checker_raise(name, data):
    """Every checker answers ✓ or ✗ with its numbers for every mission that validates."""
    mission_data = tomllib.loads(example(name))
    for path in NUMBERS[name]:
        if data.draw(st.booleans()):
            _set(mission_data, path, data.draw(speeds if path.endswith("rotate_speed_mps") else finite))
    if data.draw(st.booleans()):
        _set(mission_data, "sampling.multiples" if name.startswith("ch3") else "tolerance_m",
             data.draw(st.lists(st.integers(1, 6), min_size=1, max_size=4)) if name.startswith("ch3")
             else data.draw(finite))
    for agent in mission_data["agents"]:
        if data.draw(st.booleans()):
            agent["x"], agent["y"] = data.draw(places), data.draw(places)
    sampling = mission_data.get("sampling", {})
    if "alpha" in sampling and data.draw(st.booleans()):  # Lemma 3.4's excluded α m_k h = 2
        m, h = data.draw(st.sampled_from(sampling["multiples"])), sampling["h_s"]
        if isinstance(m, int) and isinstance(h, float) and m * h > 0:
            sampling["alpha"] = 2.0 / (m * h)
    try:
        mission = mission_from_data(mission_data)
    except MissionError:
        event("refused")
        return  # refused with a message: the parser's fuzz tests cover that
    event(f"checked {name}")
    for condition in check_mission(mission):
        assert condition.line()[0] in "✓✗" and condition.detail


def test_alpha_m_h_two_is_a_cross_with_its_numbers():
    """α = 0.5 with h = 1 makes α m h = 2 at m = 4: ✗ naming Lemma 3.4, not a traceback."""
    text = example("ch3-second-order", ('alpha = "auto"', "alpha = 0.5"))
    gains = next(c for c in check_mission(parse_mission(text)) if c.source.startswith("Lemma 3.5"))
    assert not gains.holds and "α m_k−1 h = 0.5 · 4 · 1 = 2, which Lemma 3.4 excludes" in gains.detail


@pytest.mark.parametrize("alpha, beta", [("auto", "auto"), (0.2, "auto"), ("auto", 0.5), (0.5, 0.01), (0.3, 0.02)])
def test_the_robots_lemma_3_5_without_a_turn_is_lemma_3_5(alpha, beta):
    """With ΔT = 0 (ρ_i = 1) the closed form gives the verdict of (3.12) computed with matrices."""
    from mission.protocols.sampled.conditions import second_order_gains, second_order_gains_turning
    from mission.protocols.sampled.gains import GainPolicy

    mission = load_mission(EXAMPLES / "ch3-second-order.toml")
    s = mission.protocol
    policy = GainPolicy(s.h_s, s.multiples, None if beta == "auto" else beta, None if alpha == "auto" else alpha)
    schedule = mission.schedule()
    assert second_order_gains_turning(policy, schedule, 0.0, 0.5).holds == second_order_gains(policy, schedule).holds


def test_the_robots_lemma_3_5_shows_rho_and_gamma():
    """ch3-second-order: a 0.534 s turn in the 3 s shortest period leaves ρ_i ≥ 0.822, and
    γ ρ_i ≥ 1.375 × 0.822 = 1.13 > 1."""
    rho = next(c for c in check_mission(load_mission(EXAMPLES / "ch3-second-order.toml"))
               if c.source == LEMMA_3_5_RHO)
    assert rho.holds and "takes 0.534 s, so ρ_i ≥ 0.822 at m_k h = 3 s" in rho.detail
    assert rho.numbers["min_rho"] == pytest.approx(0.822, abs=1e-3)
    assert rho.numbers["min_gamma"] == pytest.approx(1.375 * rho.numbers["min_rho"])
    assert "goes down to 1.13 (needs > 1)" in rho.detail


def test_the_dwell_bound_shows_each_kind_on_its_own_closed_loop():
    """(5.32) at k = 0 for ch5-lqr: T_0 = max_i T_(i)0 + the 90° turn, with the robots' and the
    quadrotor's T_(i)0 shown, the quadrotor's on the cascade it flies (slowest pole
    −1.72 rad/s). At rest ‖X_i − X̄_i‖ = ‖x̄_i − x̃_i‖, so (5.31) is −ln(1 / (d_i H_i)) / μ_i:
    it does not depend on how far the agent is from its target."""
    from mission.maths.linear_agents import axis_models
    from mission.protocols.heterogeneous.dwell import agent_dwell_bounds

    mission = load_mission(EXAMPLES / "ch5-lqr.toml")
    c = next(c for c in check_mission(mission) if c.source == "Theorem 5.1 (5.32)")
    graph = mission.schedule().graphs[c.numbers["graph"]]
    positions = np.array([[a.x, a.y] for a in mission.agents])
    models = [axis_models(a.kind) for a in mission.agents]
    bounds = agent_dwell_bounds(graph, models, positions, None)
    assert c.numbers["bound_s"] == pytest.approx(bounds.max() + c.numbers["rotation_s"])
    quad = [n for n, a in enumerate(mission.agents) if a.kind == "quad"]
    assert c.numbers["agent_bounds_s"]["quad"] == pytest.approx(bounds[quad].max())
    assert "quadrotors' ≤ 2.02 s on the cascade they fly, linearised (slowest pole −1.72 rad/s)" in c.detail
    far = agent_dwell_bounds(graph, models, positions * 3.0, None)
    np.testing.assert_allclose(far, bounds)
