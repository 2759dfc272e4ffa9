"""The agents' linear models along one ground axis and their LQR laws (Sections 5.3, 5.4).

These are the models the consensus analysis of Chapter 5 is built on (5.17): the
ground robot as a double integrator (5.6), the Qball-X4 along x and y as the
five-state chain position → velocity → attitude → attitude rate → actuator (5.15).
The vehicles themselves (nonlinear dynamics, Rotate&Run) live in ``sitl``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from mission.vocabulary import Kind

G_MPS2 = 9.81


@dataclass(frozen=True)
class QballX4:
    """Qball-X4 parameters (Sections 5.7, 6.4.1): SI units."""

    mass_kg: float = 1.4
    arm_m: float = 0.2  #: l, actuator to centre of mass
    ixx_kgm2: float = 0.03
    iyy_kgm2: float = 0.03
    izz_kgm2: float = 0.04
    thrust_gain_n: float = 120.0  #: K_m (5.12)
    yaw_gain_nm: float = 4.0  #: K_n (5.13)
    actuator_bandwidth_rps: float = 15.0  #: ω (5.12)
    #: the carbon-fibre cage round the crossbeam and its 10-inch propellers (Section 2.1),
    #: as a disc on the floor. The thesis gives no size: ours is 2 (l + 0.127 m), the
    #: propellers' reach, with a few centimetres of cage
    cage_diameter_m: float = 0.7
    #: air drag force per m/s of velocity, N·s/m; the thesis's model has none (its indoor
    #: speeds are small), an airframe flown at PX4's speeds has PX4's SIH's (SIH_KDV)
    linear_drag_kg_per_s: float = 0.0


@dataclass(frozen=True)
class Qbot:
    """Qbot ground robot (Sections 2.3, 3.5): a 0.34 m disc, wheels |v| ≤ 0.5 m/s."""

    diameter_m: float = 0.34
    max_wheel_speed_mps: float = 0.5

    def max_rotation_time_s(self, rotate_speed_mps: float) -> float:
        """Time to turn in place by 90°, the most Rotate&Run ever turns.

        The wheels travel a quarter of the circle of diameter d: π d / (4 v̄). (The thesis
        writes this time as π / (2 v̄) in (5.30)–(5.32), leaving out the radius.)
        """
        return np.pi * self.diameter_m / (4.0 * rotate_speed_mps)

    def rotate_speed_to_turn_within(self, window_s: float) -> float:
        """The wheel speed v̄ at which a 90° turn in place takes ``window_s``: π d / (4 T)."""
        return float(np.pi * self.diameter_m / (4.0 * window_s))


@dataclass(frozen=True)
class AxisModel:
    """One axis of one agent: Ẋ = A X + B u with u = −K (X − X̄) (5.19).

    The first state is the position along the axis.
    """

    a: np.ndarray
    b: np.ndarray
    k: np.ndarray

    @property
    def closed_loop(self) -> np.ndarray:
        """Â = A − B R⁻¹ Bᵀ P = A − B K (5.20)."""
        closed: np.ndarray = self.a - self.b @ self.k
        return closed

    @property
    def order(self) -> int:
        """m_i, the number of states."""
        order: int = self.a.shape[0]
        return order


#: LQR weights. The thesis gives Q_1 = diag{1, 0}, R_1 = 1 for the robot (5.7) (printed
#: with four entries for a two-state model) and leaves the quadrotor's "proper Q, R"
#: open: the quadrotor's are those of the inner–outer loop it flies (below).
ROBOT_Q = np.diag([1.0, 0.0])
ROBOT_R = np.array([[1.0]])

#: The quadrotor's outer loop [x − x_d, ẋ] → θ_d (Section 5.3.2, Fig. 5.2): a 1.08 m step
#: asks for θ_d = 0.27 rad, inside the flight controller's tilt limit; poles
#: −1.41 ± 0.69j rad/s, a 1 m move across the 3 m arena settles in about 3 s.
OUTER_Q = np.diag([1.0, 0.5])
OUTER_R = np.array([[16.0]])
#: Its inner loop [θ − θ_d, θ̇, p] → u_θ, Bryson's rule: 0.05 rad of attitude error is
#: worth a pair differential of 0.01 (a fifth of the motors' range); poles −9.1 ± 12.7j,
#: −19.6 rad/s, about ten times the outer loop's.
INNER_Q = np.diag([400.0, 0.0, 0.0])
INNER_R = np.array([[1e4]])


def lqr_gain(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The LQR gain K = R⁻¹ Bᵀ P of ẋ = A x + B u, P the stabilising solution of the
    continuous Riccati equation (scipy's solver: the same K as ``control.lqr``, without
    loading python-control's ≈ 100 MB into every vehicle process)."""
    from scipy.linalg import solve_continuous_are

    a, b = np.asarray(a, float), np.asarray(b, float)
    q, r = np.atleast_2d(np.asarray(q, float)), np.atleast_2d(np.asarray(r, float))
    p = solve_continuous_are(a, b, q, r)
    return np.linalg.solve(r, b.T @ p)


def _lqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> AxisModel:
    return AxisModel(a=a, b=b, k=lqr_gain(a, b, q, r))


@cache
def robot_axis() -> AxisModel:
    """The robot along x or y: A_1 = [[0, 1], [0, 0]], B_1 = [0, 1]ᵀ (5.6) under LQR (5.7)."""
    return _lqr(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), ROBOT_Q, ROBOT_R)


