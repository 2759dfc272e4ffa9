"""The single-quadrotor flight test of Section 6.4.1 (Table 6.1) as a pure function.

The vehicle takes off from the floor under (−0.78, −0.65) at t = 0 to hover at
(−0.78, −0.65, 0.3) m; at ``MOVE_AT_S`` it is sent "Move to x_d", a step of the setpoint
to (0.3, 0.3, 0.3) m, and hovers there until ``END_S``. The MSEs are taken, as in the
thesis, over the 200 Hz samples from the move command on, of what the lab would log (the
measured position and angles): MSE_x = mean (x − x_d)², MSE_θ = mean (θ − θ_d(k))² with
θ_d(k) the outer loop's reference at sample k, and likewise for y and φ.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from mission.linear_agents import QballX4
from mission.vocabulary import Controller
from sitl.flight import CONTROL_RATE_HZ, FLY, FlightController, Setpoint
from sitl.quadrotor import LAB_NOISE, PHYSICS_DT_S, Payload, Quadrotors, SensorNoise, Sensors

START_ENU_M = (-0.78, -0.65, 0.3)
TARGET_ENU_M = (0.3, 0.3, 0.3)
MOVE_AT_S = 10.0  #: take-off and hover at the start point before this
END_S = 25.0  #: 15 s of recorded flight after the move
PAYLOAD_KG = 0.17  #: 12.1 % of the vehicle's mass
#: On the crossbeam circle (radius l) halfway between motors 1 (front) and 4 (right).
PAYLOAD_OFFSET_M = (0.1414, -0.1414, 0.0)

#: Table 6.1, measured in the lab: case → (MSE_x, MSE_y, MSE_θ, MSE_φ).
THESIS_TABLE_6_1 = {
    "a": (0.1855, 0.1457, 0.0026, 0.0023),
    "b": (0.1455, 0.1123, 0.0020, 0.0018),
    "c": (0.3071, 0.2165, 0.0090, 0.0054),
    "d": (0.1666, 0.1125, 0.0047, 0.0040),
}
CASES = {"a": (Controller.LQR, 0.0), "b": (Controller.ISMC, 0.0), "c": (Controller.LQR, PAYLOAD_KG),
         "d": (Controller.ISMC, PAYLOAD_KG)}


def simulate(
    quad: Quadrotors,
    sensors: Sensors,
    controller: FlightController,
    setpoint: Callable[[float], Setpoint],
    end_s: float,
    substeps: int = round(1.0 / (CONTROL_RATE_HZ * PHYSICS_DT_S)),
) -> dict[str, np.ndarray]:
    """Fly from t = 0 to ``end_s``: at each 200 Hz sample measure, update the controller
    and hold its duties over ``substeps`` physics steps. Returns the per-sample series
    ``t`` (T,), ``pos`` and ``euler`` (measured, (T, n, 3)), ``attitude_ref`` (θ_d, φ_d),
    ``sigma`` ((T, n, 2)) and ``duty`` ((T, n, 4)); the vehicles are left at ``end_s``."""
    dt = substeps * PHYSICS_DT_S
    steps = round(end_s / dt)
    n = quad.n
    t_s, pos, euler, duty_log, refs, sigma = [], [], [], [], [], []
    for k in range(steps):
        t = k * dt
        meas = sensors.measure(t, quad)
        duty = controller.update(t, meas, setpoint(t))
        quad.step(t, duty, substeps=substeps)
        t_s.append(t)
        pos.append(meas.pos_enu_m)
        euler.append(meas.euler_rad)
        duty_log.append(duty)
        refs.append(controller.state.attitude_ref)
        sigma.append(controller.state.sigma)

    def per_vehicle(rows: list) -> np.ndarray:
        a = np.array(rows, dtype=float)
        return a[:, None, :] if a.ndim == 2 else a.transpose(0, 2, 1)

    return {
        "t": np.array(t_s),
        "pos": np.array(pos).reshape(steps, n, 3),
        "euler": np.array(euler).reshape(steps, n, 3),
        "attitude_ref": per_vehicle(refs),
        "sigma": per_vehicle(sigma),
        "duty": np.array(duty_log).reshape(steps, n, 4),
    }


def run_flight_test(
    controller: Controller = Controller.LQR,
    payload_kg: float = 0.0,
    payload_offset_m: tuple[float, float, float] = PAYLOAD_OFFSET_M,
    seed: int = 0,
    noise: SensorNoise = LAB_NOISE,
    series: bool = False,
    params: QballX4 = QballX4(),
) -> dict[str, Any]:
    """The waypoint test of Section 6.4.1 with ``controller`` ("lqr" or "ismc") and a
    payload unknown to it. ``seed`` draws the sensor noise.

    Returns ``mse_x``, ``mse_y``, ``mse_theta``, ``mse_phi`` (m², rad²), ``duty_min`` and
    ``duty_max`` over the flight, ``max_tilt_rad`` (largest |θ| or |φ| after the move),
    ``hover_error_m`` (distance from the start point just before the move),
    ``final_pos_enu_m``, and with ``series`` the time series of :func:`simulate`.
    """
    quad = Quadrotors(1, params, Payload(payload_kg, tuple(payload_offset_m)),
                      pos_enu_m=(START_ENU_M[0], START_ENU_M[1], 0.0))
    fc = FlightController(1, controller, params)
    sensors = Sensors(1, noise, seed=seed)
    hover, move = Setpoint(np.array(START_ENU_M), 0.0, FLY), Setpoint(np.array(TARGET_ENU_M), 0.0, FLY)
    log = simulate(quad, sensors, fc, lambda t: move if t >= MOVE_AT_S else hover, END_S)
    after = log["t"] >= MOVE_AT_S
    pos, euler, ref = log["pos"][after, 0], log["euler"][after, 0], log["attitude_ref"][after, 0]
    err = pos - np.array(TARGET_ENU_M)
    before = np.flatnonzero(~after)[-1]
    out: dict[str, Any] = {
        "mse_x": float(np.mean(err[:, 0] ** 2)),
        "mse_y": float(np.mean(err[:, 1] ** 2)),
        "mse_theta": float(np.mean((euler[:, 1] - ref[:, 0]) ** 2)),
        "mse_phi": float(np.mean((euler[:, 0] - ref[:, 1]) ** 2)),
        "duty_min": float(log["duty"].min()),
        "duty_max": float(log["duty"].max()),
        "max_tilt_rad": float(np.abs(euler[:, :2]).max()),
        "hover_error_m": float(np.linalg.norm(log["pos"][before, 0] - np.array(START_ENU_M))),
        "final_pos_enu_m": tuple(float(v) for v in log["pos"][-1, 0]),
    }
    if series:
        out["series"] = log
    return out


def table(seed: int = 0) -> list[dict[str, Any]]:
    """Cases a–d of Table 6.1 (no payload / 0.17 kg × LQR / ISMC), each row with our MSEs,
    the thesis's measured ones (``thesis_*``), and our hover error before the move."""
    rows = []
    for case, (law, payload) in CASES.items():
        result = run_flight_test(law, payload, seed=seed)
        row = {"case": case, "controller": law, "payload_kg": payload, "hover_error_m": result["hover_error_m"]}
        for key, value in zip(("x", "y", "theta", "phi"), THESIS_TABLE_6_1[case]):
            row[f"mse_{key}"] = result[f"mse_{key}"]
            row[f"thesis_mse_{key}"] = value
        rows.append(row)
    return rows
