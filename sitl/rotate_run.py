"""The Rotate&Run family, the Qbot's controllers: Algorithms 3.1, 3.2, 4.1, 5.1 and
Chapter 6's rotate–move–stop, on the shared core :class:`RotateRun`.

The controllers execute targets that the protocols of :mod:`mission` compute; they do not
compute consensus. Each is fed at its update instant (``update``) and then asked for the
wheel commands (:data:`sitl.robot.Wheels`) at every control tick (``wheels(t, pose)``),
poses batched as :mod:`sitl.robot`'s. All five turn in place at wheel speed v̄ until the
nose or the tail is within ε of the goal heading, then run straight.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mission.frames import wrap_pi
from mission.maths.linear_agents import AxisModel, Qbot, robot_axis
from sitl.robot import Wheels


def rotation_time_s(
    angle_rad: np.ndarray | float, rotate_speed_mps: float, robot: Qbot = Qbot()
) -> np.ndarray:
    """ΔT = |θ_i − θ_id| π d / (360 v̄), angles in degrees (proof of Theorem 3.1).

    In radians |Δθ| d / (2 v̄): the wheels, a wheel base d apart, turn the robot at
    2 v̄ / d rad/s.
    """
    return np.abs(angle_rad) * robot.diameter_m / (2.0 * rotate_speed_mps)


# --- Nose or tail: the quadrants of Algorithms 3.1, 3.2, 4.1 and 5.1 -------------------


@dataclass(frozen=True)
class Aim:
    """Which way to turn and to drive, per robot (Algorithm 3.1, steps 3–13)."""

    theta_d: np.ndarray  #: θ_id(t_k), rad in [−π, π)
    rd: np.ndarray  #: Rd: 1 clockwise, −1 anticlockwise, 0 for no direction
    md: np.ndarray  #: Md: 1 nose first (forward), −1 tail first (backward)
    quadrant: np.ndarray  #: 1–4 of the body frame (x', y'), 0 for no direction


def unit_directions(direction: np.ndarray) -> np.ndarray:
    """``direction`` (…, 2) scaled to unit length; zero stays zero. Divided by its larger
    component first, so that a vector of subnormal components (a target 1e-320 m away)
    keeps its angle instead of underflowing in the products."""
    direction = np.asarray(direction, dtype=float)
    scale = np.abs(direction).max(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        scaled = np.where(scale > 0.0, direction / scale, 0.0)
        norm = np.hypot(scaled[..., :1], scaled[..., 1:])
        return np.where(norm > 0.0, scaled / norm, 0.0)


def aim(pose: np.ndarray, direction: np.ndarray) -> Aim:
    """Nose or tail towards ``direction`` (N, 2), turning at most 90°.

    The body axes split the plane into Quadrant I (+, −), II (+, +), III (−, +) and
    IV (−, −) of (x', y'). I: Rd = 1, Md = 1; II: Rd = −1, Md = 1; III: Rd = 1, Md = −1,
    θ_id = θ_iT ± 180°; IV: Rd = −1, Md = −1, θ_id = θ_iT ± 180° (Algorithm 3.1). On the
    axes, which the thesis leaves open: x' = 0 counts as in front (nose first, a 90°
    turn either way) and y' = 0 as on the left (no turn is needed there). A zero
    direction keeps the heading (quadrant 0, Rd = 0, Md = 1).
    """
    pose = np.asarray(pose, dtype=float)
    direction = unit_directions(direction)
    theta = pose[..., 2]
    dx, dy = direction[..., 0], direction[..., 1]
    ahead = np.cos(theta) * dx + np.sin(theta) * dy
    left = -np.sin(theta) * dx + np.cos(theta) * dy
    none = (dx == 0.0) & (dy == 0.0)
    quadrant = np.where(ahead >= 0.0, np.where(left < 0.0, 1, 2), np.where(left >= 0.0, 3, 4))
    quadrant = np.where(none, 0, quadrant)
    md = np.where(quadrant >= 3, -1, 1)
    rd = np.where(none, 0, np.where(quadrant % 2 == 1, 1, -1))
    theta_t = np.arctan2(dy, dx)
    theta_d = np.where(none, theta, np.where(md == 1, wrap_pi(theta_t), wrap_pi(theta_t + np.pi)))
    return Aim(theta_d=theta_d, rd=rd, md=md, quadrant=quadrant)


# --- The shared rotate-then-run core ---------------------------------------------------


@dataclass(frozen=True)
class RotateRunConfig:
    """Parameters every Rotate&Run scheme shares; SI units.

    ``rotate_speed_mps`` is v̄ (0 < v̄ ≤ v_max), ``heading_tol_rad`` is ε. The thesis gives
    neither value; 0.2 m/s (the mission files' default) and 2° are ours. The robot turns
    2 v̄ / d · ``control_period_s`` per tick, which must not exceed 2ε, or it could step
    over the tolerance band: at the defaults 1.35° per tick against a 4° band.
    """

    robot: Qbot = Qbot()
    rotate_speed_mps: float = 0.2  #: v̄, m/s
    heading_tol_rad: float = float(np.radians(2.0))  #: ε, rad
    control_period_s: float = 0.02  #: the tick at which ``wheels`` is called (50 Hz), s
    arrive_tol_m: float = 1e-3  #: how close to a segment's end counts as there, m

    def __post_init__(self) -> None:
        if not 0.0 < self.rotate_speed_mps <= self.robot.max_wheel_speed_mps:
            raise ValueError("v̄ must lie in (0, v_max]")
        if self.control_period_s <= 0.0 or self.arrive_tol_m <= 0.0:
            raise ValueError("control_period_s and arrive_tol_m must be positive")
        half_tick_turn = self.rotate_speed_mps * self.control_period_s / self.robot.diameter_m
        if self.heading_tol_rad < half_tick_turn:
            raise ValueError("ε must be at least half the turn of one tick, v̄ · tick / d")


class RotateRun:
    """Rotate in place, then run straight: the core of the five schemes.

    At an update each selected robot gets a plan: the goal heading and directions of
    :func:`aim` towards a direction of travel, a run speed, an end time (t_{k+1}; the
    robot stops there) and optionally the length of the segment to run (it stops at the
    segment's end). At every tick, while |θ − θ_id| > ε it turns at wheel speed v̄
    (v_l = v̄, v_r = −v̄ clockwise), otherwise it runs at Md · v (Algorithm 3.1,
    steps 16–24). Choices where the thesis is silent:

    - The turn's sense is the sign of the heading error, which is Rd at t_k; it differs
      only after an overshoot past the band (with wheel lag), where a fixed Rd would
      turn the robot all the way round.
    - The segment's end is the point of the robot's line of motion nearest to the
      target, so a heading within ε misses the target by at most L sin ε; the last
      tick's speed is cut to land there, and once there the robot waits until its next
      update (pushed away by others, it stays stopped).
    - ``rotation_time_s``, ΔT_i, is measured: from the update to the first tick within ε.

    The schemes' ``update`` methods take arrays for all N robots; ``which`` (a mask or
    indices, None for all) picks the robots whose plans change, and the other rows are
    ignored. Before its first update a robot stands still. Plans are (N,) arrays on the
    object.
    """

    def __init__(self, n_robots: int, config: RotateRunConfig = RotateRunConfig()) -> None:
        self.config = config
        self.n = n_robots
        self.updated_at = np.full(n_robots, np.nan)  #: t of the last update, s
        self.until = np.full(n_robots, -np.inf)  #: when the run ends (t_{k+1}), s
        self.theta_d = np.zeros(n_robots)  #: θ_id, rad
        self.rd = np.zeros(n_robots, dtype=int)  #: Rd at the update
        self.md = np.ones(n_robots, dtype=int)  #: Md
        self.quadrant = np.zeros(n_robots, dtype=int)  #: where the target was, 1–4
        self.start = np.zeros((n_robots, 2))  #: position at the update, m
        self.direction = np.zeros((n_robots, 2))  #: unit direction of travel
        self.limit = np.zeros(n_robots)  #: segment length, m (inf: none)
        self.speed = np.zeros(n_robots)  #: nominal run speed before the v_max clip, m/s
        self.aligned_at = np.full(n_robots, np.nan)  #: first tick within ε, s
        self.done = np.ones(n_robots, dtype=bool)  #: at the segment's end (or no plan)

    @property
    def rotation_time_s(self) -> np.ndarray:
        """ΔT_i of the current plan, s (NaN while still turning)."""
        return self.aligned_at - self.updated_at

    def _plan(
        self,
        t_s: float,
        pose: np.ndarray,
        direction: np.ndarray,
        speed: np.ndarray | float,
        which: np.ndarray | None,
        until_s: np.ndarray | float = np.inf,
        limit_m: np.ndarray | float = np.inf,
    ) -> None:
        """Set the plans of the robots ``which`` selects."""
        mask = self._mask(which)
        pose = np.reshape(np.asarray(pose, dtype=float), (self.n, 3))[mask]
        direction = np.reshape(np.asarray(direction, dtype=float), (self.n, 2))[mask]
        goal = aim(pose, direction)
        length = np.hypot(direction[:, 0], direction[:, 1])
        self.theta_d[mask], self.rd[mask], self.md[mask] = goal.theta_d, goal.rd, goal.md
        self.quadrant[mask] = goal.quadrant
        self.direction[mask] = unit_directions(direction)
        self.start[mask] = pose[:, :2]
        self.updated_at[mask] = t_s
        self.until[mask] = np.broadcast_to(until_s, (self.n,))[mask]
        self.limit[mask] = np.broadcast_to(limit_m, (self.n,))[mask]
        self.speed[mask] = np.broadcast_to(speed, (self.n,))[mask]
        self.aligned_at[mask] = np.where(length == 0.0, t_s, np.nan)
        self.done[mask] = length == 0.0

    def _mask(self, which: np.ndarray | None) -> np.ndarray:
        mask = np.zeros(self.n, dtype=bool)
        mask[slice(None) if which is None else which] = True
        return mask

    def _run_speed(self, t_s: float) -> np.ndarray:
        """The scheme's run speed at ``t_s``, (N,) m/s before the v_max clip."""
        return self.speed

    def wheels(self, t_s: float, pose: np.ndarray) -> Wheels:
        """Wheel commands (v_l, v_r) at the tick ``t_s`` for the robots at ``pose`` (N, 3)."""
        c = self.config
        pose = np.reshape(np.asarray(pose, dtype=float), (self.n, 3))
        error = wrap_pi(self.theta_d - pose[:, 2])
        live = ~self.done & (t_s < self.until)
        rotating = live & (np.abs(error) > c.heading_tol_rad)
        running = live & ~rotating
        self.aligned_at = np.where(running & np.isnan(self.aligned_at), t_s, self.aligned_at)
        motion = self.md[:, None] * np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], axis=-1)
        ahead = np.einsum("ij,ij->i", self.direction, motion)
        along = np.einsum("ij,ij->i", pose[:, :2] - self.start, motion)
        with np.errstate(invalid="ignore"):
            remaining = np.where(np.isfinite(self.limit), self.limit * ahead - along, np.inf)
        arrived = running & (remaining <= c.arrive_tol_m)
        self.done |= arrived
        running &= ~arrived
        speed = np.minimum(self._run_speed(t_s), c.robot.max_wheel_speed_mps)
        speed = np.minimum(speed, remaining / c.control_period_s)
        drive = np.where(running, self.md * speed, 0.0)
        turn = np.where(rotating, np.sign(error) * c.rotate_speed_mps, 0.0)
        return drive - turn, drive + turn


