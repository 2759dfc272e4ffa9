"""The Qball-X4 plant: frames, equilibria, invariants of the rigid body, floor, payload, sensors."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mission.maths.linear_agents import G_MPS2, QballX4, quad_axis
from sitl import flight, quadrotor, quadrotor_sensors
from sitl.flight import FLY, FlightController, Setpoint
from sitl.quadrotor import (
    DUTY_MAX,
    DUTY_MIN,
    EULER,
    MOTORS,
    POS,
    RATES,
    VEL,
    MassProperties,
    Payload,
    Quadrotors,
    hover_duty,
    motor_input,
)
from sitl.quadrotor_disturbances import ConstantWrench, Gust, SinusoidalWrench
from sitl.quadrotor_frames import euler_rate_map, rotation_be
from sitl.quadrotor_sensors import LAB_NOISE, MotionCapture, SensorNoise, Sensors

P = QballX4()
PAYLOAD = Payload(0.17, (0.1414, -0.1414, -0.05))


def spun_up(quad: Quadrotors, duty: np.ndarray) -> None:
    """Set the motor states to the steady state of ``duty``."""
    quad.x[:, MOTORS] = motor_input(np.asarray(duty, float)) + quad.input_bias


def energy(quad: Quadrotors) -> np.ndarray:
    """½ m |v|² + m g z + ½ ωᵀ I ω of each vehicle."""
    m, inertia, x = quad.mass.mass_kg, quad.mass.inertia_kgm2, quad.x
    w = x[:, RATES]
    return 0.5 * m * (x[:, VEL] ** 2).sum(1) + m * G_MPS2 * x[:, 2] + 0.5 * np.einsum("ni,nij,nj->n", w, inertia, w)


def world_angular_momentum(quad: Quadrotors) -> np.ndarray:
    return np.einsum("nij,njk,nk->ni", rotation_be(quad.x[:, EULER]), quad.mass.inertia_kgm2, quad.x[:, RATES])


def test_duty_map_and_hover_duty():
    """u_i = duty − 0.05 ∈ [0, 0.05]: 6 N per motor at most, hover at ≈ 7.9 % duty."""
    np.testing.assert_allclose(motor_input(np.array([0.0, 0.05, 0.075, 0.10, 0.2])), [0, 0, 0.025, 0.05, 0.05])
    assert P.thrust_gain_n * motor_input(DUTY_MAX) == pytest.approx(6.0)
    duty = hover_duty(P.mass_kg)
    assert DUTY_MIN < duty < DUTY_MAX
    assert duty - DUTY_MIN == pytest.approx(0.0286, abs=1e-4)
    assert hover_duty(P.mass_kg + 0.17) < DUTY_MAX


def assert_stays_put(quad, duty, samples):
    """With its motors spun up to ``duty``, the vehicle does not move over ``samples`` 5 ms samples."""
    spun_up(quad, duty)
    start = quad.x.copy()
    for k in range(samples):
        quad.step(k * 5e-3, duty, substeps=5)
    np.testing.assert_allclose(quad.x, start, atol=1e-9)


def test_hover_equilibrium_stays_put():
    quad = Quadrotors(1, pos_enu_m=(0.5, -0.2, 1.0), yaw_rad=0.7)
    duty = np.full((1, 4), hover_duty(P.mass_kg))
    assert_stays_put(quad, duty, 400)


def test_rotation_matrix_is_zyx_and_orthonormal():
    rng = np.random.default_rng(3)
    euler = rng.uniform([-1.0, -1.2, -np.pi], [1.0, 1.2, np.pi], size=(50, 3))
    r = rotation_be(euler)
    np.testing.assert_allclose(r, Rotation.from_euler("ZYX", euler[:, ::-1]).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", r, r), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0)


def test_euler_rate_map_integrates_the_body_rates():
    """d/dt R_BE(Θ(t)) = R_BE [ω]× when Θ̇ = T_BE ω (5.9)."""
    rng = np.random.default_rng(4)
    for _ in range(20):
        euler, w = rng.uniform(-1.0, 1.0, 3), rng.uniform(-2.0, 2.0, 3)
        rate = euler_rate_map(euler) @ w
        h = 1e-6
        dr = (rotation_be(euler + h * rate) - rotation_be(euler - h * rate)) / (2 * h)
        skew = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        np.testing.assert_allclose(dr, rotation_be(euler) @ skew, atol=1e-7)


def test_linearisation_at_hover_is_the_thesis_model():
    """The Jacobian of the full model at hover gives (5.11) and the chain A_2 of (5.15)."""
    quad = Quadrotors(1, pos_enu_m=(0, 0, 1.0))
    duty = np.full((1, 4), hover_duty(P.mass_kg))
    spun_up(quad, duty)
    x0 = quad.x.copy()
    h = 1e-6

    def partial(i: int) -> np.ndarray:
        e = np.zeros((1, 16))
        e[0, i] = h
        return ((quad.derivative(0.0, x0 + e, duty) - quad.derivative(0.0, x0 - e, duty)) / (2 * h))[0]

    np.testing.assert_allclose(quad.derivative(0.0, x0, duty), 0.0, atol=1e-12)
    d_theta, d_phi = partial(7), partial(6)
    assert d_theta[3] == pytest.approx(G_MPS2) and d_phi[4] == pytest.approx(-G_MPS2)
    a2 = quad_axis("x").a
    pitch_pair = partial(14) - partial(12)  # the pair's actuator state p: v_3 + p, v_1 − p
    assert pitch_pair[10] == pytest.approx(a2[3, 4])
    roll_pair = partial(13) - partial(15)
    assert roll_pair[9] == pytest.approx(quad_axis("y").a[3, 4])
    # u_ψ/2 on each motor by its spin gives τ_ψ = 2 K_n u_ψ (5.13); 1, 3 (clockwise) push +z
    yaw = (partial(12) - partial(13) + partial(14) - partial(15)) / 2.0
    assert yaw[11] == pytest.approx(2.0 * P.yaw_gain_nm / P.izz_kgm2)
    assert (partial(12)[5] * P.mass_kg) == pytest.approx(P.thrust_gain_n)


@pytest.mark.parametrize("payload", [Payload(), PAYLOAD])
def test_energy_and_angular_momentum_conserved_with_motors_off(payload):
    """Free flight, no drag, motors off: a ballistic tumble keeps energy and world-frame
    angular momentum (torque-free rotation, ω × Iω included)."""
    quad = Quadrotors(1, payload=payload, pos_enu_m=(0.0, 0.0, 20.0))
    quad.x[0, VEL] = (1.0, -0.5, 2.0)
    quad.x[0, EULER] = (0.2, -0.1, 0.5)
    quad.x[0, RATES] = (0.6, -0.4, 3.0)
    e0, l0 = energy(quad), world_angular_momentum(quad)
    off = np.full((1, 4), DUTY_MIN)
    for k in range(300):
        quad.step(k * 5e-3, off, substeps=5)
    assert not quad.landed[0]
    np.testing.assert_allclose(energy(quad), e0, rtol=1e-9)
    np.testing.assert_allclose(world_angular_momentum(quad), l0, rtol=1e-9, atol=1e-12)
    assert np.abs(quad.x[0, 6:8]).max() < 1.0  # the spin about z_B stays far from θ = ±π/2


def test_one_vehicle_and_a_fleet_run_the_same_arithmetic():
    """Floats for one vehicle, arrays for a fleet: the same trajectory."""
    rng = np.random.default_rng(5)
    duties = rng.uniform(0.075, 0.085, size=(100, 4))
    wind = [SinusoidalWrench((0.1, 0, 0), (0, 0.01, 0)), Gust(3, 0.2, seed=1)]
    single = Quadrotors(1, payload=PAYLOAD, pos_enu_m=(0, 0, 1.0), wrenches=[wind[0], Gust(1, 0.2, seed=1)])
    fleet = Quadrotors(3, payload=[PAYLOAD, Payload(), PAYLOAD], pos_enu_m=(0, 0, 1.0), wrenches=wind)
    for k, d in enumerate(duties):
        single.step(k * 5e-3, d[None], substeps=5)
        fleet.step(k * 5e-3, np.tile(d, (3, 1)), substeps=5)
    np.testing.assert_allclose(fleet.x[0], single.x[0], rtol=1e-12, atol=1e-12)
    assert not np.allclose(fleet.x[1], single.x[0])  # no payload
    assert not np.allclose(fleet.x[2], single.x[0])  # its own gust


def test_rk4_step_is_converged():
    def fly(dt: float) -> np.ndarray:
        quad = Quadrotors(1, payload=PAYLOAD, pos_enu_m=(0, 0, 10.0))
        duty = np.array([[0.0805, 0.0795, 0.0803, 0.0797]])
        spun_up(quad, duty)
        per = round(5e-3 / dt)
        for k in range(200):
            quad.step(k * 5e-3, duty, dt=dt, substeps=per)
        assert not quad.landed[0]
        return quad.x[0]

    np.testing.assert_allclose(fly(1e-3), fly(2.5e-4), atol=1e-9)


def test_floor_holds_a_landed_vehicle():
    """Idle or below-weight thrust: it rests level and does not slide under a side force."""
    quad = Quadrotors(2, pos_enu_m=[(0.3, 0.4, 0.0), (-1.0, 0.0, 0.0)], yaw_rad=0.3,
                      wrenches=[ConstantWrench((2.0, -1.0, 0.0), (0.05, 0.0, 0.0))])
    duty = np.array([[DUTY_MIN] * 4, [hover_duty(P.mass_kg) - 0.002] * 4])
    for k in range(200):
        quad.step(k * 5e-3, duty, substeps=5)
    assert quad.landed.all()
    np.testing.assert_array_equal(quad.x[:, POS], [(0.3, 0.4, 0.0), (-1.0, 0.0, 0.0)])
    np.testing.assert_array_equal(quad.x[:, 3:8], 0.0)
    np.testing.assert_array_equal(quad.x[:, 8], 0.3)


def test_takeoff_when_thrust_exceeds_weight_and_touchdown():
    quad = Quadrotors(1)
    up = np.full((1, 4), hover_duty(P.mass_kg) + 0.005)
    for k in range(150):
        quad.step(k * 5e-3, up, substeps=5)
    assert not quad.landed[0] and quad.x[0, 2] > 0.1
    off = np.full((1, 4), DUTY_MIN)
    for k in range(150, 450):
        quad.step(k * 5e-3, off, substeps=5)
    assert quad.landed[0]
    assert quad.x[0, 2] == 0.0 and np.all(quad.x[0, 3:6] == 0.0)


def test_payload_mass_properties():
    """The centre of mass moves towards the payload; inertia by the parallel-axis theorem."""
    mp = MassProperties.of([PAYLOAD])
    m0, mp_kg, r = P.mass_kg, PAYLOAD.mass_kg, np.array(PAYLOAD.offset_m)
    assert mp.mass_kg[0] == pytest.approx(m0 + mp_kg)
    np.testing.assert_allclose(mp.com_m[0], mp_kg * r / (m0 + mp_kg))
    c = mp.com_m[0]
    # the inertia about the frame centre, moved to the CoM, is the same tensor
    about_centre = np.diag([P.ixx_kgm2, P.iyy_kgm2, P.izz_kgm2]) + mp_kg * (r @ r * np.eye(3) - np.outer(r, r))
    total = m0 + mp_kg
    np.testing.assert_allclose(mp.inertia_kgm2[0], about_centre - total * (c @ c * np.eye(3) - np.outer(c, c)))
    assert mp.inertia_kgm2[0, 0, 1] > 0.0  # mass at front-right: a product of inertia appears


def test_payload_shifts_the_hover_duties():
    """Statically, the motors nearer the payload (1 front and 4 right) carry more; the duties
    that balance thrust and the three torques are inside 5–10 % and hold the vehicle still."""
    quad = Quadrotors(1, payload=PAYLOAD, pos_enu_m=(0, 0, 1.0))
    c, m = quad.mass.com_m[0], quad.mass.mass_kg[0]
    km, arm, kn = P.thrust_gain_n, P.arm_m, P.yaw_gain_nm
    # F = m g, τ_φ = l K_m (v2 − v4) − c_y F = 0, τ_θ = l K_m (v3 − v1) + c_x F = 0, τ_ψ = 0
    a = np.array([[km, km, km, km], [0, km * arm, 0, -km * arm], [-km * arm, 0, km * arm, 0], [kn, -kn, kn, -kn]])
    f = m * G_MPS2
    u = np.linalg.solve(a, [f, c[1] * f, -c[0] * f, 0.0])
    duty = (DUTY_MIN + u)[None]
    assert np.all((DUTY_MIN < duty) & (duty < DUTY_MAX))
    assert duty[0, 0] > duty[0, 2] and duty[0, 3] > duty[0, 1]
    assert duty.mean() > hover_duty(P.mass_kg)
    assert_stays_put(quad, duty, 200)


def test_gust_is_seeded_per_vehicle_with_its_rms():
    gust = Gust(3, rms_force_n=0.5, seed=7)
    same = Gust(1, rms_force_n=0.5, seed=7)
    t = np.arange(0.0, 400.0, 0.05)
    forces = np.array([gust(tk)[0] for tk in t])
    np.testing.assert_allclose(np.array([same(tk)[0][0] for tk in t[:50]]), forces[:50, 0])
    assert not np.allclose(forces[:, 0], forces[:, 1])
    np.testing.assert_allclose(np.sqrt((forces**2).mean(axis=0)), 0.5, rtol=0.2)


def test_velocity_estimate_is_the_filtered_derivative():
    """A vehicle drifting at constant velocity: the high-pass estimate converges to it."""
    quad = Quadrotors(1, pos_enu_m=(0, 0, 0.0))
    sensors = Sensors(1)
    vel = np.array([0.4, -0.2, 0.0])
    for k in range(200):
        t = k * 5e-3
        quad.x[0, POS] = vel * t
        meas = sensors.measure(t, quad)
    np.testing.assert_allclose(meas.vel_enu_mps[0], vel, atol=1e-9)
    np.testing.assert_allclose(meas.pos_enu_m[0], quad.x[0, POS])


def test_motion_capture_frames_arrive_late_and_are_held():
    """100 Hz frames used 20 ms after exposure, measured at 200 Hz: the position seen at t
    is the one at the newest frame time ≤ t − 20 ms, the same for the two samples of a
    frame; the velocity is the derivative of what arrives, still converging to the drift."""
    quad = Quadrotors(1, pos_enu_m=(0, 0, 0.0))
    sensors = Sensors(1, capture=MotionCapture(rate_hz=100.0, latency_s=0.02))
    vel = np.array([0.4, -0.2, 0.0])
    seen = []
    for k in range(400):
        t = k * 5e-3
        quad.x[0, POS] = vel * t
        meas = sensors.measure(t, quad)
        seen.append(meas.pos_enu_m[0].copy())
        frame = max(0.0, math.floor(round((t - 0.02) * 100.0, 9)) / 100.0)
        np.testing.assert_allclose(meas.pos_enu_m[0], vel * frame, atol=1e-12)
    assert np.array_equal(seen[10], seen[11]) and not np.array_equal(seen[11], seen[12])
    np.testing.assert_allclose(meas.vel_enu_mps[0], vel, rtol=0.15)


def test_thrust_gain_scales_each_motor():
    """A motor's thrust gain scales its input after the 0–0.05 limit: the motor state's
    derivative ω (g u − v), so a motor at 0.9 gives 90 % of the thrust at full throttle."""
    quad = Quadrotors(1, thrust_gain=(0.9, 1.0, 1.1, 1.0))
    duty = np.array([[0.10, 0.08, 0.08, 0.05]])
    w = QballX4().actuator_bandwidth_rps
    d = quad.derivative(0.0, quad.x, duty)[0, MOTORS]
    np.testing.assert_allclose(d, w * np.array([0.9 * 0.05, 0.03, 1.1 * 0.03, 0.0]))
    with pytest.raises(ValueError):
        quad.set_thrust_gain((1.0, -0.1, 1.0, 1.0))


def test_sensor_noise_is_seeded_per_vehicle():
    noise = SensorNoise(position_m=1e-3, angle_rad=1e-3, rate_rps=1e-3)
    one, three = Sensors(1, noise, seed=2), Sensors(3, noise, seed=2)
    q1, q3 = Quadrotors(1), Quadrotors(3)
    for k in range(300):
        m1, m3 = one.measure(k * 5e-3, q1), three.measure(k * 5e-3, q3)
    np.testing.assert_array_equal(m1.euler_rad[0], m3.euler_rad[0])
    assert not np.allclose(m3.rates_rps[0], m3.rates_rps[1])
    other = Sensors(1, noise, seed=3).measure(0.0, q1)
    assert not np.allclose(other.pos_enu_m, Sensors(1, noise, seed=2).measure(0.0, q1).pos_enu_m)


def test_markers_are_at_the_frame_centre_not_the_centre_of_mass():
    quad = Quadrotors(1, payload=PAYLOAD, pos_enu_m=(1.0, 2.0, 0.5), yaw_rad=np.pi / 2)
    meas = Sensors(1).measure(0.0, quad)
    np.testing.assert_allclose(meas.pos_enu_m[0], quad.x[0, POS] - rotation_be(quad.x[0, EULER]) @ quad.mass.com_m[0])


# States at 1 s and 2 s (rows: vehicles) of the scenario of test_kernel_reproduces_the_reference,
# and ẋ at a state near the first, recorded from the numpy plant this kernel replaced.
REF_1S = np.array([
    [0.24642285734266506, -0.35121452961679395, 1.0129967825977046, 0.12900298927231307, -0.14726635910987942,
     0.02228154141820032, 0.031133452711189096, 0.01304371970455699, 0.2927354301277965, 0.05608284888866809,
     0.02325869140883505, -0.013426281355361593, 0.03699964125000001, 0.027174108749999995,
     0.027174108749999995, 0.03699964125000001],
    [0.9905685375904084, 0.4679109302234982, 0.5637394602058179, -0.02070451899937704, -0.08294822486817159,
     1.3959441751766757, 0.00736929234963551, 0.0036569200639729933, -0.8016423037304986, 0.03383273186909347,
     0.01684854692801196, -0.007606261119243274, 0.03361248971785824, 0.033612489717858254, 0.03361248971785827,
     0.033612489717858254],
    [-0.3476294836877391, 0.1517463045085313, 1.5134168770871856, 0.14643740061861585, 0.15669676172622501,
     0.022680308209268366, 0.03480602854097569, 0.017301907878574253, 1.9923965071496417, 0.0627189916074101,
     0.03088422892376096, -0.014214213101259227, 0.02963437499999999, 0.03229125000000001, 0.031678125000000015,
     0.02902125],
])
REF_2S = np.array([
    [0.19974131954227606, -0.6489124980273283, 1.016085514370299, -0.9045254028548004, -0.4100595137743238,
     -0.09838238717096355, -0.10704119794090731, -0.3875249840051641, 0.2979210760041268, -0.31842167636767227,
     -0.8698760940782255, -0.002889301042264396, 0.03779964100527812, 0.026874108841770696, 0.02657410893354139,
     0.037399641127639084],
    [0.9728064321285541, 0.41472409862350684, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.8025057441268032, 0.0, 0.0, 0.0,
     1.0282138602536449e-08, 1.0282138602536449e-08, 1.0282138602536468e-08, 1.0282138602536449e-08],
    [-0.041691870834021545, 0.13559165817352214, 1.5097939725697787, 0.4735301157577206, -1.0061977183088926,
     -0.14745035646898288, -0.16682231745967135, -0.4440623523202461, 2.0148397188443603, -0.4474805691388469,
     -1.0055638783169891, -0.0029255646256539014, 0.03043437475527812, 0.03199125009177071, 0.03107812518354141,
     0.029421249877639055],
])
REF_DERIVATIVE = np.array([
    [0.12900298927231307, -0.14726635910987942, 0.02228154141820032, 0.19949614890147851, -0.2546141609203784,
     0.2646898465035292, 0.055917239450696904, 0.023665359059531335, -0.012696848591447837, 0.1212539897190164,
     0.16792667467115643, 0.018927576876460232, -0.11999461875000013, 0.012388368750000031, 0.04238836875000006,
     -0.14249461875000013],
    [-0.02070451899937704, -0.08294822486817159, 1.3959441751766757, -0.05243309433798091, -0.08211384841145872,
     2.017173332976686, 0.03380537105942227, 0.01690414169206926, -0.007481943869602662, -0.09227426495711871,
     -0.04624427175076409, 0.02077132119890778, -0.06918734576787364, -0.08418734576787386,
     -0.05418734576787404, -0.09168734576787387],
    [0.14643740061861585, 0.15669676172622501, 0.022680308209268366, 0.2315062377895856, 0.31330396720221565,
     0.27542250112407807, 0.06249177994087863, 0.031360163734094754, -0.013132829322558742, -0.1727157268624718,
     -0.09666448019076526, 0.0203757695746384, -0.009515624999999889, -0.06436875000000016,
     -0.025171875000000246, -0.022818750000000027],
])



def _reference_fleet(which: list[int]) -> tuple[Quadrotors, np.ndarray, np.ndarray]:
    """Vehicles 0 and 2 hover on duties that balance their payloads' offsets under a
    sinusoidal wrench, then tilt; vehicle 1 takes off from the floor, stops its motors
    at 1 s, falls and lands. Returns the plant after 2 s and the states at 1 s and 2 s."""
    payloads = [PAYLOAD, Payload(), Payload(0.1, (-0.05, 0.08, 0.02))]
    pos = [(0.2, -0.3, 1.0), (1.0, 0.5, 0.0), (-0.4, 0.1, 1.5)]
    yaw = [0.3, -0.8, 2.0]
    wrench = SinusoidalWrench((0.1, -0.05, 0.2), (0.01, 0.005, -0.003), 1.3, 0.4)
    quad = Quadrotors(len(which), payload=[payloads[i] for i in which], wrenches=[wrench],
                      pos_enu_m=np.array([pos[i] for i in which]), yaw_rad=np.array([yaw[i] for i in which]))
    km, arm, kn = P.thrust_gain_n, P.arm_m, P.yaw_gain_nm
    a = np.array([[km, km, km, km], [0, km * arm, 0, -km * arm], [-km * arm, 0, km * arm, 0], [kn, -kn, kn, -kn]])
    hover = np.array([DUTY_MIN + np.linalg.solve(a, [m * G_MPS2, c[1] * m * G_MPS2, -c[0] * m * G_MPS2, 0.0])
                      for m, c in zip(quad.mass.mass_kg, quad.mass.com_m)])
    lifter = [k for k, i in enumerate(which) if i == 1]
    airborne = [k for k, i in enumerate(which) if i != 1]
    hover[lifter] += 0.005
    quad.x[airborne, MOTORS] = motor_input(hover[airborne])
    tilt = hover + np.array([0.0008, -0.0003, -0.0006, 0.0004])
    tilt[lifter] = DUTY_MIN
    states = []
    for k in range(400):
        quad.step(k * 5e-3, hover if k < 200 else tilt, substeps=5)
        if k in (199, 399):
            states.append(quad.x.copy())
    return quad, states[0], states[1]


def test_kernel_reproduces_the_reference():
    """The numba kernel gives the trajectory of the plant it replaced, for a fleet and for
    each vehicle alone, floor contact included; and the same ẋ."""
    quad, at_1s, at_2s = _reference_fleet([0, 1, 2])
    np.testing.assert_allclose(at_1s, REF_1S, rtol=0, atol=1e-10)
    np.testing.assert_allclose(at_2s, REF_2S, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(quad.landed, [False, True, False])
    for i in range(3):
        np.testing.assert_array_equal(_reference_fleet([i])[2][0], at_2s[i])
    x = REF_1S.copy()
    x[:, MOTORS] += 0.001
    duty = np.array([[0.08, 0.079, 0.081, 0.0785]] * 3)
    np.testing.assert_allclose(quad.derivative(0.37, x, duty), REF_DERIVATIVE, rtol=0, atol=1e-10)


# [position, velocity estimate, Euler angles, rates] of test_measurement_reproduces_the_reference
# after 300 samples, from the numpy sensors the kernel replaced.
REF_MEASUREMENT = np.array([
    [0.32849664875678175, -0.6008179889259542, 1.0816740640886573, 0.09569701790602148, -0.2163948906951314,
     0.05313569345065915, 0.6498420843784638, -0.40139176029705037, 0.4485771983712066, 0.3991518355583411,
     -0.2021545830671437, 0.10019634612719498],
    [1.0001730692872117, 0.49944236914657364, 0.0011350796024552768, 0.0049525031051509995,
     -0.010793535092807864, 0.0207538285802763, 0.0013942531337884573, -0.001487163462693414,
     0.001169152884276337, -0.0016271739871573105, -0.004422407422961999, 0.0015164852139951137],
])



def test_measurement_reproduces_the_reference():
    """Two vehicles (one with a payload) moving and turning at constant rates, lab noise
    over more than one block of draws: the kernel measures what the numpy sensors did."""
    quad = Quadrotors(2, payload=[PAYLOAD, Payload()], pos_enu_m=[(0.2, -0.3, 1.0), (1.0, 0.5, 0.0)],
                      yaw_rad=[0.3, -0.8])
    quad.x[:, 3:12] = [[0.1, -0.2, 0.05, 0.05, -0.1, 0.3, 0.4, -0.2, 0.1], [0.0] * 9]
    sensors = Sensors(2, LAB_NOISE, seed=5)
    for k in range(300):
        quad.x[:, POS] += 5e-3 * quad.x[:, VEL]
        quad.x[:, EULER] += 5e-3 * quad.x[:, RATES]
        m = sensors.measure(k * 5e-3, quad)
    got = np.concatenate([m.pos_enu_m, m.vel_enu_mps, m.euler_rad, m.rates_rps], axis=1)
    np.testing.assert_allclose(got, REF_MEASUREMENT, rtol=0, atol=1e-12)


def test_kernels_compile_once():
    """Whatever the callers pass (ints, lists, broadcastable or read-only duties, other
    state arrays, one vehicle or many), each kernel has a single compiled signature: the
    first-call compile time is paid once."""
    for n in (1, 3):
        quad = Quadrotors(n, pos_enu_m=(0.0, 0.0, 1.0), wrenches=[ConstantWrench((0.0, 0.1, 0.0))])
        sensors = Sensors(n, SensorNoise(position_m=1e-3))
        duty = np.broadcast_to(np.full(4, hover_duty(P.mass_kg)), (n, 4))
        quad.step(0, duty, dt=1, substeps=1)
        quad.step(0.0, [0.08] * 4, substeps=2)
        quad.x = np.asfortranarray(quad.x)
        quad.step(0.01, duty[:, ::-1], substeps=5)
        quad.derivative(0, quad.x.tolist(), [0.08, 0.08, 0.08, 0.08])
        for t in (0, 1, 1):
            sensors.measure(t, quad)
        controller = FlightController(n, "ismc")
        controller.update(0, sensors.measure(2, quad), Setpoint([0, 0, 1], 0, FLY))
        controller.update(1, sensors.measure(3, quad), Setpoint(np.zeros((n, 3)), np.zeros(n), np.full(n, FLY)))
    for kernel in (quadrotor._advance, quadrotor._derivative, quadrotor_sensors._measure, flight._update):
        assert len(kernel.signatures) == 1, kernel.signatures
