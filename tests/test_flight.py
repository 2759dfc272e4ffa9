"""Flight controllers on the nonlinear plant: gains, hover, waypoints, landing, ISMC vs LQR."""

import math

import control
import numpy as np
import pytest

from mission.maths.linear_agents import (
    G_MPS2,
    INNER_Q,
    INNER_R,
    OUTER_Q,
    OUTER_R,
    QballX4,
    ismc_nominal_gain,
    quad_axis,
)
from mission.vocabulary import Controller, Kind
from mission.wire.actuators import PWM_PERIOD_US
from sitl.battery import QBALL_X4_PACK, QUAD_HOVER_A, Battery, quad_current_a, thrust_sag
from sitl.flight import ATTITUDE, FLY, IDLE, LAND, FlightController, FlightState, Setpoint
from sitl.flight_gains import ALTITUDE_POLE_RPS, MAX_TILT_RAD, YAW_POLE_RPS, Limits, axis_gains, pid_gains
from sitl.quadrotor import DUTY_MAX, DUTY_MIN, Payload, Quadrotors, hover_duty
from sitl.quadrotor_sensors import LAB_NOISE, Measurement, SensorNoise, Sensors
from sitl.vehicle_quad import SAG_EVERY_TICKS, QuadVehicle
from sitl.waypoint_trial import (
    IDEAL,
    LAB,
    MOVE_AT_S,
    PAYLOAD_OFFSET_M,
    START_ENU_M,
    TARGET_ENU_M,
    THESIS_TABLE_6_1,
    PlantProfile,
    run_flight_test,
    simulate,
    table,
)
from tests.sitl_process import sitl_vehicle  # noqa: F401  (the fixture)

P = QballX4()


def fly(law: str, setpoint, end_s: float, n: int = 1, seed: int = 1, **plant):
    quad = Quadrotors(n, **plant)
    log = simulate(quad, Sensors(n, LAB_NOISE, seed=seed), FlightController(n, law), setpoint, end_s)
    return quad, log


@pytest.fixture(scope="module")
def rows():
    """Table 6.1 on the ideal plant: the controllers' own differences."""
    return {row["case"]: row for row in table([0], plant=IDEAL)}


@pytest.fixture(scope="module")
def lab_rows():
    return {row["case"]: row for row in table([0])}


@pytest.mark.parametrize("axis, inertia, sign", [("x", P.iyy_kgm2, 1.0), ("y", P.ixx_kgm2, -1.0)])
def test_lqr_gains_are_control_lqr_of_the_thesis_loops(axis, inertia, sign):
    """Outer (A_x, B_x = [0, ±g]) and inner (A_θ, B_θ) of (5.14); all closed loops stable."""
    w = P.actuator_bandwidth_rps
    a_outer, b_outer = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [sign * G_MPS2]])
    a_inner = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 2 * P.thrust_gain_n * P.arm_m / inertia], [0.0, 0.0, -w]])
    b_inner = np.array([[0.0], [0.0], [w]])
    gains = axis_gains(axis)
    np.testing.assert_allclose(gains.outer, control.lqr(a_outer, b_outer, OUTER_Q, OUTER_R)[0].ravel())
    np.testing.assert_allclose(gains.inner, control.lqr(a_inner, b_inner, INNER_Q, INNER_R)[0].ravel())
    assert np.linalg.eigvals(a_outer - b_outer @ gains.outer[None]).real.max() < -1.0
    assert np.linalg.eigvals(a_inner - b_inner @ gains.inner[None]).real.max() < -5.0
    assert np.linalg.eigvals(gains.closed_loop()).real.max() < 0.0
    step = np.abs(np.subtract(TARGET_ENU_M, START_ENU_M)).max()
    assert abs(gains.outer[0]) * step < MAX_TILT_RAD  # the move asks for a tilt inside the limit


def test_pid_poles_where_placed():
    g = pid_gains()
    bz = 4 * P.thrust_gain_n / P.mass_kg
    np.testing.assert_allclose(np.roots([1, bz * g.kd_z, bz * g.kp_z, bz * g.ki_z]), -ALTITUDE_POLE_RPS, atol=1e-3)
    by = 2 * P.yaw_gain_nm / P.izz_kgm2
    np.testing.assert_allclose(np.roots([1, by * g.kd_yaw, by * g.kp_yaw]), -YAW_POLE_RPS, atol=1e-6)


