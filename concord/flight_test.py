"""``concord flight-test``: the Section 6.4.1 single-quadrotor waypoint test (Table 6.1).

One flight (``--controller``, ``--payload-kg``, ``--plant``; ``--plot`` its time responses), or
with ``--table`` cases a–d over ``--seeds`` seeded flights each (20, as the thesis tried case c
twenty times), flown in parallel on the machine's cores: each MSE's mean ± standard deviation
beside the thesis's measured value, the flights that lost control, and the thesis's claims
b < a, d < a and d < c judged seed by seed (:func:`sitl.waypoint_trial.claims`); ``--payload-kg``
then sets cases c and d's payload and ``--latency-ms`` OptiTrack's latency.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from concord.args import whole_number_in
from mission.command_line import emit, json_ready, json_text
from mission.vocabulary import Controller
from mission.wire.vehicle_args import argument_type, payload_mass, payload_offset

MAX_SEEDS = 1000  #: flights per case at most (four cases: 4000 flights, about an hour on two cores)


def add_flight_test_parser(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``concord flight-test`` to the ``concord`` subcommands."""
    flight = commands.add_parser(
        "flight-test",
        help="the Section 6.4.1 single-quadrotor waypoint test (Table 6.1)",
        description="Hover at (−0.78, −0.65, 0.3), then go to (0.3, 0.3, 0.3); MSEs from the move on.",
    )
    flight.add_argument("--controller", choices=(Controller.LQR, Controller.ISMC), default=Controller.ISMC,
                        help="flight controller")
    flight.add_argument("--payload-kg", type=argument_type(payload_mass), default=0.0, metavar="M",
                        help="payload mass, kg")
    flight.add_argument(
        "--payload-offset", type=argument_type(payload_offset), metavar="X,Y,Z",
        help="payload position in the body frame (FLU), m (default: the plant's, on the cage for lab)"
    )
    flight.add_argument("--json", action="store_true", help="print one JSON object")
    flight.add_argument("--plot", metavar="FILE.png", help="write the time responses as a PNG")
    flight.add_argument("--table", action="store_true",
                        help="run cases a–d beside Table 6.1, --seeds flights each (mean ± standard deviation)")
    flight.add_argument("--seeds", type=whole_number_in(1, MAX_SEEDS), default=20, metavar="N",
                        help="with --table: flights per case, seeds 0 … N−1 (default 20); --payload-kg then sets "
                        "cases c and d's payload (default 0.17 kg)")
    flight.add_argument("--plant", choices=("lab", "ideal"), default="lab",
                        help="lab: OptiTrack frames and latency, motor mismatch, battery sag, payload on the cage; "
                             "ideal: none of these")
    flight.add_argument("--latency-ms", type=argument_type(latency_ms), metavar="MS",
                        help="OptiTrack's latency instead of the plant's (lab: 20 ms; ideal: 0), ms")
    flight.set_defaults(run=flight_test_command)
    return flight


def latency_ms(text: str) -> float:
    """``--latency-ms``: a latency from 0 to 1000 ms (ValueError with the reason)."""
    value = float(text)
    if not 0.0 <= value <= 1000.0:
        raise ValueError(f"the latency is 0–1000 ms, got {text}")
    return value


