"""The single-quadrotor flight test of Section 6.4.1 (Table 6.1) as a pure function.

The vehicle takes off from the floor under (−0.78, −0.65) at t = 0 to hover at
(−0.78, −0.65, 0.3) m; at ``MOVE_AT_S`` it is sent "Move to x_d", a step of the setpoint
to (0.3, 0.3, 0.3) m, and hovers there until ``END_S``. The MSEs are taken, as in the
thesis, over the 200 Hz samples from the move command on, of what the lab would log (the
measured position and angles): MSE_x = mean (x − x_d)², MSE_θ = mean (θ − θ_d(k))² with
θ_d(k) the outer loop's reference at sample k, and likewise for y and φ.

The plant is a :class:`PlantProfile`. :data:`LAB` (the default) adds what the lab's
vehicle and room add to the model (5.9)–(5.12), each value from the thesis where it says,
else marked *assumed* with its reason; nothing is fitted to Table 6.1:

- OptiTrack: frames at 100 Hz (Section 2.6: "capable to process 100 frames per second"),
  each used 20 ms after its exposure (*assumed*: one frame in Motive on the host PC, then
  the QUARC stream over the 802.11b link to the Gumstix, Sections 2.5 and 5.4; the thesis
  gives no latency), held between frames; the velocity is the filtered derivative of the
  frames as delivered ("the derivative approach", Section 6.4.1). Noise as
  :data:`~sitl.quadrotor_sensors.LAB_NOISE`.
- Motors: each motor's thrust gain about K_m drawn once per flight, 1 + 0.02 N(0, 1)
  from the seed (*assumed*: four E-Flite Park 480s with APC 10x4.7 propellers on their
  own ESCs, Section 2.2.2, identified as one K_m [1]; 2 % is a spread of one batch of
  hobby motors and propellers, not a measurement).
- Battery: the thrust of every motor scales with (V / V_0)² as the pack model (:mod:`sitl.battery`,
  the two 3S 2500 mAh LiPos of Section 2.2.3) discharges under the current the motors
  really draw (:func:`sitl.battery.thrust_sag`: V at the hover current, V_0 on the full pack).
- PWM: the duty limited to 5–10 % (Section 2.2.2), as in every plant here; the mixer keeps
  the pitch and roll pairs' inputs when a motor would saturate, at the cost of the
  collective thrust, then of yaw (:class:`sitl.flight_gains.Limits`), as PX4's does.
- The payload on the protective cage beside motors 1 and 4 (Section 6.4.2): the cage
  encloses the 10-inch propellers on 0.2 m arms (Section 2.2.1), so at 0.2 + 0.127 m from
  the centre, between motor 1 (front) and motor 4 (right), at the crossbeam's height.

:data:`IDEAL` is the plant without these: positions fresh at every sample, identical
motors, no sag, the payload on the crossbeam circle between motors 1 and 4.

The vehicle flown is a vehicle process's own (:class:`sitl.vehicle_quad.QuadVehicle`: the
plant, its pack and its sag, the payload), ticked as its autopilot ticks it
(:meth:`sitl.autopilot.Autopilot.tick`: control step, then the draw from the pack), with the
profile's sensors and motors and the case's flight law; only the setpoint's schedule is the
test's. ``tests/test_flight.py`` flies a ``concord sitl`` process beside it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import NotRequired, TypedDict, cast

import numpy as np

from mission.maths.linear_agents import QballX4
from mission.vocabulary import Controller
from sitl.battery import QBALL_X4_PACK, Battery
from sitl.flight import CONTROL_RATE_HZ, FlightController, Setpoint
from sitl.quadrotor import DUTY_MAX, DUTY_MIN, PHYSICS_DT_S, Quadrotors
from sitl.quadrotor_sensors import LAB_NOISE, MotionCapture, SensorNoise, Sensors
from sitl.vehicle_quad import QuadVehicle

START_ENU_M = (-0.78, -0.65, 0.3)
TARGET_ENU_M = (0.3, 0.3, 0.3)
MOVE_AT_S = 10.0  #: take-off and hover at the start point before this
LOST_ALTITUDE_M = 0.05  #: below this after the move, the vehicle is down: control was lost
END_S = 25.0  #: 15 s of recorded flight after the move
PAYLOAD_KG = 0.17  #: 12.1 % of the vehicle's mass
#: On the crossbeam circle (radius l) halfway between motors 1 (front) and 4 (right).
PAYLOAD_OFFSET_M = (0.1414, -0.1414, 0.0)
#: On the cage (radius l + 5 in, the propeller's tip) halfway between motors 1 and 4.
CAGE_PAYLOAD_OFFSET_M = (0.2313, -0.2313, 0.0)

#: Table 6.1, measured in the lab: case → (MSE_x, MSE_y, MSE_θ, MSE_φ).
THESIS_TABLE_6_1 = {
    "a": (0.1855, 0.1457, 0.0026, 0.0023),
    "b": (0.1455, 0.1123, 0.0020, 0.0018),
    "c": (0.3071, 0.2165, 0.0090, 0.0054),
    "d": (0.1666, 0.1125, 0.0047, 0.0040),
}
CASES = {"a": (Controller.LQR, 0.0), "b": (Controller.ISMC, 0.0), "c": (Controller.LQR, PAYLOAD_KG),
         "d": (Controller.ISMC, PAYLOAD_KG)}


class FlightTest(TypedDict):
    """What :func:`run_flight_test` finds (``concord flight-test --json``), in this order."""

    mse_x: float  #: m², from the move command on
    mse_y: float  #: m²
    mse_theta: float  #: rad², of θ against θ_d
    mse_phi: float  #: rad², of φ against φ_d
    duty_min: float  #: the least PWM duty over the flight (a fraction)
    duty_max: float  #: the greatest
    saturated: float  #: the share of 200 Hz samples in the air with a motor at 5 % or 10 % duty
    max_tilt_rad: float  #: the largest |θ| or |φ| after the move
    overshoot_x_m: float  #: how far past x_d the move went (:func:`overshoot`), m
    overshoot_y_m: float  #: ... past y_d, m
    #: the largest |σ| of (6.2) over the flight, on either axis (u units; the LQR case's is computed, not used)
    sigma_max: float
    hover_error_m: float  #: distance from the start point just before the move
    final_pos_enu_m: tuple[float, ...]  #: (3,)
    motor_gains: list[float]  #: each motor's thrust gain at the start
    lost_control_s: float | None  #: when control was lost after the move (None: never)
    series: NotRequired[dict[str, np.ndarray]]  #: with ``series``: :func:`simulate`'s time series


class TableRow(TypedDict):
    """One case of Table 6.1 over seeded flights (:func:`table`), in this order: ours and
    the thesis's MSEs."""

    case: str  #: "a" … "d"
    controller: Controller
    payload_kg: float
    seeds: list[int]  #: the flights' seeds, one flight each
    lost: int  #: flights that lost control after the move
    saturated: float  #: the mean over the flights of their :func:`saturated_share`
    hover_error_m: float  #: the largest over the flights
    mse_x: float  #: m², the mean over the flights
    mse_x_sd: float  #: m², their standard deviation (n − 1)
    thesis_mse_x: float  #: m², measured in the lab
    mse_y: float
    mse_y_sd: float
    thesis_mse_y: float
    mse_theta: float  #: rad²
    mse_theta_sd: float
    thesis_mse_theta: float
    mse_phi: float
    mse_phi_sd: float
    thesis_mse_phi: float
    overshoot_x_m: float  #: m, the mean over the flights
    overshoot_x_m_sd: float
    overshoot_y_m: float
    overshoot_y_m_sd: float
    #: each MSE and overshoot of every flight, in seed order ("mse_x": [...], ...)
    runs: dict[str, list[float]]