def test_unknown_law_is_refused():
    with pytest.raises(ValueError):
        FlightController(1, "pid")


@pytest.mark.parametrize("law", ["lqr", "ismc"])
def test_takeoff_and_hover_within_a_centimetre(law):
    sp = Setpoint(np.array([0.5, -0.5, 0.3]), 0.0, FLY)
    quad, log = fly(law, lambda t: sp, 8.0, pos_enu_m=(0.5, -0.5, 0.0))
    late = log["t"] >= 4.0
    err = log["pos"][late, 0] - sp.pos_enu_m
    assert np.abs(err[:, 2]).max() < 0.01
    assert np.linalg.norm(err[:, :2], axis=1).max() < 0.01
    duty = log["duty"][late]
    assert duty.min() > DUTY_MIN and duty.max() < DUTY_MAX


@pytest.mark.parametrize("law", ["lqr", "ismc"])
def test_waypoint_step_reaches_the_target_without_crazy_tilts(law):
    result = run_flight_test(law)
    assert result["hover_error_m"] < 0.01
    np.testing.assert_allclose(result["final_pos_enu_m"], TARGET_ENU_M, atol=0.01)
    assert result["max_tilt_rad"] < MAX_TILT_RAD + 0.03
    assert DUTY_MIN <= result["duty_min"] and result["duty_max"] <= DUTY_MAX


def test_waypoint_with_yaw_then_land_and_idle():
    def plan(t):
        if t < 5.0:
            return Setpoint(np.array([0.0, 0.0, 0.5]), 0.0, FLY)
        mode = FLY if t < 11.0 else LAND
        return Setpoint(np.array([0.8, -0.4, 0.5]), 1.2, mode)

    quad, log = fly("lqr", plan, 16.0)
    k = np.searchsorted(log["t"], 10.9)
    np.testing.assert_allclose(log["pos"][k, 0], [0.8, -0.4, 0.5], atol=0.01)
    assert log["euler"][k, 0, 2] == pytest.approx(1.2, abs=0.01)
    assert quad.landed[0]
    np.testing.assert_allclose(quad.x[0, :2], [0.8, -0.4], atol=0.01)
    np.testing.assert_array_equal(log["duty"][-100:], DUTY_MIN)