def print_table(rows: list, verdicts: list, plant: str, laws: dict) -> None:
    """What the two laws are, then Table 6.1 as mean ± sd over the flights beside the
    thesis's, the losses and the claims."""
    n = len(rows[0]["seeds"])
    emit(f"both at {laws['rate_hz']:g} Hz on the same plant: LQR u = u_o = −F X_e (6.7); ISMC u = u_o + u_n (6.3), "
         f"u_n = −ρ (G B)⁻¹ σ / (‖σ‖ + δ), ρ = {laws['rho']:g}, δ = {laws['delta']:g}")
    for axis in ("x", "y"):
        emit(f"  F_{axis} = [{', '.join(f'{v:.4g}' for v in laws['F_' + axis])}]  on X_e = "
             f"[{axis} − {axis}_d, {axis}̇, {'θ − θ_d, θ̇' if axis == 'x' else 'φ − φ_d, φ̇'}, p]")
    emit(f"Table 6.1 (MSE from the move command on), {plant} plant, {n} seeded flights per case: "
         "mean ± standard deviation / the thesis's measured")
    emit("case  controller  payload   MSE_x                     MSE_y                     "
         "MSE_θ                     MSE_φ                     lost control  saturated")
    for r in rows:
        cells = "  ".join(f"{r[k]:.4f} ± {r[k + '_sd']:.4f} / {r['thesis_' + k]:.4f}"
                          for k in ("mse_x", "mse_y", "mse_theta", "mse_phi"))
        emit(f"{r['case']:>4}  {r['controller']:>10}  {r['payload_kg']:4.2f} kg  {cells}  {r['lost']:>4} of {n:<4}"
             f"  {100 * r['saturated']:.2f} %")
    emit("saturated: the share of 200 Hz samples in the air with a motor at 5 % or 10 % duty (the mixer "
         "then keeps the pitch and roll pairs, PX4's order)")
    emit("overshoot past x_d, y_d (Fig. 6.3), mean ± standard deviation: " + ";  ".join(
        f"{r['case']} {1e3 * r['overshoot_x_m']:.1f} ± {1e3 * r['overshoot_x_m_sd']:.1f} / "
        f"{1e3 * r['overshoot_y_m']:.1f} ± {1e3 * r['overshoot_y_m_sd']:.1f} mm" for r in rows))
    emit("the thesis's claims, paired by seed (one-sided t-test, 95 %):")
    for c in verdicts:
        verdict = "holds" if c["holds"] else "does not hold"
        what, unit, scale = (f"MSE_{c['axis']}", "m²", 1.0) if c["measure"] == "mse" else \
            (f"the overshoot in {c['axis']}", "mm", 1e3)
        emit(f"  {c['claim']} on {what}: {verdict} (mean difference {scale * c['mean_difference']:+.4f} {unit}, "
             f"p = {c['p_value']:.3g})")


def flight_test_command(args: argparse.Namespace) -> int:
    """Run ``concord flight-test``; the exit status."""
    from sitl.waypoint_trial import PAYLOAD_KG, PLANTS, claims, comparison, run_flight_test, table

    plant = PLANTS[args.plant]
    if args.latency_ms is not None:
        plant = dataclasses.replace(plant, capture=dataclasses.replace(plant.capture, latency_s=args.latency_ms / 1e3))
    if args.table:
        payload = args.payload_kg if args.payload_kg > 0.0 else PAYLOAD_KG
        with ProcessPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            rows = table(range(args.seeds), plant, runner=pool.map, payload_kg=payload)
        verdicts, laws = claims(rows), comparison()
        if args.json:
            emit(json_text(json_ready({"plant": args.plant, "laws": laws, "rows": rows, "claims": verdicts})))
        else:
            print_table(rows, verdicts, args.plant, laws)
        return 0
    offset = args.payload_offset if args.payload_offset is not None else plant.payload_offset_m
    result = run_flight_test(args.controller, args.payload_kg, offset, plant=plant, series=args.plot is not None)
    series = result.pop("series", None)
    if args.plot and series is not None:  # (there is one when a plot is asked for)
        from concord.report import flight_test_figure

        try:
            flight_test_figure(series, Path(args.plot), f"{args.controller.upper()}, {args.plant} plant, "
                               f"payload {args.payload_kg:g} kg", result["lost_control_s"])
        except OSError as error:
            emit(f"concord: cannot write {args.plot}: {error}", sys.stderr)
            return 2
    if args.json:
        emit(json_text(json_ready(result)))
    else:
        emit(f"flight test, {args.controller.upper()}, {args.plant} plant, "
             f"payload {args.payload_kg:g} kg at {offset} m")
        for key in ("mse_x", "mse_y", "mse_theta", "mse_phi"):
            emit(f"  {key:10} {result[key]:.5f}")
        sigma = f"; |σ| (6.2) at most {result['sigma_max']:.2g} (0 at lift-off)" \
            if args.controller == Controller.ISMC else ""
        emit(f"  overshoot past x_d {1e3 * result['overshoot_x_m']:.1f} mm, "
             f"past y_d {1e3 * result['overshoot_y_m']:.1f} mm{sigma}")
        emit(f"  PWM duty {100 * result['duty_min']:.2f}–{100 * result['duty_max']:.2f} %, "
             f"a motor saturated in {100 * result['saturated']:.2f} % of the samples in the air, "
             f"max tilt {np.degrees(result['max_tilt_rad']):.1f}°, hover error {result['hover_error_m']:.4f} m")
        if result["lost_control_s"] is not None:
            emit(f"  lost control at t = {result['lost_control_s']:.1f} s (tilted past 90° or down on the floor)")
        if args.plot:
            emit(f"  figure: {args.plot}")
    return 0


__all__ = ["add_flight_test_parser", "flight_test_command", "print_table"]
