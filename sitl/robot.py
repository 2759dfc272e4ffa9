"""The Qbot ground robot: differential-drive kinematics, the bumpers, and a loop that
ticks a controller, the kinematics and the bumpers together.

Everything is batched over robots, with a leading robot axis: ``pose`` is (N, 3) =
[x, y, θ] in the arena frame (ENU, metres; θ in radians, anticlockwise from +x, kept in
[−π, π), Section 3.3.1); wheel speeds are a pair ``(v_l, v_r)`` of (N,) arrays, m/s,
positive forward along the body x' axis (x' forward, y' left, Fig. 3.2). Its controllers,
the Rotate&Run family, are :mod:`sitl.rotate_run`'s.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from mission.frames import wrap_pi
from mission.maths.linear_agents import Qbot

Wheels = tuple[np.ndarray, np.ndarray]


# --- Kinematics -----------------------------------------------------------------------


@dataclass(frozen=True)
class DiffDrive:
    """Differential-drive kinematics of the Qbot, exact over a step.

    Wheel commands are clipped to ±``robot.max_wheel_speed_mps``. With
    ``wheel_lag_s`` = τ > 0 each wheel follows its command as v̇ = (v_cmd − v)/τ.
    """

    robot: Qbot = Qbot()
    wheel_lag_s: float = 0.0  #: τ, s; 0 turns the lag off

    def __post_init__(self) -> None:
        if self.wheel_lag_s < 0.0:
            raise ValueError("wheel_lag_s must not be negative")

    @property
    def wheel_base_m(self) -> float:
        """b = d = 0.34 m: ΔT of :func:`sitl.rotate_run.rotation_time_s` puts the wheels on the rim."""
        return self.robot.diameter_m

    def clip(self, v: np.ndarray) -> np.ndarray:
        """Wheel speeds within ±v_max, m/s."""
        limit = self.robot.max_wheel_speed_mps
        return np.clip(np.asarray(v, dtype=float), -limit, limit)

    def step(
        self, pose: np.ndarray, command: Wheels, dt_s: float, wheels: Wheels | None = None
    ) -> tuple[np.ndarray, Wheels]:
        """Advance ``pose`` by ``dt_s`` under the wheel ``command`` held over the step.

        Parameters
        ----------
        pose
            (N, 3) [x, y, θ] at the start of the step.
        command
            (v_l, v_r) commanded, m/s (clipped here).
        dt_s
            Step length, s.
        wheels
            (v_l, v_r) actual at the start of the step; only read with a lag (None: at rest).

        Returns
        -------
        The pose and the actual wheel speeds at the end of the step. Without lag the
        robot follows an arc (or a line) exactly. With lag the wheel speeds are exact
        exponentials and the pose follows the arc of their means over the step: the
        heading is exact, the position second-order accurate in ``dt_s``.
        """
        cmd_l, cmd_r = self.clip(command[0]), self.clip(command[1])
        if self.wheel_lag_s > 0.0:
            start_l, start_r = (0.0, 0.0) if wheels is None else wheels
            decay = np.exp(-dt_s / self.wheel_lag_s)
            mean = (1.0 - decay) * self.wheel_lag_s / dt_s
            mean_l, mean_r = cmd_l + (start_l - cmd_l) * mean, cmd_r + (start_r - cmd_r) * mean
            end = (cmd_l + (start_l - cmd_l) * decay, cmd_r + (start_r - cmd_r) * decay)
        else:
            mean_l, mean_r = cmd_l, cmd_r
            end = (cmd_l, cmd_r)
        return self._arc(np.asarray(pose, dtype=float), mean_l, mean_r, dt_s), end

    def _arc(self, pose: np.ndarray, v_l: np.ndarray, v_r: np.ndarray, dt_s: float) -> np.ndarray:
        v = 0.5 * (v_l + v_r)
        turn = (v_r - v_l) / self.wheel_base_m * dt_s
        # The chord of an arc of length v dt turning by φ is v dt sinc(φ/2), at θ + φ/2.
        chord = v * dt_s * np.sinc(turn / (2.0 * np.pi))
        mid = pose[..., 2] + 0.5 * turn
        x, y = pose[..., 0] + chord * np.cos(mid), pose[..., 1] + chord * np.sin(mid)
        return np.stack([x, y, wrap_pi(pose[..., 2] + turn)], axis=-1)

    def velocity(self, pose: np.ndarray, wheels: Wheels) -> np.ndarray:
        """(v_x, v_y) in the arena frame, (N, 2) m/s: the state Algorithm 3.2 samples."""
        v = 0.5 * (np.asarray(wheels[0], dtype=float) + np.asarray(wheels[1], dtype=float))
        theta = np.asarray(pose, dtype=float)[..., 2]
        return np.stack([v * np.cos(theta), v * np.sin(theta)], axis=-1)


# --- Bumpers ----------------------------------------------------------------------------


COINCIDENT_M = 1e-9  #: centres closer than this are pushed apart along +x


def separate(
    positions: np.ndarray,
    diameter_m: float | np.ndarray = Qbot().diameter_m,
    tol_m: float = 1e-5,
    max_sweeps: int = 200,
) -> np.ndarray:
    """Push overlapping discs apart: the stand-in for the Qbots' bumpers.

    Every pair closer than its discs' mean diameter is pushed apart along the line of centres,
    each disc by half the overlap (coincident centres, closer than :data:`COINCIDENT_M`,
    along +x), all pairs at once;
    sweeps repeat until no pair overlaps by more than ``tol_m``. Only positions move,
    so pushed robots keep their headings; there is no momentum and no friction: a robot
    driving into one at rest pushes both on at half its speed, and robots that meet
    off-centre slide past each other. Candidate pairs come from a k-d
    tree with a margin; after any push a fresh tree checks again.

    Parameters
    ----------
    positions
        (N, 2) disc centres, m.
    diameter_m
        Disc diameter, m: one for all, or (N,) one each (a quadrotor's cage on the floor
        among the robots).
    tol_m
        Overlap left allowed, m.
    max_sweeps
        Sweeps per candidate list before it is rebuilt.

    Returns
    -------
    The new (N, 2) centres.
    """
    p = np.array(positions, dtype=float)
    n = len(p)
    if n < 2:
        return p
    from scipy.sparse import csr_matrix  # here: a lone robot's process never needs scipy
    from scipy.spatial import cKDTree

    sizes = np.broadcast_to(np.asarray(diameter_m, dtype=float), (n,))
    largest = float(sizes.max())
    for _ in range(n):
        pairs = cKDTree(p).query_pairs(1.1 * largest, output_type="ndarray")
        contact = 0.5 * (sizes[pairs[:, 0]] + sizes[pairs[:, 1]])
        incidence = None
        for _ in range(max_sweeps):
            delta = p[pairs[:, 1]] - p[pairs[:, 0]]
            dist = np.hypot(delta[:, 0], delta[:, 1])
            overlap = contact - dist
            if not len(pairs) or overlap.max() <= tol_m:
                break
            if incidence is None:
                # incidence[k, pair] = +1 for the pair's second disc, −1 for its first
                columns = np.tile(np.arange(len(pairs)), 2)
                signs = np.repeat([-1.0, 1.0], len(pairs))
                incidence = csr_matrix((signs, (pairs.T.ravel(), columns)), shape=(n, len(pairs)))
            same = dist < COINCIDENT_M  # no direction to push along (a subnormal one overflows): along +x
            delta[same], dist[same] = (1.0, 0.0), 1.0
            p += incidence @ (delta * (0.5 * np.maximum(overlap, 0.0) / dist)[:, None])
        if incidence is None:
            return p
    return p


# --- Stepping -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Tick:
    """The state after one control tick."""

    t_s: float  #: time at the end of the tick, s
    pose: np.ndarray  #: (N, 3)
    wheels: Wheels  #: actual wheel speeds, m/s
    command: Wheels  #: what the controller asked for at the start of the tick, m/s


def simulate(
    controller,
    pose: np.ndarray,
    t0_s: float,
    t1_s: float,
    drive: DiffDrive = DiffDrive(),
    dt_s: float | None = None,
    wheels: Wheels | None = None,
    contact: bool = True,
) -> Iterator[Tick]:
    """Tick ``controller`` (anything with ``wheels(t, pose)``) from ``t0_s`` to ``t1_s``.

    At each tick t = t0 + n dt the controller is asked for wheel commands, the robots
    advance by dt (:meth:`DiffDrive.step`), and overlapping ones are pushed apart
    (:func:`separate`) when ``contact``. ``dt_s`` defaults to the controller's
    ``config.control_period_s``. Yields the state after every tick.
    """
    dt = controller.config.control_period_s if dt_s is None else dt_s
    pose = np.asarray(pose, dtype=float)
    for n in range(int(round((t1_s - t0_s) / dt))):
        command = controller.wheels(t0_s + n * dt, pose)
        pose, wheels = drive.step(pose, command, dt, wheels)
        if contact:
            pose = np.column_stack([separate(pose[:, :2], drive.robot.diameter_m), pose[:, 2]])
        yield Tick(t0_s + (n + 1) * dt, pose, wheels, command)