def test_one_vehicle_and_a_fleet_fly_the_same():
    def run(n):
        sp = Setpoint(np.tile([0.5, 0.4, 0.3], (n, 1)), 0.3, FLY)
        return fly("ismc", lambda t: sp, 3.0, n=n, seed=4, payload=Payload(0.17, PAYLOAD_OFFSET_M))[1]

    one, three = run(1), run(3)
    np.testing.assert_allclose(three["duty"][:, 0], one["duty"][:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(three["sigma"][:, 0], one["sigma"][:, 0], rtol=0, atol=1e-12)


def test_ismc_rejects_a_matched_disturbance_and_lqr_does_not():
    """An offset on the actuator inputs of both pairs (u_θ, u_φ += 0.004, 0.8 % of the
    range): it enters through B, ISMC keeps σ in its boundary layer and holds the point,
    under LQR σ integrates the offset and the vehicle hovers off the point."""
    d = 0.004
    sp = Setpoint(np.array([0.0, 0.0, 0.3]), 0.0, FLY)
    results = {}
    for law in ("lqr", "ismc"):
        _, log = fly(law, lambda t: sp, 8.0, input_bias=(-d, d, d, -d))
        late = log["t"] >= 4.0
        results[law] = (np.linalg.norm(log["pos"][late, 0, :2], axis=1).max(), np.abs(log["sigma"][late, 0]).max())
    ismc_err, ismc_sigma = results["ismc"]
    lqr_err, lqr_sigma = results["lqr"]
    assert ismc_sigma < 3e-4  # a few δ: σ ≈ 0
    assert lqr_sigma > 3.5 * d  # ∫ d over the 4 s since take-off and more
    assert ismc_err < 0.01 < 0.05 < lqr_err


def test_payload_displaces_lqr_and_not_ismc(rows):
    """The payload's offset centre of mass is a constant torque offset, matched through p̂:
    LQR hovers ~0.14 m off (towards the payload), ISMC on the point; ISMC tracks the
    attitude reference better, as in the thesis's cases c and d."""
    c, d = rows["c"], rows["d"]
    assert c["hover_error_m"] > 0.1 and d["hover_error_m"] < 0.01
    assert d["mse_y"] < c["mse_y"] and d["mse_theta"] < c["mse_theta"] and d["mse_phi"] < c["mse_phi"]
    assert c["mse_y"] > rows["a"]["mse_y"]


def test_table_rows_carry_the_thesis_values(rows):
    assert list(rows) == ["a", "b", "c", "d"]
    for case, row in rows.items():
        thesis = tuple(row[f"thesis_mse_{k}"] for k in ("x", "y", "theta", "phi"))
        assert thesis == THESIS_TABLE_6_1[case]
        assert 0.0 < row["mse_theta"] < 0.01 and 0.0 < row["mse_x"] < 0.5
        assert row["lost"] == 0 and row["seeds"] == [0] and row["mse_x_sd"] == 0.0
    # the LQR case flies the ISMC's nominal law alone (the same F of (6.7)): without a payload
    # the two differ only by the sliding term's answer to the sensor noise
    for key, within in (("mse_x", 0.02), ("mse_y", 0.02), ("mse_theta", 0.05), ("mse_phi", 0.05)):
        assert rows["b"][key] == pytest.approx(rows["a"][key], rel=within), key


def test_on_the_lab_plant_the_payload_throws_the_lqr_off_and_not_the_ismc(lab_rows):
    """Section 6.4.1's cases c and d on the lab plant (seed 0): the payload on the cage is a
    constant torque the nominal law F alone (the LQR case) leaves standing, so it hovers
    over 0.2 m off towards the payload and its MSE_y doubles (the thesis: 0.2165 against
    0.1125); the ISMC rejects it, holds the start point within a centimetre and flies as
    the bare vehicle. At 0.3 kg both tip over at the move (the motors saturate)."""
    assert [case for case, row in lab_rows.items() if row["lost"]] == []
    assert lab_rows["c"]["hover_error_m"] > 0.2 and lab_rows["d"]["hover_error_m"] < 0.01
    assert lab_rows["c"]["mse_y"] > 1.8 * lab_rows["d"]["mse_y"]
    assert lab_rows["d"]["mse_y"] == pytest.approx(lab_rows["a"]["mse_y"], rel=0.1)
    lost_at = run_flight_test(Controller.LQR, 0.3, seed=0)["lost_control_s"]
    assert lost_at is not None and MOVE_AT_S <= lost_at < MOVE_AT_S + 3.0


def test_ismc_nominal_law_is_the_lqr_of_the_error_coordinates():
    """F of (6.3) is python-control's LQR of Ẋ_e = T A T⁻¹ X_e + B u (T B = B), with x_d in the
    inner loop (F[0] ≠ 0), and the flight's x-axis law on the linear model is stable."""
    for axis in ("x", "y"):
        model, gains = quad_axis(axis), axis_gains(axis)
        t = np.eye(5)
        t[2, :2] = gains.outer
        np.testing.assert_allclose(t @ model.b, model.b)
        q = np.diag([OUTER_Q[0, 0], OUTER_Q[1, 1], INNER_Q[0, 0], 0.0, 0.0])
        expected = control.lqr(t @ model.a @ np.linalg.inv(t), model.b, q, INNER_R)[0].ravel()
        np.testing.assert_allclose(gains.nominal, expected, rtol=1e-6)
        np.testing.assert_allclose(ismc_nominal_gain(model.a, model.b, gains.outer, q, INNER_R), expected, rtol=1e-6)
        assert abs(gains.nominal[0]) > 1e-3
        assert np.linalg.eigvals(gains.closed_loop("ismc")).real.max() < -1.0


def test_ismc_flies_its_nominal_loop_when_nothing_disturbs_it():
    """On the clean plant without noise σ stays ≈ 0, so the move follows the linear nominal
    loop A − B F: x − x_d within 2.5 cm of e^{(A − BF) t} X_e(0) all the way (the step's first
    0.1 s saturates a motor, where the mixer trades height for the pairs: 1.3 cm of it)."""
    from scipy.linalg import expm

    clean = PlantProfile(noise=SensorNoise())
    log = run_flight_test("ismc", plant=clean, series=True)["series"]
    after = log["t"] >= MOVE_AT_S
    t, x = log["t"][after] - MOVE_AT_S, log["pos"][after, 0, 0] - TARGET_ENU_M[0]
    closed = axis_gains("x").closed_loop("ismc")
    x0 = np.array([START_ENU_M[0] - TARGET_ENU_M[0], 0.0, 0.0, 0.0, 0.0])
    predicted = np.array([(expm(closed * tt) @ x0)[0] for tt in t[::20]])
    assert np.abs(x[::20] - predicted).max() < 0.025
    assert np.abs(log["sigma"][after]).max() < 1e-3


def test_lab_plant_parts():
    """The lab's motors are drawn from the seed (2 % spread), the ideal's are identical; the
    pack's thrust gain starts at 1 and falls as ((OCV − I_h R) / (OCV_0 − I_h R))²."""
    np.testing.assert_array_equal(IDEAL.motor_gains(3), np.ones(4))
    np.testing.assert_array_equal(LAB.motor_gains(3), LAB.motor_gains(3))
    assert not np.allclose(LAB.motor_gains(3), LAB.motor_gains(4))
    assert 0.9 < LAB.motor_gains(0).min() < 1.0 < LAB.motor_gains(0).max() < 1.1
    battery = Battery(QBALL_X4_PACK)
    drop = QUAD_HOVER_A * QBALL_X4_PACK.resistance_ohm
    assert QUAD_HOVER_A == pytest.approx(quad_current_a([hover_duty(P.mass_kg) - DUTY_MIN] * 4))
    assert thrust_sag(battery) == pytest.approx(1.0)
    for _ in range(6000):  # 60 s of hover
        battery.step(0.01, QUAD_HOVER_A)
    gain = thrust_sag(battery)
    assert gain == pytest.approx(((battery.open_circuit_v - drop) / (3 * 4.2 - drop)) ** 2)
    assert 0.95 < gain < 0.97  # thrust_sag's docstring: 3.5 % in the first minute


def test_a_vehicle_s_motors_follow_its_pack_every_tenth_of_a_second():
    """QuadVehicle.draw loads the pack with the motors' current and sets each motor's thrust
    gain to its own gain × the sag, at once and then every SAG_EVERY_TICKS draws."""
    motors = (1.02, 0.99, 1.0, 0.97)
    vehicle = QuadVehicle((0.0, 0.0, 0.0), motor_gains=motors)
    battery = Battery(QBALL_X4_PACK, soc=0.5)
    vehicle.draw(battery, 0.005, armed=False)
    np.testing.assert_allclose(vehicle.plant.thrust_gain[0], np.array(motors) * thrust_sag(battery))
    assert thrust_sag(battery) < 0.9
    first = vehicle.plant.thrust_gain.copy()
    battery.step(60.0, 100.0)  # the pack drained: the gain waits for the next update
    for _ in range(SAG_EVERY_TICKS - 1):
        vehicle.draw(battery, 0.005, armed=False)
    np.testing.assert_array_equal(vehicle.plant.thrust_gain, first)
    vehicle.draw(battery, 0.005, armed=False)
    np.testing.assert_allclose(vehicle.plant.thrust_gain[0], np.array(motors) * thrust_sag(battery))
    assert battery.current_a == pytest.approx(quad_current_a([0.0] * 4))  # disarmed: the avionics only


# After 5 s of test_controller_reproduces_the_reference (columns: vehicles). Recorded from
# the kernel when the ISMC's nominal law took x_d into the inner loop (6.3); with the
# earlier u_o = −[0, 0, K_i] X_e the kernel reproduced the numpy controller it replaced
# to 1e-12, and it still does with that law.
REF_CONTROL = np.array([
    [0.07851184687689619, 0.05, 0.0762800528685704],  # duty 1
    [0.08273102713941584, 0.05, 0.0787850286766467],  # duty 2
    [0.07524978927623409, 0.05, 0.07855167518352525],  # duty 3
    [0.07321169132003197, 0.05, 0.07805988972940327],  # duty 4
    [0.5, -0.0008513300198695582, 0.4],  # z_ref
    [-0.011272571545346844, 0.0, -0.011274495439095108],  # alt_integral
    [1.7154389611081372e-06, 0.0, -2.1431535713508617e-05],  # sigma θ
    [-4.001237177249118e-05, 0.0, -1.5140211185423162e-05],  # sigma φ
    [0.0001769959073443381, 0.0, -2.4272453437732717e-06],  # integral θ
    [-0.00018034661638821915, 0.0, -5.507360730719802e-06],  # integral φ
    [-0.0020445766285608364, -0.0015306854306131865, -0.004400079705850376],  # θ_d
    [0.004129661639101316, 0.002304689599673539, -0.0026171742811649497],  # φ_d
    [0.0, 1.0, 0.0],  # landed
])



def test_controller_reproduces_the_reference():
    """Three vehicles from the floor with lab noise and an actuator bias: one flies to a
    yaw near π, one flies and then lands (and idles), one idles and then takes off. The
    kernel's duties and state are the recorded ones (recorded with the thrust-first mixer:
    the attitude-first one differs only where a motor saturates, as the test after this shows)."""
    quad = Quadrotors(3, payload=[Payload(), Payload(0.17, PAYLOAD_OFFSET_M), Payload()],
                      input_bias=(0.002, -0.001, 0.0, 0.001),
                      pos_enu_m=[(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)])
    sensors = Sensors(3, LAB_NOISE, seed=2)
    fc = FlightController(3, "ismc", limits=Limits(attitude_first=False))
    target = np.array([[0.3, 0.2, 0.5], [1.2, -0.2, 0.6], [0.0, 1.0, 0.4]])
    for k in range(1000):
        t = k * 5e-3
        mode = np.array([FLY, LAND if t >= 2.0 else FLY, FLY if t >= 0.5 else IDLE])
        duty = fc.update(t, sensors.measure(t, quad), Setpoint(target, np.array([3.0, -0.5, 0.2]), mode))
        quad.step(t, duty, substeps=5)
    st = fc.state
    got = np.vstack([duty.T, st.z_ref, st.alt_integral, *st.sigma, *st.integral, *st.attitude_ref, st.landed])
    np.testing.assert_allclose(got, REF_CONTROL, rtol=0, atol=1e-12)


def test_the_state_read_or_not_and_a_state_set_restarts():
    """The controller's state is made when read: reading it at every tick changes no duty,
    ``landed`` agrees with it, and a fresh FlightState set halfway starts the controller
    again as a new one started there would."""
    def fly(read_every_tick: bool, restart_at: int | None = None) -> tuple[np.ndarray, FlightController]:
        quad, sensors = Quadrotors(1), Sensors(1, LAB_NOISE, seed=4)
        fc = FlightController(1, "ismc")
        duties = []
        for k in range(1200):
            t = k * 5e-3
            if k == restart_at:
                fc.state = FlightState()
            mode = LAND if t >= 2.0 else FLY
            duty = fc.update(t, sensors.measure(t, quad), Setpoint(np.array([0.2, 0.1, 0.5]), 0.3, mode))
            if read_every_tick:
                assert fc.landed == fc.state.landed and fc.state.t_s == t
            quad.step(t, duty, substeps=5)
            duties.append(duty[0].copy())
        return np.array(duties), fc

    quiet, fc = fly(False)
    read, _ = fly(True)
    np.testing.assert_array_equal(quiet, read)
    assert fc.landed and fc.state.landed  # the LAND at 2 s is down by 6 s
    restarted, _ = fly(False, restart_at=300)
    np.testing.assert_array_equal(restarted[:300], quiet[:300])
    assert not np.array_equal(restarted[300:], quiet[300:])  # σ, the integrals and the filters start again


@pytest.mark.parametrize("thrust", [0.5, 1.0, 0.0])
def test_the_mixer_keeps_the_pitch_pair_when_a_motor_saturates(thrust):
    """At full (or no) collective thrust a pitch error leaves the thrust-first mixer no room:
    motors 1 and 3 get the same duty, and the tilt is lost. The attitude-first mixer (the
    default, PX4's order) moves the thrust to give the pair its whole input. Away from the
    limits (half thrust) the two are the same."""
    level, pitched = np.zeros((1, 3)), np.array([[0.0, 0.1, 0.0]])
    meas = Measurement(0.0, np.array([[0.0, 0.0, 1.0]]), level, pitched, level)
    asked = Setpoint(np.zeros(3), 0.0, ATTITUDE, (0.0, 0.0, thrust))
    duties = {first: FlightController(1, "lqr", limits=Limits(attitude_first=first)).update(0.0, meas, asked)[0]
              for first in (True, False)}
    pair = {first: duty[2] - duty[0] for first, duty in duties.items()}  # motor 3 − motor 1: −2 u_θ
    assert pair[True] < -0.005
    if thrust == 0.5:
        np.testing.assert_allclose(duties[True], duties[False], atol=1e-15)
    else:
        assert pair[False] == pytest.approx(0.0, abs=1e-15)
        assert DUTY_MIN <= duties[True].min() and duties[True].max() <= DUTY_MAX


def test_the_consensus_analysis_uses_the_cascade_that_flies():
    """mission.maths.linear_agents.quad_axis's K of (5.19) is the flight controller's composite F,
    so (5.20) and the dwell bound (5.32) are the loop that flies, linearised: a 1 m step asks
    for θ_d = K_o[0] = 0.25 rad, inside the tilt limit."""
    from mission.maths.linear_agents import quad_axis

    for axis in ("x", "y"):
        gains, model = axis_gains(axis), quad_axis(axis)
        np.testing.assert_allclose(model.k[0], gains.composite())
        np.testing.assert_allclose(model.closed_loop, gains.closed_loop())
        assert abs(gains.outer[0]) == pytest.approx(0.25) and abs(gains.outer[0]) < MAX_TILT_RAD  # y: B = −g


@pytest.mark.timeout(300)
def test_docs_thesis_md_states_the_verdicts_the_20_seed_table_gives():
    """Issue 34's "done when": the verdict docs/thesis.md writes on Table 6.1 is what the
    20-seed table measures, and its table's means are the table's to the fourth place."""
    from concurrent.futures import ProcessPoolExecutor
    from pathlib import Path

    from sitl.waypoint_trial import claims

    with ProcessPoolExecutor(max_workers=2) as pool:
        measured = table(range(20), runner=pool.map)
    verdicts = {(c["claim"], c["axis"]): c["holds"] for c in claims(measured) if c["measure"] == "mse"}
    doc = (Path(__file__).resolve().parents[1] / "docs" / "thesis.md").read_text()
    assert verdicts == {("b < a", "x"): False, ("b < a", "y"): False, ("d < a", "x"): True, ("d < a", "y"): False,
                        ("d < c", "x"): False, ("d < c", "y"): True}
    assert "**b < a does not hold**" in doc and "**d < a holds on MSE_x**" in doc and "**and not on MSE_y**" in doc
    assert "**d < c on MSE_y**" in doc and "On MSE_x d < c does\nnot hold" in doc
    for row in measured:
        cells = f"| {row['case']} |"
        line = next(line for line in doc.splitlines() if line.startswith(cells))
        for key in ("mse_x", "mse_y"):
            assert f"{row[key]:.4f} ± {row[key + '_sd']:.4f} / {row['thesis_' + key]:.4f}" in line, (row["case"], key)
        assert f"{row['lost']} of 20" in line and line.endswith(f"| {100 * row['saturated']:.2f} % |")
    by_case = {r["case"]: r for r in measured}
    assert by_case["c"]["mse_y"] > 1.8 * by_case["d"]["mse_y"]  # d < c: the payload rejected
    # the figure-by-figure table: Fig. 6.3's overshoots and Figs. 6.4–6.6's attitude errors
    figures = doc[doc.index("## Every figure and claim of Chapters 3–6"):]
    (fig_6_3,) = [line for line in figures.splitlines() if line.startswith("| Fig. 6.3 (a, b) |")]
    for case, law in (("a", "LQR"), ("b", "ISMC")):
        r = by_case[case]
        assert (f"{law} {1e3 * r['overshoot_x_m']:.1f} ± {1e3 * r['overshoot_x_m_sd']:.1f} / "
                f"{1e3 * r['overshoot_y_m']:.1f} ± {1e3 * r['overshoot_y_m_sd']:.1f} mm") in fig_6_3
    overshoots = [c for c in claims(measured) if c["measure"] == "overshoot"]
    assert not any(c["holds"] for c in overshoots)
    assert f"(b < a: p = {overshoots[0]['p_value']:.2f}, {overshoots[1]['p_value']:.2f})" in fig_6_3
    (fig_6_4,) = [line for line in figures.splitlines() if line.startswith("| Figs. 6.4–6.6 (c, d) |")]
    c, d = by_case["c"], by_case["d"]
    assert (f"LQR {c['mse_theta']:.4f}, {c['mse_phi']:.4f}, ISMC {d['mse_theta']:.4f}, {d['mse_phi']:.4f}"
            in fig_6_4) and d["mse_theta"] < c["mse_theta"] and d["mse_phi"] < c["mse_phi"]


@pytest.mark.timeout(120)
def test_a_vehicle_process_and_the_flight_test_s_quad_end_a_30_s_flight_within_1_cm(sitl_vehicle):
    """Issue 34's "one plant everywhere": a ``concord sitl`` quadrotor carrying 0.17 kg beside
    motors 1 and 4, its pack sagging, flown over MAVLink (arm, take off, 30 s), ends within 1 cm
    of the flight test's quadrotor (:func:`sitl.waypoint_trial.fly`: the same vehicle model on a
    pack of its own) flown for 30 s to where the process took off. The cascade LQR, which the
    payload's torque pushes 0.12 m off its setpoint, makes the position a test of the payload;
    the motors' duty in the last second (the sum of the four, 55 µs higher after 30 s of sag)
    one of the pack."""
    from pymavlink import mavutil

    from sitl.autopilot import Autopilot
    from sitl.autopilot_params import ParamWatch
    from sitl.waypoint_trial import fly
    from tests.sitl_process import command, connect, wait_for

    payload, start = (0.17, PAYLOAD_OFFSET_M), (-0.5, 0.4)
    vehicle = sitl_vehicle("quad", speedup=8.0, controller=Controller.LQR, x_m=start[0], y_m=start[1],
                           payload_kg=payload[0], payload_offset_m=payload[1])
    conn = connect(vehicle.gcs_client_url)
    M = mavutil.mavlink
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0).result == M.MAV_RESULT_ACCEPTED
    armed_ms = wait_for(conn, "ATTITUDE").time_boot_ms
    assert command(conn, M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7).result == M.MAV_RESULT_ACCEPTED
    servos = []
    while (msg := wait_for(conn, ["SERVO_OUTPUT_RAW", "LOCAL_POSITION_NED"], timeout_s=30.0)) is not None:
        if msg.get_type() == "SERVO_OUTPUT_RAW" and msg.time_usec >= (armed_ms + 29_000) * 1000:
            servos.append(msg.servo1_raw + msg.servo2_raw + msg.servo3_raw + msg.servo4_raw)
        if msg.get_type() == "LOCAL_POSITION_NED" and msg.time_boot_ms >= armed_ms + 30_000:
            break
    assert msg is not None and len(servos) >= 5
    flown, flown_us = np.array([msg.y, msg.x, -msg.z]), float(np.mean(servos))  # NED → ENU

    params = Autopilot(Kind.QUAD, controller=Controller.LQR).params.values

    def simulated(carried, sag: bool = True) -> tuple[np.ndarray, float]:
        quad = QuadVehicle.from_params((*start, 0.0), 0.0, params, payload=carried)
        here = np.array(quad.pos_enu_m)  # where TAKEOFF climbs from: the markers, off the CoM with a payload
        target = np.array([here[0], here[1], params["MIS_TAKEOFF_ALT"]])
        log = fly(quad, lambda t: target, 30.0, ParamWatch.new_battery(Kind.QUAD, params) if sag else None)
        last = log["t"] >= 29.0
        return np.array(quad.pos_enu_m), float(log["duty"][last, 0].sum(axis=1).mean() * PWM_PERIOD_US)

    (same, same_us), (bare, _), (_, fresh_us) = (simulated(payload), simulated((0.0, (0.0, 0.0, 0.0))),
                                                 simulated(payload, sag=False))
    print(f"flown {flown} {flown_us:.1f} µs; simulated {same} {same_us:.1f} µs; bare {bare}; no sag {fresh_us:.1f} µs")
    assert np.linalg.norm(flown - same) < 0.01
    assert np.linalg.norm(flown - bare) > 0.05
    assert abs(flown_us - same_us) < 20.0 < abs(flown_us - fresh_us)


def test_the_sliding_variable_starts_at_zero_and_stays_in_its_boundary_layer():
    """Section 6.2's claims in numbers (docs/thesis.md's row for (6.4)): σ of (6.2) is 0 until
    the vehicle leaves the floor (−G X_e(0) leaves no reaching phase) and then stays within
    the layer u_n's δ sets, larger with the payload's matched torque to hold off."""
    from pathlib import Path

    bare = run_flight_test(Controller.ISMC, series=True)
    laden = run_flight_test(Controller.ISMC, 0.17)
    sigma, z = np.abs(bare["series"]["sigma"][:, 0]).max(axis=1), bare["series"]["pos"][:, 0, 2]
    assert sigma[0] == 0.0 and np.all(sigma[z < 0.001] == 0.0) and sigma.max() == bare["sigma_max"]
    assert 0.0 < bare["sigma_max"] < laden["sigma_max"] < 0.002
    doc = (Path(__file__).resolve().parents[1] / "docs" / "thesis.md").read_text()
    assert (f"at most {bare['sigma_max']:.2g} without the payload, {laden['sigma_max']:.2g} with it"
            in doc.replace("\\|", "|"))


def test_an_acceleration_setpoint_flies_on_the_learnt_hover_thrust():
    """A quadrotor with a payload on a sagging pack hovers by its altitude integral; an
    the collective it flies is learnt as its ``hover_thrust``, and an acceleration of zero
    flown on it (sitl.modes.offboard.attitude_for_acceleration) holds the height for 2 s
    within 10 cm, where the model's m g / (4 K_m) alone drops it to the floor (as PX4's hover thrust
    estimator keeps an acceleration setpoint right for the vehicle it has). Open loop, the
    pack's sag goes on: 3.5 % of thrust a minute."""
    from sitl.autopilot import Autopilot
    from sitl.autopilot_params import ParamWatch
    from sitl.modes.offboard import attitude_for_acceleration

    params = Autopilot(Kind.QUAD).params.values
    model = P.mass_kg * G_MPS2 / (4 * P.thrust_gain_n * 0.05)
    drops = {}
    for learnt in (True, False):
        quad = QuadVehicle.from_params((0.0, 0.0, 0.0), 0.0, params, payload=(0.17, PAYLOAD_OFFSET_M))
        battery = ParamWatch.new_battery(Kind.QUAD, params)
        t = 0.0
        for _ in range(2000):  # 10 s: take off to 1 m, hover
            quad.fly((0.0, 0.0, 1.0), 0.0)
            quad.step(t)
            quad.draw(battery, quad.dt_s, True)
            t += quad.dt_s
        estimate = quad.hover_thrust
        assert estimate > 1.1 * model  # 12 % heavier, and the pack's sag
        z0 = float(quad.pos_enu_m[2])
        for _ in range(400):
            roll, pitch, thrust = attitude_for_acceleration((0.0, 0.0, 0.0), 0.0, estimate if learnt else model)
            quad.attitude(roll, pitch, 0.0, thrust)
            quad.step(t)
            quad.draw(battery, quad.dt_s, True)
            t += quad.dt_s
        assert quad.hover_thrust == estimate  # held while the attitude flies
        drops[learnt] = z0 - float(quad.pos_enu_m[2])
    assert abs(drops[True]) < 0.1 < 0.5 < drops[False]  # measured: 5.5 cm, and 1 m (to the floor)


def test_the_attitude_target_streamed_is_the_last_updates_reference():
    """ATTITUDE_TARGET's roll and pitch (FLU) are φ_d and θ_d of the flight state, read from
    the controller's packed state without making the rest of it, and the setpoint's yaw."""
    v = QuadVehicle((0.0, 0.0, 0.0), 0.3)
    for k in range(300):
        v.fly(np.array([1.0, -0.5, 1.0]), 0.3)
        v.step(k * v.dt_s)
    theta_d, phi_d = v.flight.state.attitude_ref
    assert abs(theta_d) > 1e-3 and abs(phi_d) > 1e-3 and theta_d != phi_d
    assert v.attitude_target_flu_rad.tolist() == [phi_d, theta_d, 0.3]
    v.flight.state = FlightState(attitude_ref=(np.array([0.02]), np.array([-0.01])))  # a state set, not yet updated
    assert v.attitude_target_flu_rad.tolist() == [-0.01, 0.02, 0.3]