# --- The five schemes ------------------------------------------------------------------


class FirstOrderRotateRun(RotateRun):
    """Rotate&Run for the first-order protocol (Algorithm 3.1)."""

    def update(
        self, t_k: float, t_next: float, pose: np.ndarray, target: np.ndarray, which: np.ndarray | None = None
    ) -> None:
        """Head for x̂_i(t_{k+1}) of (3.3), ``target`` (N, 2), until t_{k+1}.

        u_i = (x̂_i(t_{k+1}) − x_i(t_k)) / (t_{k+1} − t_k) by (3.3), and the run speed is
        v_i = min(‖u_i‖, v_max); the robot stops at x̂_i(t_{k+1}) should it get there, so
        it ends on the segment towards it, at λ_i(t_k) ∈ (0, 1] of (3.4).
        """
        offset = np.reshape(target, (self.n, 2)) - np.reshape(pose, (self.n, 3))[:, :2]
        length = np.hypot(offset[:, 0], offset[:, 1])
        self._plan(t_k, pose, offset, length / (t_next - t_k), which, until_s=t_next, limit_m=length)


class SecondOrderRotateRun(RotateRun):
    """Rotate&Run for the second-order protocol (Algorithm 3.2)."""

    def update(
        self,
        t_k: float,
        t_next: float,
        pose: np.ndarray,
        velocity_next: np.ndarray,
        which: np.ndarray | None = None,
    ) -> None:
        """Run along v̂_i(t_{k+1}) of (3.9), ``velocity_next`` (N, 2), until t_{k+1}.

        The run speed is min(‖v̂_i(t_{k+1})‖, v_max); the quadrant is that of
        x_i(t_k) + v̂_i(t_{k+1}); there is no segment end.
        """
        velocity_next = np.reshape(np.asarray(velocity_next, dtype=float), (self.n, 2))
        speed = np.hypot(velocity_next[:, 0], velocity_next[:, 1])
        self._plan(t_k, pose, velocity_next, speed, which, until_s=t_next)