@dataclass(frozen=True)
class PlantProfile:
    """What a flight test's plant adds to the model (5.9)–(5.12) (the module docstring)."""

    noise: SensorNoise = LAB_NOISE
    capture: MotionCapture = MotionCapture()
    motor_spread: float = 0.0  #: standard deviation of each motor's thrust gain about 1
    battery_sag: bool = False  #: thrust × (V / V_0)² as the pack discharges (:func:`sitl.battery.thrust_sag`)
    payload_offset_m: tuple[float, float, float] = PAYLOAD_OFFSET_M  #: body frame (FLU), m

    def motor_gains(self, seed: int) -> np.ndarray:
        """Each motor's thrust gain (4,) of the flight drawn from ``seed``."""
        if self.motor_spread == 0.0:
            return np.ones(4)
        return 1.0 + self.motor_spread * np.random.default_rng([seed, MOTOR_STREAM]).standard_normal(4)


MOTOR_STREAM = 0x6D6F74  #: the motors' random stream beside the sensors' (seed, vehicle)
IDEAL = PlantProfile()
LAB = PlantProfile(LAB_NOISE, MotionCapture(rate_hz=100.0, latency_s=0.02), 0.02, True, CAGE_PAYLOAD_OFFSET_M)
PLANTS = {"lab": LAB, "ideal": IDEAL}  #: by the name ``flight-test --plant`` takes


