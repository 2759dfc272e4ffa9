"""The batched fleet: robots and quadrotors run a mission together on one clock, as one
batch of numpy kernels in one process (`concord mission simulate --batched`).

Vehicles of both kinds are stepped with their own dynamics and controllers, while the
mission's protocol runs as the thesis distributes it: for a synchronous protocol (Ch. 3,
5, 6) the states are sampled at every t_k, the graph G(t_k) and the round's common values
are picked and each vehicle moves by the protocol's step; for an asynchronous one (Ch. 4)
every vehicle checks its own trigger every h from its own offset and the network model
delivers its broadcasts with delays (and losses). Deterministic for a mission's seed;
no sockets, no sleeps.

Clock: quadrotors' physics at 1 kHz with their controller at 200 Hz; robots are
controlled and stepped at 50 Hz (exact arcs). A mission with no quadrotor ticks at 50 Hz.
Each quadrotor draws on a pack of its own and its motors follow its voltage, as a vehicle
process's do (:meth:`sitl.vehicle_quad.QuadVehicle.draw`).

Quadrotors first take off to their protocol's safety height (0.5 m; 0.3 m in Section
6.4.2's); the mission clock t = 0 starts once all are there. A quadrotor follows its
protocol's setpoint: moving from its sampled position with the protocol's input for an
integrator (Ch. 3, 4), or fixed at its target, where it flies and hovers (5.19), (6.6).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mission.files.missionfile import Mission
from mission.maths.criteria import VehicleRun
from mission.maths.ideal import RECORD_STEP_S
from mission.maths.rounds import Rounds, agent_parameters
from mission.protocols.base import AsynchronousProtocol, SynchronousProtocol
from mission.protocols.parts import Motion
from mission.vocabulary import Controller, Kind
from sitl.battery import QBALL_X4_PACK, Battery, quad_current_a, thrust_sag
from sitl.flight import CONTROL_RATE_HZ, FLY, FlightController, Setpoint
from sitl.protocol_schemes import plan_robots, robot_scheme
from sitl.quadrotor import DUTY_MIN, INPUT_MAX, PHYSICS_DT_S, Payload, Quadrotors
from sitl.quadrotor_sensors import LAB_NOISE, Sensors
from sitl.robot import DiffDrive, separate
from sitl.rotate_run import RotateRunConfig
from sitl.vehicle_quad import SAG_EVERY_TICKS

if TYPE_CHECKING:
    from mission.command_line import Record
    from mission.files.summary import RunSummary

ROBOT_DT_S = 0.02  #: robots' control tick and kinematic step
QUAD_DT_S = 1.0 / CONTROL_RATE_HZ  #: quadrotors' control tick
TAKEOFF_LIMIT_S = 20.0


class _Fleet:
    """The vehicles of one mission and their controllers."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        kinds = [a.kind for a in mission.agents]
        self.robots = np.array([k == Kind.ROVER for k in kinds])
        self.quads = ~self.robots
        self.n = len(kinds)
        agents = mission.agents
        self.pose = np.array([[a.x, a.y, a.heading_rad] for a in agents if a.kind == Kind.ROVER]).reshape(-1, 3)
        self.wheels = (np.zeros(len(self.pose)), np.zeros(len(self.pose)))
        self.drive = DiffDrive()
        protocol = mission.protocol
        config = RotateRunConfig(rotate_speed_mps=protocol.rotate_speed(), control_period_s=ROBOT_DT_S)
        nr = len(self.pose)
        self.robot_ctl = robot_scheme(protocol.robot_scheme, nr, config)
        nq = int(self.quads.sum())
        self.nq = nq
        if nq:
            quad_agents = [a for a in agents if a.kind == Kind.QUAD]
            self.quad = Quadrotors(
                nq,
                payload=[Payload(a.payload_kg, a.payload_offset_m) for a in quad_agents],
                pos_enu_m=np.array([[a.x, a.y, 0.0] for a in quad_agents]),
                yaw_rad=np.array([a.heading_rad for a in quad_agents]),
            )
            self.flight = FlightController(nq, protocol.controller or Controller.LQR)
            self.sensors = Sensors(nq, LAB_NOISE, seed=mission.seed)
            self.quad_sp = np.array([[a.x, a.y, protocol.safety_height_m] for a in quad_agents])
            self.quad_yaw = np.array([a.heading_rad for a in quad_agents])
            self.meas = self.sensors.measure(0.0, self.quad)
            self.duty = np.full((nq, 4), 0.05)
            self.packs = [Battery(QBALL_X4_PACK) for _ in range(nq)]
            self._ticks = 0
        self.limits = {"max_wheel": 0.0, "separation": np.inf}

    def positions(self) -> np.ndarray:
        """(N, 2) horizontal positions of every agent, in mission order."""
        xy = np.empty((self.n, 2))
        xy[self.robots] = self.pose[:, :2]
        if self.nq:
            xy[self.quads] = self.meas.pos_enu_m[:, :2]
        return xy

    def velocities(self) -> np.ndarray:
        """(N, 2) horizontal velocities (what Algorithm 3.2 samples)."""
        v = np.empty((self.n, 2))
        v[self.robots] = self.drive.velocity(self.pose, self.wheels)
        if self.nq:
            v[self.quads] = self.meas.vel_enu_mps[:, :2]
        return v

    def fly(self, t: float) -> None:
        """One 200 Hz quadrotor control tick and its 1 kHz physics."""
        self.meas = self.sensors.measure(t, self.quad)
        self.duty = self.flight.update(t, self.meas, Setpoint(self.quad_sp, self.quad_yaw, FLY))
        self.quad.step(t, self.duty, substeps=round(QUAD_DT_S / PHYSICS_DT_S))
        for pack, inputs in zip(self.packs, np.clip(self.duty - DUTY_MIN, 0.0, INPUT_MAX).tolist()):
            pack.step(QUAD_DT_S, quad_current_a(inputs))
        if self._ticks % SAG_EVERY_TICKS == 0:
            self.quad.set_thrust_gain(np.repeat([[thrust_sag(pack)] for pack in self.packs], 4, axis=1))
        self._ticks += 1

    def drive_robots(self, t: float) -> None:
        """One 50 Hz robot control tick, the arc it drives, and the bumpers."""
        if not len(self.pose):
            return
        command = self.robot_ctl.wheels(t, self.pose)
        self.pose, self.wheels = self.drive.step(self.pose, command, ROBOT_DT_S, self.wheels)
        self.pose[:, :2] = separate(self.pose[:, :2])
        lim = self.limits
        lim["max_wheel"] = max(lim["max_wheel"], float(np.abs(np.stack(self.wheels)).max(initial=0.0)))
        if len(self.pose) > 1:
            d = np.linalg.norm(self.pose[:, None, :2] - self.pose[None, :, :2], axis=-1)
            lim["separation"] = min(lim["separation"], float(d[np.triu_indices(len(d), 1)].min()))

    def takeoff(self) -> float:
        """Fly every quadrotor to its safety height; returns how long it took, s."""
        if not self.nq:
            return 0.0
        height = self.mission.protocol.safety_height_m
        t = 0.0
        settled = 0.0
        while t < TAKEOFF_LIMIT_S and settled < 1.0:
            self.fly(t)
            t += QUAD_DT_S
            close = np.abs(self.meas.pos_enu_m[:, 2] - height).max() < 0.02
            settled = settled + QUAD_DT_S if close else 0.0
        return t