class RotateCompensateRun(RotateRun):
    """Asynchronous Rotate&Compensate&Run (Algorithm 4.1).

    After turning for ΔT_i it runs at v_i + v_i/α for αΔT_i, then at v_i until its next
    update, so that by the end of the window it has covered v_i (ΔT_i + αΔT_i), as far as
    the ideal integrator (4.1) would have. α is a positive scalar the thesis does not fix;
    the default 1 is ours. Where v_i (1 + 1/α) > v_max the window's speed is clipped to
    v_max and :meth:`compensation_shortfall_m` of the distance is not made up. A new
    update inside the window replaces the plan (the thesis assumes none comes).
    """

    def __init__(
        self, n_robots: int, alpha: float = 1.0, config: RotateRunConfig = RotateRunConfig()
    ) -> None:
        if alpha <= 0.0:
            raise ValueError("α must be positive")
        super().__init__(n_robots, config)
        self.alpha = alpha

    def update(self, t_s: float, pose: np.ndarray, u: np.ndarray, which: np.ndarray | None = None) -> None:
        """Step 3: the held control u_i = (u_xi, u_yi) of (4.2), (4.7), ``u`` (N, 2) m/s.

        Call it for the robots (``which``) whose broadcast was just delivered or that just
        received one. θ̄_i = atan2(u_yi, u_xi), v_i = ‖u_i‖; no end time, no segment end.
        """
        u = np.reshape(np.asarray(u, dtype=float), (self.n, 2))
        self._plan(t_s, pose, u, np.hypot(u[:, 0], u[:, 1]), which)

    def _run_speed(self, t_s: float) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            window = (t_s - self.aligned_at) < self.alpha * self.rotation_time_s
        return np.where(window, self.speed * (1.0 + 1.0 / self.alpha), self.speed)

    def compensation_shortfall_m(self) -> np.ndarray:
        """Distance the v_max clip costs the window, ΔT_i · max(0, (1 + α) v_i − α v_max), m.

        The ideal integrator covers v_i (1 + α) ΔT_i over the rotation and the window, the
        robot α ΔT_i · min(v_i (1 + 1/α), v_max). NaN while the robot is still turning.
        """
        v_max = self.config.robot.max_wheel_speed_mps
        return self.rotation_time_s * np.maximum(0.0, (1.0 + self.alpha) * self.speed - self.alpha * v_max)