class _Log:
    """The per-sample series of a flight (:func:`simulate`, :func:`fly`)."""

    def __init__(self) -> None:
        self.rows: dict[str, list] = {key: [] for key in ("t", "pos", "euler", "attitude_ref", "sigma", "duty")}

    def add(self, t: float, meas, controller: FlightController, duty: np.ndarray) -> None:
        """The sample at ``t``: what was measured, the controller's references and σ, the duties."""
        for key, value in zip(self.rows, (t, meas.pos_enu_m, meas.euler_rad, controller.state.attitude_ref,
                                          controller.state.sigma, duty)):
            self.rows[key].append(value)

    def arrays(self, n: int) -> dict[str, np.ndarray]:
        """``t`` (T,), ``pos`` and ``euler`` ((T, n, 3)), ``attitude_ref`` and ``sigma`` ((T, n, 2)),
        ``duty`` ((T, n, 4))."""
        def per_vehicle(rows: list) -> np.ndarray:
            a = np.array(rows, dtype=float)
            return a[:, None, :] if a.ndim == 2 else a.transpose(0, 2, 1)

        steps = len(self.rows["t"])
        return {"t": np.array(self.rows["t"]), "pos": np.array(self.rows["pos"]).reshape(steps, n, 3),
                "euler": np.array(self.rows["euler"]).reshape(steps, n, 3),
                "attitude_ref": per_vehicle(self.rows["attitude_ref"]), "sigma": per_vehicle(self.rows["sigma"]),
                "duty": np.array(self.rows["duty"]).reshape(steps, n, 4)}


def simulate(
    quad: Quadrotors,
    sensors: Sensors,
    controller: FlightController,
    setpoint: Callable[[float], Setpoint],
    end_s: float,
    substeps: int = round(1.0 / (CONTROL_RATE_HZ * PHYSICS_DT_S)),
) -> dict[str, np.ndarray]:
    """Fly n bare vehicles (no pack) from t = 0 to ``end_s``: at each 200 Hz sample measure,
    update the controller and hold its duties over ``substeps`` physics steps. Returns the
    per-sample series of :meth:`_Log.arrays` (measured positions and angles); the vehicles
    are left at ``end_s``."""
    dt = substeps * PHYSICS_DT_S
    log = _Log()
    for k in range(round(end_s / dt)):
        t = k * dt
        meas = sensors.measure(t, quad)
        duty = controller.update(t, meas, setpoint(t))
        quad.step(t, duty, substeps=substeps)
        log.add(t, meas, controller, duty)
    return log.arrays(quad.n)