class _Recorder:
    def __init__(self) -> None:
        self.rows: dict[str, list] = {
            k: [] for k in ("t", "xy", "vel", "heading", "z", "wheels", "att", "ref", "duty")
        }

    def add(self, t: float, fleet: _Fleet) -> None:
        n = fleet.n
        r = self.rows
        r["t"].append(t)
        r["xy"].append(fleet.positions())
        r["vel"].append(fleet.velocities())
        heading = np.empty(n)
        heading[fleet.robots] = fleet.pose[:, 2]
        z, wheels = np.zeros(n), np.full((n, 2), np.nan)
        att, ref, duty = np.full((n, 3), np.nan), np.full((n, 2), np.nan), np.full((n, 4), np.nan)
        wheels[fleet.robots] = np.stack(fleet.wheels, axis=-1)
        if fleet.nq:
            z[fleet.quads] = fleet.meas.pos_enu_m[:, 2]
            heading[fleet.quads] = fleet.meas.euler_rad[:, 2]
            att[fleet.quads] = fleet.meas.euler_rad
            ref[fleet.quads] = np.asarray(fleet.flight.state.attitude_ref, dtype=float).reshape(2, -1).T[:, ::-1]
            duty[fleet.quads] = 100.0 * fleet.duty
        r["heading"].append(heading)
        for key, value in zip(("z", "wheels", "att", "ref", "duty"), (z, wheels, att, ref, duty)):
            r[key].append(value)


