"""Qbot kinematics, the Rotate&Run family (Algs. 3.1, 3.2, 4.1, 5.1, Section 6.3.2), bumpers."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.spatial.distance import pdist, squareform

from mission.frames import wrap_pi
from mission.maths.linear_agents import Qbot, robot_axis
from sitl.robot import DiffDrive, separate, simulate
from sitl.rotate_run import (
    FirstOrderRotateRun,
    LqrRotateRun,
    RotateCompensateRun,
    RotateMoveStop,
    RotateRunConfig,
    SecondOrderRotateRun,
    aim,
    rotation_time_s,
)

D = 0.34
V_MAX = 0.5
CFG = RotateRunConfig()
DT = CFG.control_period_s
VBAR = CFG.rotate_speed_mps
EPS = CFG.heading_tol_rad
#: Body-frame bearing of the target, and the quadrant, Rd and Md Algorithm 3.1 gives it.
QUADRANTS = [(-40.0, 1, 1, 1), (55.0, 2, -1, 1), (130.0, 3, 1, -1), (-160.0, 4, -1, -1)]


def record(controller, pose, t0, t1, drive=DiffDrive(), contact=False):
    """Times of the commands, commands (T, 2, N), poses after each tick (T, N, 3)."""
    ticks = list(simulate(controller, pose, t0, t1, drive=drive, contact=contact))
    times = np.array([t.t_s for t in ticks]) - DT
    return times, np.array([t.command for t in ticks]), np.array([t.pose for t in ticks])


def bearing_pose(heading, bearing_deg, distance, origin=(0.3, -0.2)):
    """A pose with ``heading`` and the point ``distance`` away at ``bearing_deg`` in its body frame."""
    angle = heading + np.radians(bearing_deg)
    pose = np.array([[origin[0], origin[1], heading]])
    return pose, pose[:, :2] + distance * np.array([[np.cos(angle), np.sin(angle)]])


def cross(a, b):
    """The z component of a × b for plane vectors."""
    return a[0] * b[1] - a[1] * b[0]


def rotation_window(delta_theta):
    """Bounds on the measured ΔT: the robot stops turning within ε, a tick at a time."""
    formula = np.degrees(abs(delta_theta)) * np.pi * D / (360.0 * VBAR)  # the thesis's ΔT
    early = EPS * D / (2.0 * VBAR)
    return formula - early - 1e-9, formula - early + DT + 1e-9


# --- Kinematics ---------------------------------------------------------------------------


def test_straight_line_rotation_and_arc_against_closed_forms():
    drive = DiffDrive()
    theta0 = np.array([0.3, -1.2, 2.0])
    pose = np.column_stack([[0.0, 1.0, -1.0], [0.0, 2.0, 0.5], theta0])
    v_l, v_r = np.array([0.3, -0.2, 0.1]), np.array([0.3, 0.2, 0.4])
    t = 1.7
    end, _ = drive.step(pose, (v_l, v_r), t)
    # straight line
    np.testing.assert_allclose(end[0], [0.3 * t * np.cos(0.3), 0.3 * t * np.sin(0.3), 0.3], atol=1e-12)
    # rotation in place at 2 v̄ / d
    np.testing.assert_allclose(end[1, :2], pose[1, :2], atol=1e-12)
    assert end[1, 2] == pytest.approx(wrap_pi(-1.2 + 2 * 0.2 * t / D))
    # arc about the instantaneous centre
    v, w = 0.25, 0.3 / D
    radius = v / w
    centre = pose[2, :2] + radius * np.array([-np.sin(2.0), np.cos(2.0)])
    theta = 2.0 + w * t
    on_circle = centre + radius * np.array([np.sin(theta), -np.cos(theta)])
    np.testing.assert_allclose(end[2, :2], on_circle, atol=1e-12)
    assert end[2, 2] == pytest.approx(wrap_pi(theta))


def test_one_step_equals_many_and_a_single_robot_works():
    drive = DiffDrive()
    pose = np.array([[0.5, -0.5, 3.0]])
    big, _ = drive.step(pose, (np.array([0.1]), np.array([0.45])), 2.0)
    small = pose
    for _ in range(400):
        small, _ = drive.step(small, (np.array([0.1]), np.array([0.45])), 0.005)
    np.testing.assert_allclose(big, small, atol=1e-12)
    single, _ = drive.step(pose[0], (0.1, 0.45), 2.0)
    np.testing.assert_allclose(single, big[0], atol=1e-15)


def test_wheel_commands_are_clipped_and_heading_wraps():
    drive = DiffDrive()
    end, wheels = drive.step(np.zeros((1, 3)), (np.array([2.0]), np.array([-3.0])), 0.1)
    np.testing.assert_allclose(wheels, [[V_MAX], [-V_MAX]])
    assert end[0, 2] == pytest.approx(-2 * V_MAX * 0.1 / D)
    end, _ = drive.step(np.array([[0.0, 0.0, 3.1]]), (np.array([-0.5]), np.array([0.5])), 0.1)
    assert -np.pi <= end[0, 2] < np.pi


def test_wheel_lag_follows_a_first_order_response():
    tau, v = 0.15, 0.3
    drive = DiffDrive(wheel_lag_s=tau)
    pose, wheels = np.zeros((2, 3)), (np.zeros(2), np.zeros(2))
    command = (np.array([v, -v]), np.array([v, v]))
    for _ in range(50):
        pose, wheels = drive.step(pose, command, DT, wheels)
    t = 50 * DT
    np.testing.assert_allclose(wheels[0], np.array([v, -v]) * (1 - np.exp(-t / tau)), rtol=1e-12)
    travelled = v * (t - tau * (1 - np.exp(-t / tau)))
    assert pose[0, 0] == pytest.approx(travelled, rel=1e-12)
    assert pose[1, 2] == pytest.approx(2 * travelled / D, rel=1e-12)
    with pytest.raises(ValueError):
        DiffDrive(wheel_lag_s=-1.0)


def test_velocity_in_the_arena_frame():
    pose = np.array([[0.0, 0.0, np.pi / 2], [1.0, 1.0, np.pi]])
    vel = DiffDrive().velocity(pose, (np.array([0.2, 0.1]), np.array([0.4, 0.1])))
    np.testing.assert_allclose(vel, [[0.0, 0.3], [-0.1, 0.0]], atol=1e-15)


def test_rotation_time_is_the_thesis_formula():
    angle_deg = 73.0
    thesis = angle_deg * np.pi * D / (360.0 * VBAR)
    assert rotation_time_s(np.radians(angle_deg), VBAR) == pytest.approx(thesis)
    assert rotation_time_s(np.pi / 2, VBAR) == pytest.approx(Qbot().max_rotation_time_s(VBAR))
    # the kinematics turn 90° in exactly that time
    quarter = rotation_time_s(np.pi / 2, VBAR)
    end, _ = DiffDrive().step(np.zeros((1, 3)), (np.array([-VBAR]), np.array([VBAR])), quarter)
    assert end[0, 2] == pytest.approx(np.pi / 2)


# --- Quadrants -----------------------------------------------------------------------------


@pytest.mark.parametrize("heading", [0.0, 1.0, -2.5, np.pi / 2, -np.pi])
@pytest.mark.parametrize("bearing_deg, quadrant, rd, md", QUADRANTS)
def test_aim_quadrant_rd_md(heading, bearing_deg, quadrant, rd, md):
    pose, target = bearing_pose(heading, bearing_deg, 2.0)
    a = aim(pose, target - pose[:, :2])
    assert (a.quadrant[0], a.rd[0], a.md[0]) == (quadrant, rd, md)
    theta_t = heading + np.radians(bearing_deg)
    expected = theta_t if md == 1 else theta_t + np.pi
    assert wrap_pi(a.theta_d[0] - expected) == pytest.approx(0.0, abs=1e-12)
    assert -np.pi <= a.theta_d[0] < np.pi
    turn = wrap_pi(a.theta_d[0] - heading)
    assert abs(turn) <= np.pi / 2 and np.sign(turn) == -rd  # Rd = 1 is clockwise


def test_aim_on_the_axes_and_at_no_direction():
    pose = np.zeros((4, 3))
    a = aim(pose, np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]))
    np.testing.assert_array_equal(a.md, [1, -1, 1, 1])
    np.testing.assert_allclose(wrap_pi(a.theta_d - [0.0, 0.0, np.pi / 2, 0.0]), 0.0, atol=1e-12)
    assert (a.quadrant[3], a.rd[3]) == (0, 0)


@given(
    st.floats(-np.pi, np.pi),
    st.floats(-np.pi, np.pi),
    st.floats(1e-3, 10.0),
)
def test_aim_turns_at_most_90_degrees(heading, bearing, distance):
    direction = distance * np.array([[np.cos(bearing), np.sin(bearing)]])
    a = aim(np.array([[0.0, 0.0, heading]]), direction)
    turn = wrap_pi(a.theta_d[0] - heading)
    assert abs(turn) <= np.pi / 2 + 1e-12
    # the nose (Md = 1) or the tail (Md = −1) then points along the direction
    motion = a.md[0] * np.array([np.cos(a.theta_d[0]), np.sin(a.theta_d[0])])
    np.testing.assert_allclose(motion, direction[0] / distance, atol=1e-9)


# --- Algorithm 3.1 ------------------------------------------------------------------------


@pytest.mark.parametrize("heading", [0.4, -2.0])
@pytest.mark.parametrize("bearing_deg, quadrant, rd, md", QUADRANTS)
def test_first_order_step_by_step(heading, bearing_deg, quadrant, rd, md):
    period, distance = 5.0, 0.6
    pose, target = bearing_pose(heading, bearing_deg, distance)
    c = FirstOrderRotateRun(1)
    c.update(0.0, period, pose, target)
    assert (c.quadrant[0], c.rd[0], c.md[0]) == (quadrant, rd, md)
    times, cmds, poses = record(c, pose, 0.0, period + 1.0)
    rotating = np.abs(cmds[:, 0, 0] - cmds[:, 1, 0]) > 0
    n_rot = int(rotating.sum())
    # Rd = 1: v_l = v̄, v_r = −v̄ (clockwise), for the first n_rot ticks and no others
    assert rotating[:n_rot].all()
    np.testing.assert_allclose(cmds[:n_rot, :, 0], np.tile([rd * VBAR, -rd * VBAR], (n_rot, 1)))
    turned = wrap_pi(poses[n_rot - 1, 0, 2] - heading)
    delta = wrap_pi(c.theta_d[0] - heading)
    assert abs(turned) <= np.pi / 2 and abs(wrap_pi(c.theta_d[0] - poses[n_rot - 1, 0, 2])) <= EPS
    low, high = rotation_window(delta)
    assert low <= c.rotation_time_s[0] <= high
    assert c.rotation_time_s[0] == pytest.approx(n_rot * DT)
    # then Md · v_i with v_i = ‖u_i‖ = ‖x̂ − x‖ / (t_{k+1} − t_k), until t_{k+1}, then nothing
    running = (times >= c.rotation_time_s[0] - 1e-9) & (times < period)
    np.testing.assert_allclose(cmds[running, :, 0], md * distance / period)
    np.testing.assert_allclose(cmds[times >= period], 0.0)
    # on the segment towards x̂_i(t_{k+1}) at λ_i ∈ (0, 1], λ_i ≈ 1 − ΔT/(t_{k+1} − t_k)
    end = poses[np.searchsorted(times, period) - 1, 0, :2]
    along = target[0] - pose[0, :2]
    lam = (end - pose[0, :2]) @ along / distance**2
    assert 0.0 < lam <= 1.0
    ideal = 1.0 - c.rotation_time_s[0] / period
    assert ideal * np.cos(EPS) - 1e-9 <= lam <= ideal + 1e-9
    lateral = abs(cross(along / distance, end - pose[0, :2]))
    assert lateral <= ideal * distance * np.sin(EPS) + 1e-9


def test_first_order_speed_is_clipped_and_stops_at_the_target():
    pose = np.array([[0.0, 0.0, 0.0], [0.0, 3.0, 0.0]])
    target = np.array([[10.0, 0.0], [0.3, 3.0]])  # ‖u‖ = 2 m/s, and 0.06 m/s
    c = FirstOrderRotateRun(2)
    c.update(0.0, 5.0, pose, target)
    times, cmds, poses = record(c, pose, 0.0, 5.0)
    np.testing.assert_allclose(cmds[:, 0, :], [[V_MAX, 0.06]] * len(times))
    np.testing.assert_allclose(poses[-1, 0, 0], V_MAX * 5.0)
    # no rotation: λ = 1 exactly, and no further (the last tick's speed is cut)
    np.testing.assert_allclose(poses[-1, 1, :2], target[1], atol=1e-9)


def test_target_at_the_robot_means_no_motion():
    pose = np.array([[1.0, 2.0, 0.5]])
    c = FirstOrderRotateRun(1)
    c.update(0.0, 2.0, pose, pose[:, :2])
    _, cmds, poses = record(c, pose, 0.0, 2.0)
    np.testing.assert_allclose(cmds, 0.0)
    assert c.rotation_time_s[0] == 0.0
    # before any update a robot stands still
    assert np.all(np.asarray(RotateMoveStop(2).wheels(0.0, np.zeros((2, 3)))) == 0.0)


# --- Algorithm 3.2 ------------------------------------------------------------------------


@pytest.mark.parametrize("bearing_deg, quadrant, rd, md", QUADRANTS)
@pytest.mark.parametrize("speed", [0.15, 0.9])
def test_second_order_runs_along_v_hat(bearing_deg, quadrant, rd, md, speed):
    period = 4.0
    pose, point = bearing_pose(1.1, bearing_deg, speed)
    v_hat = point - pose[:, :2]  # the quadrant of x_i(t_k) + v̂_i(t_{k+1})
    c = SecondOrderRotateRun(1)
    c.update(0.0, period, pose, v_hat)
    assert (c.quadrant[0], c.rd[0], c.md[0]) == (quadrant, rd, md)
    times, cmds, poses = record(c, pose, 0.0, period)
    run = min(speed, V_MAX)
    running = times >= c.rotation_time_s[0] - 1e-9
    np.testing.assert_allclose(cmds[running, :, 0], md * run)
    moved = poses[-1, 0, :2] - pose[0, :2]
    assert np.linalg.norm(moved) == pytest.approx(run * (period - c.rotation_time_s[0]))
    assert np.arccos(np.clip(moved @ v_hat[0] / (np.linalg.norm(moved) * speed), -1, 1)) <= EPS + 1e-9
    low, high = rotation_window(wrap_pi(c.theta_d[0] - 1.1))
    assert low <= c.rotation_time_s[0] <= high


# --- Algorithm 4.1 ------------------------------------------------------------------------


@pytest.mark.parametrize("alpha", [1.0, 2.5])
@pytest.mark.parametrize("bearing_deg", [70.0, -110.0])
def test_compensation_recovers_the_distance_lost_while_rotating(alpha, bearing_deg):
    speed = 0.12
    pose, point = bearing_pose(0.0, bearing_deg, 1.0)
    u = speed * (point - pose[:, :2])
    c = RotateCompensateRun(1, alpha=alpha)
    t_a = 1.0
    c.update(t_a, pose, u)
    times, cmds, poses = record(c, pose, t_a, t_a + 12.0)
    dT = c.rotation_time_s[0]
    low, high = rotation_window(wrap_pi(c.theta_d[0]))
    assert low <= dT <= high
    md = c.md[0]
    window = (times >= t_a + dT - 1e-9) & (times < t_a + dT + alpha * dT - 1e-9)
    np.testing.assert_allclose(cmds[window, :, 0], md * speed * (1 + 1 / alpha))
    after = times >= t_a + dT + alpha * dT + DT
    np.testing.assert_allclose(cmds[after, :, 0], md * speed)
    assert c.compensation_shortfall_m()[0] == 0.0
    # from the end of the window on, the robot is where the integrator (4.1) would be
    for t in (t_a + dT + alpha * dT + DT, t_a + 12.0):
        k = np.searchsorted(times, t - DT - 1e-9)
        ideal = pose[0, :2] + u[0] * (times[k] + DT - t_a)
        slack = speed * DT / alpha + speed * (times[k] + DT - t_a) * np.sin(EPS)
        assert np.linalg.norm(poses[k, 0, :2] - ideal) <= slack + 1e-9


def test_compensation_clipped_at_v_max_loses_the_documented_distance():
    alpha, speed = 1.0, 0.4  # v_i (1 + 1/α) = 0.8 m/s
    pose, point = bearing_pose(0.0, 80.0, 1.0)
    u = speed * (point - pose[:, :2])
    c = RotateCompensateRun(1, alpha=alpha)
    c.update(0.0, pose, u)
    times, cmds, poses = record(c, pose, 0.0, 4.0)
    assert np.abs(cmds).max() <= V_MAX
    dT = c.rotation_time_s[0]
    shortfall = c.compensation_shortfall_m()[0]
    assert shortfall == pytest.approx(dT * ((1 + alpha) * speed - alpha * V_MAX))
    k = np.searchsorted(times, dT * (1 + alpha) - 1e-9)  # the tick that starts after the window
    moved = np.linalg.norm(poses[k - 1, 0, :2] - pose[0, :2])
    assert speed * (1 + alpha) * dT - moved == pytest.approx(shortfall, abs=speed * DT)


def test_compensate_updates_only_the_robots_selected():
    pose = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    c = RotateCompensateRun(2)
    c.update(0.0, pose, np.array([[0.1, 0.1], [0.0, 0.1]]))
    before = c.theta_d.copy()
    c.update(1.0, pose, np.array([[9.0, 9.0], [-0.1, 0.0]]), which=np.array([False, True]))
    assert c.theta_d[0] == before[0] and c.updated_at[0] == 0.0
    assert c.updated_at[1] == 1.0 and c.md[1] == -1
    with pytest.raises(ValueError):
        RotateCompensateRun(1, alpha=0.0)


# --- Algorithm 5.1 ------------------------------------------------------------------------


def test_robot_lqr_gain_in_closed_form():
    # Q_1 = diag{1, 0}, R_1 = 1: P_1 = [[√2, 1], [1, √2]], K = [1, √2]
    np.testing.assert_allclose(robot_axis().k, [[1.0, np.sqrt(2.0)]], atol=1e-9)


@pytest.mark.parametrize("velocity", [None, np.array([[0.2, -0.1]])])
def test_lqr_segment_end_integrates_5_8(velocity):
    period = 5.0
    pose = np.array([[0.2, -0.4, 2.5]])
    target = np.array([[1.0, 0.3]])
    c = LqrRotateRun(1)
    c.update(0.0, period, pose, target, velocity)
    model = robot_axis()
    bk = model.b @ model.k
    v0 = np.zeros(2) if velocity is None else velocity[0]

    def rhs(_t, s):  # (5.8) for both axes, s = [x, v_x, y, v_y]
        x, y = s[:2], s[2:]
        a = model.closed_loop
        return np.concatenate([a @ x + bk @ [target[0, 0], 0.0], a @ y + bk @ [target[0, 1], 0.0]])

    sol = solve_ivp(rhs, (0.0, period), [pose[0, 0], v0[0], pose[0, 1], v0[1]], rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(c.segment_end()[0], sol.y[[0, 2], -1], atol=1e-8)


@pytest.mark.parametrize("bearing_deg, quadrant, rd, md", QUADRANTS)
@pytest.mark.parametrize("distance", [0.5, 3.0])
def test_lqr_rotate_run_step_by_step(bearing_deg, quadrant, rd, md, distance):
    period = 5.0
    pose, target = bearing_pose(-0.7, bearing_deg, distance)
    c = LqrRotateRun(1)
    c.update(0.0, period, pose, target)
    # from rest the model moves on the line towards x̄, so its endpoint is there too
    assert (c.quadrant[0], c.rd[0], c.md[0]) == (quadrant, rd, md)
    times, cmds, poses = record(c, pose, 0.0, period + 0.5)
    dT = c.rotation_time_s[0]
    a_hat = robot_axis().closed_loop
    error0 = np.stack([pose[0, :2] - target[0], np.zeros(2)])  # rows: position, velocity; columns: x, y

    def profile(t):
        vel = (expm(a_hat * t) @ error0)[1]
        return min(np.linalg.norm(vel), V_MAX)

    running = np.flatnonzero((times >= dT - 1e-9) & (times < period) & (np.abs(cmds[:, 0, 0]) > 0))
    assert len(running) > 10
    for k in running[:-1]:  # the last tick's speed is cut to stop at the segment's end
        assert cmds[k, 0, 0] == pytest.approx(md * profile(times[k]), abs=1e-12)
        assert cmds[k, 1, 0] == cmds[k, 0, 0]
    np.testing.assert_allclose(cmds[times >= period], 0.0)
    # ρ_i of (5.22): on the segment towards x̄_i, as far as the model's endpoint at most
    end = poses[np.searchsorted(times, period) - 1, 0, :2]
    along = target[0] - pose[0, :2]
    rho = (end - pose[0, :2]) @ along / distance**2
    reach = np.linalg.norm(c.segment_end()[0] - pose[0, :2]) / distance
    assert 0.0 < rho <= reach + 1e-9 and reach <= 1.0 + np.exp(-np.pi)  # ζ = 1/√2 overshoots ≤ 4.3 %
    assert abs(cross(along / distance, end - pose[0, :2])) <= distance * np.sin(EPS) + 1e-9


# --- Section 6.3.2 ----------------------------------------------------------------------------


@pytest.mark.parametrize("bearing_deg, quadrant, rd, md", QUADRANTS)
def test_rotate_move_stop_stops_at_the_target_and_waits(bearing_deg, quadrant, rd, md):
    distance = 1.2
    pose, target = bearing_pose(2.2, bearing_deg, distance)
    c = RotateMoveStop(1)
    c.update(0.0, pose, target)
    assert (c.quadrant[0], c.rd[0], c.md[0]) == (quadrant, rd, md)
    times, cmds, poses = record(c, pose, 0.0, 15.0)
    moving = np.flatnonzero((cmds[:, 0, 0] == cmds[:, 1, 0]) & (cmds[:, 0, 0] != 0))
    np.testing.assert_allclose(cmds[moving[:-1], :, 0], md * VBAR)  # at the same v̄ it turns with
    assert c.done[0]
    stopped = times > times[moving[-1]]
    np.testing.assert_allclose(cmds[stopped], 0.0)
    np.testing.assert_allclose(poses[stopped, 0], np.tile(poses[-1, 0], (stopped.sum(), 1)))
    miss = np.linalg.norm(poses[-1, 0, :2] - target[0])
    assert miss <= distance * np.sin(EPS) + CFG.arrive_tol_m
    # it got there in about Tr_i + ‖x̄ − x‖ / v̄ (Section 6.3.2)
    expected = c.rotation_time_s[0] + distance / VBAR
    assert times[moving[-1]] == pytest.approx(expected, abs=0.01 * distance / VBAR)


# --- Every scheme: wheel limits, at most 90°, nose or tail ------------------------------------


def _feed(kind, c, pose, offset, period):
    target = pose[:, :2] + offset
    if kind is FirstOrderRotateRun or kind is LqrRotateRun:
        c.update(0.0, period, pose, target)
    elif kind is SecondOrderRotateRun:
        c.update(0.0, period, pose, offset / period)
    elif kind is RotateCompensateRun:
        c.update(0.0, pose, offset / period)
    else:
        c.update(0.0, pose, target)


SCHEMES = [FirstOrderRotateRun, SecondOrderRotateRun, RotateCompensateRun, LqrRotateRun, RotateMoveStop]
HEADINGS = st.floats(-np.pi, np.pi, exclude_max=True)
POSES = st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2), HEADINGS), min_size=4, max_size=4)
OFFSETS = st.lists(st.tuples(st.floats(0.0, 4.0), st.floats(-np.pi, np.pi)), min_size=4, max_size=4)


@example(FirstOrderRotateRun, [(0, 0, 0), (0, 0, -2.125), (0, 0, 0), (0, 0, 0)],  # a turn of 89.5°
         [(0, 0), (1.0, -0.5625), (0, 0), (0, 0)], 0.5, 0.03125, 1.0, 0.0)
@example(FirstOrderRotateRun, [(0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, -2.25)],  # a target 5e-324 m away
         [(0, 0), (0, 0), (0, 0), (5e-324, 2.5)], 0.5, 0.125, 1.0, 0.0)
@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from(SCHEMES),
    POSES,
    OFFSETS,
    st.floats(0.05, V_MAX),
    st.floats(np.radians(1.7), np.radians(10.0)),
    st.floats(0.5, 3.0),
    st.sampled_from([0.0, 0.08]),
)
def test_wheel_limits_and_rotation_bound_hold(kind, poses, offsets, vbar, eps, period, lag):
    config = RotateRunConfig(rotate_speed_mps=vbar, heading_tol_rad=eps)
    pose = np.array(poses)
    offset = np.array([[r * np.cos(a), r * np.sin(a)] for r, a in offsets])
    c = kind(4, config=config)
    _feed(kind, c, pose, offset, period)
    assert np.all(np.abs(wrap_pi(c.theta_d - pose[:, 2])) <= np.pi / 2 + 1e-12)
    # nose (Md = 1) or tail (Md = −1) along the direction of travel
    motion = c.md[:, None] * np.column_stack([np.cos(c.theta_d), np.sin(c.theta_d)])
    moving = np.linalg.norm(c.direction, axis=1) > 0
    np.testing.assert_allclose(motion[moving], c.direction[moving], atol=1e-9)
    ticks = list(simulate(c, pose, 0.0, period + 0.5, drive=DiffDrive(wheel_lag_s=lag), contact=False))
    commands = np.array([t.command for t in ticks])
    wheels = np.array([t.wheels for t in ticks])
    assert np.abs(commands).max() <= V_MAX + 1e-12 and np.abs(wheels).max() <= V_MAX + 1e-12
    if lag == 0.0:
        headings = np.array([pose[:, 2]] + [t.pose[:, 2] for t in ticks])
        turned = np.abs(wrap_pi(np.diff(headings, axis=0))).sum(axis=0)
        # the plan turns ≤ π/2; the last tick may carry it past θ_d, by at most ε (the turn
        # stops once |θ − θ_d| ≤ ε, and a tick turns ≤ 2ε)
        assert np.all(turned <= np.pi / 2 + eps + 1e-9)


def test_config_is_checked():
    with pytest.raises(ValueError):
        RotateRunConfig(rotate_speed_mps=0.6)
    with pytest.raises(ValueError):
        RotateRunConfig(heading_tol_rad=np.radians(0.5))  # 0.67° per half tick at v̄ = 0.2 m/s
    with pytest.raises(ValueError):
        RotateRunConfig(control_period_s=0.0)


def test_sign_of_the_error_turns_back_after_an_overshoot():
    c = RotateMoveStop(1)
    pose = np.array([[0.0, 0.0, 0.0]])
    c.update(0.0, pose, np.array([[0.0, 1.0]]))  # Rd = −1: anticlockwise to +90°
    assert c.rd[0] == -1
    v_l, v_r = c.wheels(0.1, np.array([[0.0, 0.0, np.radians(95.0)]]))  # overshot by 5°
    assert (v_l[0], v_r[0]) == (VBAR, -VBAR)  # clockwise, back towards +90°


# --- Bumpers ---------------------------------------------------------------------------------


class Constant:
    """A controller holding fixed wheel commands."""

    config = CFG

    def __init__(self, v_l, v_r):
        self.command = (np.asarray(v_l, dtype=float), np.asarray(v_r, dtype=float))

    def wheels(self, t_s, pose):
        return self.command


def min_gap(positions):
    d = squareform(pdist(positions))
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1) - D


def test_two_robots_driven_into_each_other_stay_apart():
    pose = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, np.pi]])
    ticks = list(simulate(Constant([0.4, 0.3], [0.4, 0.3]), pose, 0.0, 5.0))
    gaps = np.array([np.linalg.norm(t.pose[0, :2] - t.pose[1, :2]) for t in ticks]) - D
    assert gaps.min() >= -1e-5
    assert gaps[-1] == pytest.approx(0.0, abs=1e-5)  # still pressed together
    # after contact at (1 − d)/0.7 s the faster one pushes both at (0.4 − 0.3)/2 m/s
    contact = (1.0 - D) / 0.7
    assert ticks[-1].pose[0, 0] == pytest.approx(0.4 * contact + 0.05 * (5.0 - contact), abs=0.4 * DT)
    np.testing.assert_allclose(ticks[-1].pose[:, 2], [0.0, -np.pi])  # headings kept


def test_a_pushed_robot_moves_and_keeps_its_heading():
    pose = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 1.0]])
    ticks = list(simulate(Constant([0.3, 0.0], [0.3, 0.0]), pose, 0.0, 3.0))
    end = ticks[-1].pose
    assert end[1, 0] > 0.5 + 0.3
    assert end[1, 2] == 1.0 and end[1, 1] == pytest.approx(0.0, abs=1e-12)
    assert np.linalg.norm(end[0, :2] - end[1, :2]) >= D - 1e-5


def test_separate_handles_coincident_centres_and_leaves_its_input():
    positions = np.zeros((3, 2))
    out = separate(positions)
    assert np.all(positions == 0.0)
    assert min_gap(out).min() >= -1e-5
    np.testing.assert_allclose(out[:, 1], 0.0)
    np.testing.assert_allclose(separate(np.array([[0.0, 0.0], [1.0, 0.0]])), [[0.0, 0.0], [1.0, 0.0]])


@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.sampled_from([0.34, 0.7])), min_size=2, max_size=12))
@example([(0.0, 0.0, 0.34), (0.0, 2.225073858507e-311, 0.34)])  # a subnormal apart: once pushed by inf
def test_discs_of_two_sizes_end_apart_by_their_mean_diameter(discs):
    """Robots and a quadrotor's cage on the floor: every pair ends at least (d_i + d_j) / 2 apart."""
    xy, sizes = np.array([d[:2] for d in discs]), np.array([d[2] for d in discs])
    out = separate(xy, sizes)
    gaps = np.linalg.norm(out[:, None] - out[None], axis=-1) - 0.5 * (sizes[:, None] + sizes[None])
    assert gaps[np.triu_indices(len(xy), 1)].min() >= -1e-4


@pytest.mark.parametrize("n", [6, 30])
def test_a_crowd_driving_to_one_point_ends_touching_without_overlap(n):
    rng = np.random.default_rng(n)
    angle, radius = rng.uniform(-np.pi, np.pi, n), rng.uniform(1.0, 2.0, n) * np.sqrt(n / 6)
    pose = np.column_stack([radius * np.cos(angle), radius * np.sin(angle), rng.uniform(-np.pi, np.pi, n)])
    pose[:, :2] = separate(pose[:, :2])
    c = RotateMoveStop(n)
    worst = np.inf
    for k in range(6):  # the target is refreshed every 5 s, as a dwell-time protocol would
        c.update(5.0 * k, pose, np.zeros((n, 2)))
        for tick in simulate(c, pose, 5.0 * k, 5.0 * (k + 1)):
            worst = min(worst, min_gap(tick.pose[:, :2]).min())
        pose = tick.pose
    assert worst >= -2e-5
    gaps = min_gap(pose[:, :2])
    assert gaps.min() >= -2e-5 and gaps.max() <= 0.05  # every robot's edge touches another's