def fly(vehicle: QuadVehicle, setpoint: Callable[[float], np.ndarray], end_s: float,
        battery: Battery | None = None) -> dict[str, np.ndarray]:
    """Fly a vehicle process's quadrotor from t = 0 to ``end_s`` towards ``setpoint(t)``
    (ENU, m, yaw 0), ticked as its autopilot ticks it: the control step, then the draw from
    ``battery`` (None: no pack, the motors' thrust stays theirs). The series of :func:`simulate`
    and, with a pack, ``voltage`` (T,, its terminal voltage after each tick)."""
    log, volts = _Log(), []
    for k in range(round(end_s / vehicle.dt_s)):
        t = k * vehicle.dt_s
        vehicle.fly(setpoint(t), 0.0)
        vehicle.step(t)
        log.add(t, vehicle.meas, vehicle.flight, vehicle.duty[0])
        if battery is not None:
            vehicle.draw(battery, vehicle.dt_s, armed=True)
            volts.append(battery.voltage_v)
    out = log.arrays(1)
    if battery is not None:
        out["voltage"] = np.array(volts)
    return out


def flight_law(controller: Controller, params: QballX4 = QballX4()) -> FlightController:
    """The flight test's controller: the ISMC of (6.2)–(6.7), or, for ``"lqr"``, its nominal law
    alone, u = u_o = −F X_e with the same F of (6.7) (ρ = 0: u_n ≡ 0), so that the two cases
    differ by the integral sliding term and nothing else (Section 6.4.1's comparison)."""
    if controller == Controller.LQR:
        return FlightController(1, Controller.ISMC, params, rho=0.0)
    return FlightController(1, controller, params)


def comparison(params: QballX4 = QballX4()) -> dict:
    """What the two cases fly, for the report: F (6.7) of each axis on X_e = X − [x_d, 0, θ_d,
    0, 0] (pitch pair for x, roll pair for y), ρ and δ of u_n (6.3), and the control rate."""
    law = flight_law(Controller.ISMC, params)
    return {"F_x": [float(v) for v in law.gains[0].feedback(Controller.ISMC)],
            "F_y": [float(v) for v in law.gains[1].feedback(Controller.ISMC)],
            "rho": law.rho, "delta": law.delta, "rate_hz": CONTROL_RATE_HZ}