class LqrRotateRun(RotateRun):
    """The LQR-based Rotate&Run consensus scheme (Algorithm 5.1).

    The robot's model along each axis is the double integrator (5.6) under the LQR law
    (5.7), A_1, B_1, Q_1 = diag{1, 0}, R_1 = 1 (:func:`mission.maths.linear_agents.robot_axis`),
    integrated in closed form, X(t) − X̄ = e^{Â(t − t_k)} (X(t_k) − X̄) (5.8), (5.20).
    """

    def __init__(
        self, n_robots: int, config: RotateRunConfig = RotateRunConfig(), model: AxisModel | None = None
    ) -> None:
        super().__init__(n_robots, config)
        self.model = robot_axis() if model is None else model
        # Â = V diag(λ) V⁻¹, so e^{Âτ} = V diag(e^{λτ}) V⁻¹ for every robot at once.
        self._eigenvalues, self._modes = np.linalg.eig(self.model.closed_loop)
        if np.linalg.cond(self._modes) > 1e8:
            raise ValueError("the closed loop Â must be diagonalisable")
        # V⁻¹ (X(t_k) − X̄) per robot and axis
        self._modal_error = np.zeros((n_robots, 2, self.model.order), dtype=complex)

    def _propagate(self, tau_s: np.ndarray) -> np.ndarray:
        """X(t_k + τ) − X̄ per robot and axis, (N, 2, m)."""
        growth = np.exp(np.multiply.outer(np.asarray(tau_s, dtype=float), self._eigenvalues))
        return np.real((self._modal_error * growth[:, None, :]) @ self._modes.T)

    def update(
        self,
        t_k: float,
        t_next: float,
        pose: np.ndarray,
        target: np.ndarray,
        velocity: np.ndarray | None = None,
        which: np.ndarray | None = None,
    ) -> None:
        """Head for x̄_i(t_k) of (5.18), ``target`` (N, 2), along the LQR model until t_{k+1}.

        ``velocity`` (N, 2) is the model's (v_1x, v_1y) at t_k; None starts it at rest,
        since the robot stands while it turns. The robot aims at (x_1i(t_{k+1}), y_1i(t_{k+1}))
        and runs towards it at v(t) = min(‖(v_1x(t), v_1y(t))‖, v_max), t measured from t_k,
        stopping there if it arrives. With the thesis's weights Â has damping 1/√2: from
        rest, for t_{k+1} − t_k > 3π/(2√2) ≈ 3.3 s that point lies beyond x̄_i(t_k), by up
        to e^{−π} = 4.3 % (at π√2 s), so ρ_i of (5.22) can reach 1.043; the thesis's "moves
        in a straight line to (x_1i(t̄), y_1i(t̄))" is followed literally.
        """
        mask = self._mask(which)
        position = np.reshape(np.asarray(pose, dtype=float), (self.n, 3))[:, :2]
        error = np.zeros((self.n, 2, self.model.order))
        error[:, :, 0] = position - np.reshape(target, (self.n, 2))
        if velocity is not None:
            error[:, :, 1] = np.reshape(velocity, (self.n, 2))
        self._modal_error[mask] = error[mask] @ np.linalg.inv(self._modes).T
        end = np.reshape(target, (self.n, 2)) + self._propagate(np.full(self.n, t_next - t_k))[:, :, 0]
        offset = end - position
        length = np.hypot(offset[:, 0], offset[:, 1])
        self._plan(t_k, pose, offset, np.inf, mask, until_s=t_next, limit_m=length)

    def segment_end(self) -> np.ndarray:
        """(x_1i(t_{k+1}), y_1i(t_{k+1})) of the current plans, (N, 2) m."""
        return self.start + self.direction * np.where(np.isfinite(self.limit), self.limit, 0.0)[:, None]

    def _run_speed(self, t_s: float) -> np.ndarray:
        tau = np.nan_to_num(t_s - self.updated_at)
        v = self._propagate(tau)[:, :, 1]
        return np.hypot(v[:, 0], v[:, 1])


class RotateMoveStop(RotateRun):
    """Chapter 6's scheme for the robots (Section 6.3.2): rotate, move at v̄, stop.

    The robot turns nose or tail towards x̄_i(t_k), drives at the same constant v̄ it
    turns with, stops on reaching it and waits. No end time: the thesis picks t_{k+1}
    late enough for the robot to arrive, and the next update replaces the plan.
    """

    def update(
        self,
        t_k: float,
        pose: np.ndarray,
        target: np.ndarray,
        which: np.ndarray | None = None,
        speed_mps: float | None = None,
    ) -> None:
        """Head for x̄_i(t_k) of (6.6), ``target`` (N, 2), running at ``speed_mps`` (v̄ if None;
        the autopilot's go-to uses its cruise speed)."""
        offset = np.reshape(target, (self.n, 2)) - np.reshape(pose, (self.n, 3))[:, :2]
        length = np.hypot(offset[:, 0], offset[:, 1])
        speed = self.config.rotate_speed_mps if speed_mps is None else speed_mps
        self._plan(t_k, pose, offset, speed, which, limit_m=length)