def cascade_gains(a: np.ndarray, b: np.ndarray, outer_q: np.ndarray, outer_r: np.ndarray,
                  inner_q: np.ndarray, inner_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K_o (2,) and K_i (3,) of the inner–outer LQR (5.14) on the five-state chain (``a``,
    ``b``) of (5.15): LQR on [x, ẋ] with input θ (B_x = A[:2, 2]) gives θ_d = −K_o [x − x_d, ẋ],
    LQR on [θ, θ̇, p] with input u gives u = −K_i [θ − θ_d, θ̇, p]."""
    outer = lqr_gain(a[:2, :2], a[:2, 2:3], outer_q, outer_r)
    inner = lqr_gain(a[2:, 2:], b[2:], inner_q, inner_r)
    return np.asarray(outer, float).ravel(), np.asarray(inner, float).ravel()


def error_coordinates(outer: np.ndarray) -> np.ndarray:
    """T (5, 5) with X_e = T (X − [x_d, 0, 0, 0, 0]), X_e = X − [x_d, 0, θ_d, 0, 0] of (6.2):
    θ − θ_d = θ + K_o [x − x_d, ẋ] while θ_d = −K_o [x − x_d, ẋ] is within its limit. A gain
    on X_e is the gain g T on X − x_d."""
    t = np.eye(5)
    t[2, :2] = np.asarray(outer, float).ravel()
    return t


def cascade_feedback(outer: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """F (1, 5) with u = −F (X − [x_d, 0, 0, 0, 0]): the cascade u = −K_i [θ − θ_d, θ̇, p] as
    one state feedback, while θ_d is within its limit."""
    feedback: np.ndarray = (np.concatenate([[0.0, 0.0], np.asarray(inner, float)]) @ error_coordinates(outer))[None, :]
    return feedback


def ismc_nominal_gain(a: np.ndarray, b: np.ndarray, outer: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """F (5,) of the ISMC's nominal law u_o = −F X_e (6.3), with x_d in the inner loop as in
    Fig. 6.1: X_e = X − [x_d, 0, θ_d, 0, 0] (6.2), θ_d = −K_o [x − x_d, ẋ] from the outer loop.

    The thesis asks for "the LQR method for the nominal system (A_X, B_X)" and gives no
    weights. X_e is a linear change of the coordinates E = X − [x_d, 0, 0, 0, 0]:
    X_e = T E (:func:`error_coordinates`), so Ẋ_e = T A T⁻¹ X_e + T B u with T B = B. F is
    the LQR of that system with the weights ``q`` (on x − x_d, ẋ, θ − θ_d, θ̇, p) and ``r``:
    with the cascade's own weights, diag(OUTER_Q, INNER_Q) and INNER_R, the nominal loop
    weighs what the cascade weighs, and it is stable by construction. (The other reading,
    F = LQR(A, B) applied to X_e, adds θ_d's position feedback to an F that already has its
    own, and its slowest pole is −0.99 rad/s against the cascade's −1.72.)"""
    t = error_coordinates(outer)
    return lqr_gain(t @ a @ np.linalg.inv(t), t @ b, q, r).ravel()


@cache
def quad_axis(axis: str, params: QballX4 = QballX4()) -> AxisModel:
    """The Qball-X4 along ``x`` (A_2) or ``y`` (Ā_2) of (5.15) under the inner–outer LQR its
    flight controller flies (``sitl.flight``, Fig. 5.2), as the state feedback K of (5.19):
    K = F of :func:`cascade_feedback` with the default :data:`OUTER_Q`, :data:`OUTER_R`,
    :data:`INNER_Q`, :data:`INNER_R`. So Â = A − B K of (5.20), and the dwell bound (5.32)
    on it, are the loop that flies, linearised about hover with θ_d inside its limit.

    X = [position, velocity, attitude (pitch θ for x, roll φ for y), its rate, actuator
    state]; ẍ = g θ and ÿ = −g φ (5.11); B_2 = [0, 0, 0, 0, ω]ᵀ.
    """
    if axis not in ("x", "y"):
        raise ValueError("axis is 'x' or 'y'")
    sign, inertia = (1.0, params.iyy_kgm2) if axis == "x" else (-1.0, params.ixx_kgm2)
    w = params.actuator_bandwidth_rps
    a = np.zeros((5, 5))
    a[0, 1] = 1.0
    a[1, 2] = sign * G_MPS2
    a[2, 3] = 1.0
    a[3, 4] = 2.0 * params.thrust_gain_n * params.arm_m / inertia
    a[4, 4] = -w
    b = np.array([[0.0], [0.0], [0.0], [0.0], [w]])
    return AxisModel(a=a, b=b, k=cascade_feedback(*cascade_gains(a, b, OUTER_Q, OUTER_R, INNER_Q, INNER_R)))


def axis_models(kind: str) -> tuple[AxisModel, AxisModel]:
    """The (x, y) axis models of an agent of ``kind`` (``rover`` or ``quad``)."""
    if kind == Kind.ROVER:
        return robot_axis(), robot_axis()
    if kind == Kind.QUAD:
        return quad_axis("x"), quad_axis("y")
    raise ValueError(f"unknown agent kind {kind!r}")