def run_flight_test(
    controller: Controller = Controller.LQR,
    payload_kg: float = 0.0,
    payload_offset_m: tuple[float, float, float] | None = None,
    seed: int = 0,
    plant: PlantProfile = LAB,
    series: bool = False,
) -> FlightTest:
    """The waypoint test of Section 6.4.1 with ``controller`` ("lqr" or "ismc") on ``plant``
    and a payload unknown to it (at the plant's offset unless ``payload_offset_m`` says),
    flown by a Qball-X4 vehicle (:func:`fly`). ``seed`` draws the sensor noise and the motors.

    Returns ``mse_x``, ``mse_y``, ``mse_theta``, ``mse_phi`` (m², rad²), ``duty_min`` and
    ``duty_max`` over the flight, ``saturated`` (:func:`saturated_share`), ``max_tilt_rad``
    (largest |θ| or |φ| after the move),
    ``hover_error_m`` (distance from the start point just before the move),
    ``final_pos_enu_m``, ``motor_gains`` (each motor's thrust gain at the start),
    ``lost_control_s`` (the first time after the move at which the vehicle was tilted past
    90° or down on the floor, else None), and with ``series`` the time series of :func:`fly`.
    """
    offset = plant.payload_offset_m if payload_offset_m is None else payload_offset_m
    motors = plant.motor_gains(seed)
    ox, oy, oz = (float(v) for v in offset)
    vehicle = QuadVehicle((START_ENU_M[0], START_ENU_M[1], 0.0), 0.0, seed=seed,
                          payload=(payload_kg, (ox, oy, oz)),
                          sensors=Sensors(1, plant.noise, seed=seed, capture=plant.capture),
                          flight=flight_law(controller), motor_gains=motors)
    hover, move = np.array(START_ENU_M), np.array(TARGET_ENU_M)
    log = fly(vehicle, lambda t: move if t >= MOVE_AT_S else hover, END_S,
              Battery(QBALL_X4_PACK) if plant.battery_sag else None)
    after = log["t"] >= MOVE_AT_S
    pos, euler, ref = log["pos"][after, 0], log["euler"][after, 0], log["attitude_ref"][after, 0]
    err = pos - np.array(TARGET_ENU_M)
    before = np.flatnonzero(~after)[-1]
    tilt = np.abs(euler[:, :2]).max(axis=1)
    lost = (tilt > np.pi / 2) | (pos[:, 2] < LOST_ALTITUDE_M)
    out: FlightTest = {
        "mse_x": float(np.mean(err[:, 0] ** 2)),
        "mse_y": float(np.mean(err[:, 1] ** 2)),
        "mse_theta": float(np.mean((euler[:, 1] - ref[:, 0]) ** 2)),
        "mse_phi": float(np.mean((euler[:, 0] - ref[:, 1]) ** 2)),
        "duty_min": float(log["duty"].min()),
        "duty_max": float(log["duty"].max()),
        "saturated": saturated_share(log["duty"][:, 0], log["pos"][:, 0, 2]),
        "max_tilt_rad": float(tilt.max()),
        "overshoot_x_m": overshoot(pos[:, 0], START_ENU_M[0], TARGET_ENU_M[0]),
        "overshoot_y_m": overshoot(pos[:, 1], START_ENU_M[1], TARGET_ENU_M[1]),
        "sigma_max": float(np.abs(log["sigma"]).max()),
        "hover_error_m": float(np.linalg.norm(log["pos"][before, 0] - np.array(START_ENU_M))),
        "final_pos_enu_m": tuple(float(v) for v in log["pos"][-1, 0]),
        "motor_gains": [float(g) for g in motors],
        "lost_control_s": float(log["t"][after][np.argmax(lost)]) if lost.any() else None,
    }
    if series:
        out["series"] = log
    return out


def overshoot(positions: np.ndarray, start: float, target: float) -> float:
    """How far past ``target`` a move from ``start`` along one axis went (positions (T,)), m;
    0 if it never passed it (Fig. 6.3's "overshoots")."""
    return max(0.0, float(np.max((positions - target) * np.sign(target - start))))


def saturated_share(duty: np.ndarray, z_m: np.ndarray) -> float:
    """The share of samples (duties (T, 4), heights (T,)) in the air (above 5 cm) with a
    motor at either end of its 5–10 % range."""
    air = np.asarray(z_m > LOST_ALTITUDE_M)
    at_limit = np.asarray(((duty <= DUTY_MIN + 1e-9) | (duty >= DUTY_MAX - 1e-9)).any(axis=1))
    return float(at_limit[air].mean()) if air.any() else 0.0


TABLE_SEEDS = 20  #: flights per case, as the thesis tried case c twenty times (Section 6.4.1)
MSES = ("mse_x", "mse_y", "mse_theta", "mse_phi")
MEASURES = (*MSES, "overshoot_x_m", "overshoot_y_m")  #: what a table row gives the mean and sd of


def _case_flight(job: tuple[str, int, PlantProfile, float]) -> FlightTest:
    case, seed, plant, payload_kg = job
    law, payload = CASES[case]
    return run_flight_test(law, payload_kg if payload else 0.0, seed=seed, plant=plant)