def simulate_fleet(mission: Mission) -> VehicleRun:
    """Run ``mission`` with the vehicles in the loop for its whole duration."""
    fleet = _Fleet(mission)
    takeoff_s = fleet.takeoff()
    protocol = (_Synchronous if mission.protocol.synchronous else _Asynchronous)(mission, fleet)
    tick = QUAD_DT_S if fleet.nq else ROBOT_DT_S
    robot_every = round(ROBOT_DT_S / tick)
    record_every = round(RECORD_STEP_S / tick)
    rec = _Recorder()
    steps = int(np.ceil(mission.duration_s / tick - 1e-9))
    for step in range(steps + 1):
        t = step * tick
        protocol.at(t)
        if step % record_every == 0:
            rec.add(t, fleet)
        if step == steps:
            break
        protocol.advance(t, tick)
        if fleet.nq:
            fleet.fly(takeoff_s + t)
        if step % robot_every == 0:
            fleet.drive_robots(t)
    r = {k: np.array(v) for k, v in rec.rows.items()}
    lim = fleet.limits
    limits: RunSummary = {"takeoff_s": takeoff_s}
    if fleet.robots.any():
        limits["max_wheel_speed_mps"] = lim["max_wheel"]
        if fleet.robots.sum() > 1:
            limits["min_robot_separation_m"] = lim["separation"]
    if fleet.nq:  # from the recorded series, as over MAVLink: what the report's figures draw
        duty, tilt = r["duty"][:, fleet.quads], np.abs(r["att"][:, fleet.quads, :2])
        limits["pwm_duty_range"] = [float(np.nanmin(duty)), float(np.nanmax(duty))]
        limits["max_tilt_deg"] = float(np.degrees(np.nanmax(tilt)))
        limits["final_altitude_m"] = {
            str(a.id): float(z) for a, z, q in zip(mission.agents, r["z"][-1], fleet.quads) if q
        }
    run = VehicleRun(
        mission,
        r["t"],
        r["xy"],
        protocol.samples,
        protocol.events,
        protocol.broadcasts,
        protocol.checks,
        protocol.extra(),
        altitudes=r["z"],
        velocities=r["vel"],
        headings=r["heading"],
        wheel_speeds=r["wheels"],
        attitudes=r["att"],
        attitude_refs=r["ref"],
        duties=r["duty"],
        limits=limits,
    )
    return run


class _Protocol:
    """How the protocol drives the fleet: ``at(t)`` acts at instants, ``advance`` moves setpoints."""

    def __init__(self, mission: Mission, fleet: _Fleet) -> None:
        self.mission, self.fleet = mission, fleet
        self.protocol = mission.protocol
        self.samples: list[Record] = []
        self.events: list[Record] = []
        self.broadcasts = {i: 0 for i in mission.ids}
        self.checks: dict[int, int] | None = None
        #: how fast each quadrotor's setpoint moves, and how that changes (its motion's v0 and a)
        self.u = np.zeros((fleet.n, 2))
        self.accel = np.zeros((fleet.n, 2))

    def at(self, t: float) -> None:  # pragma: no cover - both families have one
        raise NotImplementedError

    def advance(self, t: float, dt: float) -> None:
        f = self.fleet
        if f.nq:
            f.quad_sp[:, :2] += dt * self.u[f.quads]
        self.u = self.u + dt * self.accel

    def extra(self) -> Record:
        return {}


class _Synchronous(_Protocol):
    """Rounds (Ch. 3, 5, 6): at each t_k the next :class:`mission.maths.rounds.Round` is taken,
    every agent's motion computed by the protocol's step, handed over and recorded."""

    protocol: SynchronousProtocol

    def __init__(self, mission: Mission, fleet: _Fleet) -> None:
        super().__init__(mission, fleet)
        self.rounds = Rounds(mission)
        self.p = agent_parameters(mission)
        self.velocities = "vx" in self.protocol.exchanged
        self.next_t = 0.0

    def at(self, t: float) -> None:
        if t + 1e-9 < self.next_t:
            return
        r = self.rounds.next(t)
        f, protocol, period = self.fleet, self.protocol, r.period_s
        x, v = f.positions(), f.velocities()
        self.samples.append(r.record(self.mission.ids, x, v if self.velocities else None))
        motion = protocol.step(protocol.exchange(self.p, x, v), r.graph, self.p, r.tick.common, period)
        plan_robots(f.robot_ctl, protocol.robot_scheme.takes, t, t + period, f.pose, motion[f.robots])
        self.u, self.accel = motion.v0, motion.a
        if f.nq:
            f.quad_sp[:, :2] = motion.x0[f.quads]
        for i in self.broadcasts:
            self.broadcasts[i] += 1
        self.next_t = r.t_s + period


class _Asynchronous(_Protocol):
    """Own clocks (Ch. 4): every agent checks its own trigger, the network relays the
    broadcasts (:meth:`~mission.protocols.base.AsynchronousProtocol.fleet`); Algorithm 4.1 on robots."""

    protocol: AsynchronousProtocol

    def __init__(self, mission: Mission, fleet: _Fleet) -> None:
        super().__init__(mission, fleet)
        self.net = self.protocol.fleet(mission)
        self.events, self.broadcasts, self.checks = self.net.events, self.net.broadcasts, self.net.checks
        self.robot_row = np.cumsum(fleet.robots) - 1
        self.quad_row = np.cumsum(fleet.quads) - 1

    def at(self, t: float) -> None:
        f = self.fleet
        x = f.positions()
        changed = sorted(self.net.process(t, x))
        if not changed:
            return
        self.u = self.net.controls()
        robots = [int(self.robot_row[i]) for i in changed if f.robots[i]]
        if robots:
            drift = Motion.drift(x, self.u)[f.robots]
            plan_robots(f.robot_ctl, self.protocol.robot_scheme.takes, t, None, f.pose, drift, which=np.array(robots))
        for i in changed:
            if f.quads[i]:
                f.quad_sp[self.quad_row[i], :2] = x[i]

    def advance(self, t: float, dt: float) -> None:
        super().advance(t, dt)
        self.net.accumulate(self.u, dt)

    def extra(self) -> Record:
        return dict(self.net.summary())