def table(seeds: Sequence[int] = range(TABLE_SEEDS), plant: PlantProfile = LAB,
          runner: Callable[..., Iterable[FlightTest]] = map, payload_kg: float = PAYLOAD_KG) -> list[TableRow]:
    """Cases a–d of Table 6.1 (no payload / ``payload_kg`` × LQR / ISMC) on ``plant``, one
    flight per seed and case: each row the mean and standard deviation of our MSEs over the
    flights, the thesis's measured ones (``thesis_*``), how many flights lost control, the
    largest hover error before the move, and every flight's MSEs. Flight s of every case
    flies the same motors and sensor noise (seed s), so the cases compare seed by seed.
    ``runner`` maps the flights (``map``, or an executor's, to fly them in parallel)."""
    seeds = list(seeds)
    jobs = [(case, seed, plant, payload_kg) for case in CASES for seed in seeds]
    flights = dict(zip([(c, s) for c, s, _, _ in jobs], runner(_case_flight, jobs)))
    rows: list[TableRow] = []
    for case, (law, carried) in CASES.items():
        payload = payload_kg if carried else 0.0
        mine = [flights[(case, seed)] for seed in seeds]
        runs = {key: [float(f[key]) for f in mine] for key in MEASURES}  # type: ignore[literal-required]
        thesis = dict(zip(MSES, THESIS_TABLE_6_1[case]))
        row = {"case": case, "controller": law, "payload_kg": payload, "seeds": seeds,
               "lost": sum(f["lost_control_s"] is not None for f in mine),
               "saturated": float(np.mean([f["saturated"] for f in mine])),
               "hover_error_m": max(f["hover_error_m"] for f in mine)}
        for key in MEASURES:
            values = np.array(runs[key])
            row.update({key: float(values.mean()), f"{key}_sd": float(values.std(ddof=1)) if len(values) > 1 else 0.0})
            if key in thesis:
                row[f"thesis_{key}"] = thesis[key]
        rows.append(cast(TableRow, {**row, "runs": runs}))
    return rows


class Claim(TypedDict):
    """One of the thesis's claims on Table 6.1 (``"b < a"``: ISMC beats LQR on MSE_x and
    MSE_y) or Fig. 6.3 (smaller overshoots), judged on the flights seed by seed."""

    claim: str
    measure: str  #: "mse" or "overshoot"
    axis: str  #: "x" or "y"
    mean_difference: float  #: mean over seeds of (ours − theirs), m² or m: below 0 where the claim holds
    p_value: float  #: one-sided paired t-test that the difference is below 0
    holds: bool  #: p < 0.05: the claim holds with 95 % confidence


#: Section 6.4.1's: ISMC beats LQR, even with the payload, and with the payload the most;
#: and Fig. 6.3's "smaller overshoots are obtained" by the ISMC
CLAIMS = (("b < a", "b", "a", "mse"), ("d < a", "d", "a", "mse"), ("d < c", "d", "c", "mse"),
          ("b < a", "b", "a", "overshoot"))


def claims(rows: Sequence[TableRow]) -> list[Claim]:
    """The thesis's claims b < a, d < a and d < c on MSE_x and MSE_y, and b < a on the
    overshoots, each a one-sided paired t-test over the seeds (scipy.stats.ttest_rel) at 95 %."""
    from scipy.stats import ttest_rel

    by_case = {r["case"]: r for r in rows}
    out: list[Claim] = []
    for name, better, worse, measure in CLAIMS:
        for axis in ("x", "y"):
            key = f"mse_{axis}" if measure == "mse" else f"overshoot_{axis}_m"
            ours, theirs = (np.array(by_case[c]["runs"][key]) for c in (better, worse))
            p = float(ttest_rel(ours, theirs, alternative="less").pvalue) if len(ours) > 1 else math.nan
            out.append({"claim": name, "measure": measure, "axis": axis,
                        "mean_difference": float(np.mean(ours - theirs)), "p_value": p, "holds": bool(p < 0.05)})
    return out
