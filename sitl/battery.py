"""Battery packs of the Qball-X4 and the Qbot (thesis Section 2.2.3, Table 2.2), pure.

Model, per pack of ``cells`` cells in series (all cells alike, no imbalance):

- state of charge by coulomb counting, ``soc = soc_0 − consumed / capacity`` (kept ≥ 0);
- open-circuit voltage ``OCV(soc) = cells · v_cell(soc)``, with ``v_cell`` a piecewise-linear
  rest-voltage curve per chemistry (:data:`LIPO`, :data:`NIMH`: *our* tables, after the usual
  hobby charts, not measured on the lab's packs);
- terminal voltage under load ``V = OCV(soc) − I · R`` (internal resistance, constant);
- a lumped temperature, ``C dT/dt = I² R − (T − T_ambient) / R_th``, solved exactly per step.

Thresholds are judged on the terminal voltage low-passed with time constant ``filter_s`` (a
throttle punch of a fraction of a second does not trip them), and they *latch*: once the
warning or the failsafe has tripped it stays set (and ``charge_state`` never goes back up)
even when the voltage rebounds as the load drops, as PX4's battery levels do, until
:meth:`Battery.reset`.

Quadrotor (Section 2.2.3): two 3-cell 2500 mAh LiPos, one for the front/back motor pair and
one for the left/right pair. "Batteries should always be charged and used in pairs" and the
HiQ has one battery-voltage input, so we model them as one 3S pack of 5000 mAh (3S2P): with
the mixer's equal share of thrust between the pairs in hover the two packs drain alike, and
yaw manoeuvres move only a small share of the load from one pair to the other. Warning at
10.8 V (the thesis's); failsafe at 10.2 V, *before* the 10 V line the thesis says the packs
must never go under. Below 10.2 V the pack is on the steep knee of its curve, where at hover
current the loaded voltage falls about 0.03 V/s: a landing from a metre or two takes a few
seconds, so a vehicle that starts landing at 10.2 V touches down at about 10.1 V, before 10 V.

Ground robot (Table 2.2): the iRobot Create's "APS 3000 Ni-MH Battery/14.4 V, 3000 mAh",
12 NiMH cells. Its thresholds are the quadrotor's in proportion to the nominal voltage:
warning 14.4 · 10.8/11.1 ≈ 14.0 V, failsafe 14.4 · 10.2/11.1 ≈ 13.2 V (1.17 and 1.10 V per
cell, at the knee of the NiMH curve).

Currents: :func:`quad_current_a` from the motor inputs u_i of (5.12), :func:`rover_current_a`
from the wheel speeds. The quadrotor's is calibrated so that a hovering Qball-X4 on full packs
reaches the warning after about 7.6 min (with 39 % left: 0.6 V of sag puts 10.8 V on the
flat middle of the LiPo curve) and the failsafe after about 12 min, with 5 % left (see
:data:`QUAD_HOVER_MOTOR_A`).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from mission.dialect import concord as mavlink
from mission.vocabulary import Kind

CHARGE_OK = mavlink.MAV_BATTERY_CHARGE_STATE_OK
CHARGE_LOW = mavlink.MAV_BATTERY_CHARGE_STATE_LOW
CHARGE_CRITICAL = mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL
CHARGE_EMERGENCY = mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY


@dataclass(frozen=True)
class Chemistry:
    """A cell chemistry: rest voltage per cell (V) against state of charge (0..1), piecewise linear."""

    name: str
    soc: tuple[float, ...]  #: increasing, from 0 to 1
    cell_v: tuple[float, ...]  #: rest voltage of one cell at each ``soc``, V, increasing
    empty_cell_v: float  #: loaded cell voltage below which the pack is being damaged, V

    def __post_init__(self) -> None:
        if len(self.soc) != len(self.cell_v) or self.soc[0] != 0.0 or self.soc[-1] != 1.0:
            raise ValueError("a discharge curve runs from soc 0 to soc 1, one voltage per point")
        if np.any(np.diff(self.soc) <= 0) or np.any(np.diff(self.cell_v) <= 0):
            raise ValueError("a discharge curve increases strictly with the state of charge")

    def open_circuit_cell_v(self, soc: float) -> float:
        """Rest voltage of one cell at state of charge ``soc`` (clipped to 0..1), V.

        Interpolated with floats (``bisect``), not numpy: it runs at every control tick."""
        xs, ys = self.soc, self.cell_v
        if soc <= 0.0:
            return ys[0]
        if soc >= 1.0:
            return ys[-1]
        i = bisect.bisect_right(xs, soc)
        return ys[i - 1] + (ys[i] - ys[i - 1]) * (soc - xs[i - 1]) / (xs[i] - xs[i - 1])


#: LiPo rest voltage per cell (ours, after the common hobby tables): 4.20 V full, a flat
#: 3.7–3.9 V middle, a knee below 10 % and 3.27 V empty.
LIPO = Chemistry(
    "LiPo",
    (0.0, 0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 1.0),
    (3.27, 3.61, 3.69, 3.73, 3.77, 3.80, 3.84, 3.87, 3.95, 4.02, 4.11, 4.20),
    empty_cell_v=3.0,  # the thesis: below 3.0 V per cell the pack may not take a charge again
)

#: NiMH rest voltage per cell (ours): 1.40 V fresh off the charger, a 1.2–1.3 V plateau,
#: the knee below 10 % and 1.0 V empty.
NIMH = Chemistry(
    "NiMH",
    (0.0, 0.05, 0.10, 0.20, 0.40, 0.60, 0.80, 0.90, 1.0),
    (1.00, 1.10, 1.17, 1.21, 1.24, 1.26, 1.29, 1.33, 1.40),
    empty_cell_v=0.9,
)


@dataclass(frozen=True)
class BatteryPack:
    """A pack: chemistry, cells in series, capacity, internal resistance, default thresholds, heat."""

    chemistry: Chemistry
    cells: int
    capacity_mah: float
    cell_resistance_ohm: float  #: per series cell (parallel strings folded in), Ω
    warn_cell_v: float  #: default warning threshold per cell (loaded, filtered), V
    failsafe_cell_v: float  #: default failsafe threshold per cell, V
    heat_capacity_j_per_k: float = 400.0  #: C of the lumped thermal model, J/K
    thermal_resistance_k_per_w: float = 1.5  #: R_th to the ambient air, K/W

    @property
    def resistance_ohm(self) -> float:
        """R of V = OCV − I R: cells · cell resistance, Ω."""
        return self.cells * self.cell_resistance_ohm

    @property
    def warn_v(self) -> float:
        """The default warning threshold of the pack, V."""
        return self.cells * self.warn_cell_v

    @property
    def failsafe_v(self) -> float:
        """The default failsafe threshold of the pack, V."""
        return self.cells * self.failsafe_cell_v


#: The Qball-X4's two 3S 2500 mAh LiPos as one 3S2P pack: each pack ~12 mΩ per cell plus
#: leads, the pair in parallel ~8.3 mΩ per cell, 25 mΩ for the pack (0.6 V of sag at hover).
QBALL_X4_PACK = BatteryPack(LIPO, 3, 5000.0, 0.025 / 3, 10.8 / 3, 10.2 / 3, 380.0, 1.5)

#: The Qbot's iRobot Create APS 3000 NiMH pack, 12 cells, 14.4 V nominal, 3000 mAh.
QBOT_PACK = BatteryPack(NIMH, 12, 3000.0, 0.015, 14.0 / 12, 13.2 / 12, 600.0, 2.0)



def pack_for(kind: str) -> BatteryPack:
    """The pack of a ``kind`` ("quad" or "rover") vehicle: :data:`QBALL_X4_PACK` or :data:`QBOT_PACK`."""
    if kind not in (Kind.QUAD, Kind.ROVER):
        raise ValueError(f"vehicle kind is 'quad' or 'rover', not {kind!r}")
    return QBALL_X4_PACK if kind == Kind.QUAD else QBOT_PACK


# --- the loads -------------------------------------------------------------------------

# Copies of sitl.quadrotor.INPUT_MAX and of m g / (4 K_m) for the bare QballX4 (the tests check
# them): importing those modules would pull numba, scipy and python-control into this one.
_INPUT_MAX = 0.05  #: u_i at full throttle
_HOVER_INPUT = 1.4 * 9.81 / (4.0 * 120.0)  #: u_i of the bare Qball-X4 in hover, ≈ 0.0286
#: Current of one motor at the bare Qball-X4's hover input, A. Calibration: with
#: :data:`QUAD_AVIONICS_A` the hovering vehicle draws 23.8 A (about 5.6 g of thrust per W per
#: motor for the Park 480 with an APC 10x4.7 on 3S, plausible for partial throttle inside a
#: cage), which on :data:`QBALL_X4_PACK` gives the warning (10.8 V) at about 7.6 min and the
#: failsafe (10.2 V) at about 12.0 min (``tests/test_battery.py`` checks both).
QUAD_HOVER_MOTOR_A = 5.75
QUAD_AVIONICS_A = 0.8  #: HiQ DAQ, Gumstix, WiFi and sonar, A
ROBOT_IDLE_A = 0.5  #: the Qbot standing still: Gumstix, camera, sensors, the Create's own board, A
ROBOT_WHEEL_A_PER_MPS = 1.0  #: extra current per m/s of each wheel's speed, A/(m/s)


def quad_current_a(
    inputs: Sequence[float] | np.ndarray,
    hover_motor_a: float = QUAD_HOVER_MOTOR_A,
    avionics_a: float = QUAD_AVIONICS_A,
) -> float:
    """Battery current of the Qball-X4 for its four motor inputs u_i = duty − 0.05 of (5.12), A.

    Each motor draws ``hover_motor_a · (u_i / u_hover)^{3/2}``: thrust is proportional to u_i
    (5.12) and, by momentum theory, a propeller's power grows as thrust^{3/2} (ESC and motor
    efficiency taken constant). u_i is clipped to [0, 0.05]; u_hover = m g / (4 K_m) of the
    bare vehicle, so a payload, which needs more thrust, draws more current.
    """
    total = 0.0
    for u in inputs:  # floats, not numpy: four values at every control tick
        total += (min(max(float(u), 0.0), _INPUT_MAX) / _HOVER_INPUT) ** 1.5
    return avionics_a + hover_motor_a * total


#: the current a quadrotor's sag is taken at: the bare Qball-X4's in hover, A (:func:`thrust_sag`)
QUAD_HOVER_A = QUAD_AVIONICS_A + 4.0 * QUAD_HOVER_MOTOR_A


def thrust_sag(battery: Battery, hover_a: float = QUAD_HOVER_A) -> float:
    """What the pack's discharge leaves of every motor's thrust, (V / V_0)², a gain on K_m.

    The ESC's PWM chops the pack voltage, the motor's speed follows Kv × voltage and a
    propeller's thrust its speed squared. V is the terminal voltage of ``battery`` at the
    bare vehicle's hover current ``hover_a`` at its present charge, V_0 that of the same pack
    full, where K_m holds. The voltage is taken at the hover current, not at the
    instantaneous one, because K_m is a line through hover of a thrust curve measured on a
    loaded pack: the pack's extra drop at full throttle is part of that curve's top, which
    the line already under-states (a propeller's thrust grows faster than linearly with
    throttle). What the line lacks is the slow fall of the open-circuit voltage over a
    flight: on a full pack 3.5 % of thrust in the first minute of hover (the top of the LiPo
    curve is steep), 19 % by the warning (10.8 V, after 7.6 min).
    """
    pack = battery.pack
    drop = hover_a * pack.resistance_ohm
    full = pack.cells * pack.chemistry.open_circuit_cell_v(1.0) - drop
    return max(0.0, (battery.open_circuit_v - drop) / full) ** 2


def rover_current_a(
    wheel_abs_mps: float,
    idle_a: float = ROBOT_IDLE_A,
    a_per_mps: float = ROBOT_WHEEL_A_PER_MPS,
) -> float:
    """Battery current of the Qbot for wheel speeds with ``|v_l| + |v_r|`` = ``wheel_abs_mps``, A.

    ``idle_a + a_per_mps · (|v_l| + |v_r|)``: 0.5 A standing, 1.5 A with both wheels at the
    0.5 m/s limit (the warning after 1.7 h and the failsafe after 1.9 h on :data:`QBOT_PACK`).
    """
    return float(idle_a + a_per_mps * abs(wheel_abs_mps))


# --- the battery -----------------------------------------------------------------------


@dataclass(frozen=True)
class BatteryState:
    """A battery snapshot in SI units; ``charge_state`` is a MAV_BATTERY_CHARGE_STATE."""

    voltage_v: float
    current_a: float
    remaining: float  #: 0..1
    consumed_mah: float
    cell_voltages_v: tuple[float, ...]
    charge_state: int
    temperature_c: float = 25.0


class Battery:
    """One pack discharged by the current the vehicle draws; pure (time passed in).

    Parameters
    ----------
    pack
        The hardware: :data:`QBALL_X4_PACK` or :data:`QBOT_PACK`.
    warn_v, failsafe_v
        Thresholds on the (filtered) terminal voltage, V (BAT_WARN_V, BAT_FS_V), finite and
        ≥ 0; None takes the pack's per-cell defaults times ``cells``. A failsafe_v at or
        above warn_v is allowed: the failsafe then trips with no warning before it.
    capacity_mah, cells
        Override the pack's capacity (BAT1_CAPACITY) and cell count (BAT1_N_CELLS).
    soc
        State of charge at the start, 0..1.
    ambient_c
        Air and initial pack temperature, °C.
    filter_s
        Time constant of the low-pass on the voltage the thresholds see, s (0: none).
    """

    def __init__(
        self,
        pack: BatteryPack = QBALL_X4_PACK,
        warn_v: float | None = None,
        failsafe_v: float | None = None,
        capacity_mah: float | None = None,
        cells: int | None = None,
        soc: float = 1.0,
        ambient_c: float = 25.0,
        filter_s: float = 1.0,
    ) -> None:
        if not 0.0 <= soc <= 1.0:
            raise ValueError(f"state of charge must be in [0, 1], got {soc!r}")
        if not filter_s >= 0.0:
            raise ValueError(f"filter_s must not be negative, got {filter_s!r}")
        self.filter_s = float(filter_s)
        self.pack = pack
        self._decay = (1.0, 1.0)
        self.ambient_c = float(ambient_c)
        self.reconfigure(capacity_mah=capacity_mah, cells=cells, warn_v=warn_v, failsafe_v=failsafe_v)
        self.reset(soc)

    def reconfigure(
        self,
        capacity_mah: float | None = None,
        cells: int | None = None,
        warn_v: float | None = None,
        failsafe_v: float | None = None,
    ) -> None:
        """Change settings (e.g. after a PARAM_SET), keeping the charge consumed and the latches.

        ``warn_v``/``failsafe_v`` None keep the present thresholds (at construction: the
        pack's per-cell defaults). ValueError, with nothing changed, on unusable values.
        """
        pack = self.pack
        if capacity_mah is not None:
            if not (math.isfinite(capacity_mah) and capacity_mah > 0.0):
                raise ValueError(f"battery capacity must be a positive number of mAh, got {capacity_mah!r}")
            pack = replace(pack, capacity_mah=float(capacity_mah))
        if cells is not None:
            if not (isinstance(cells, (int, float)) and math.isfinite(cells) and cells == int(cells)
                    and 1 <= cells <= 16):
                raise ValueError(f"a pack has 1 to 16 cells, got {cells!r}")
            pack = replace(pack, cells=int(cells))
        warn = getattr(self, "warn_v", pack.warn_v) if warn_v is None else warn_v
        fs = getattr(self, "failsafe_v", pack.failsafe_v) if failsafe_v is None else failsafe_v
        for what, v in (("warning", warn), ("failsafe", fs)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"battery {what} voltage must be a number ≥ 0 V, got {v!r}")
        self.pack, self.warn_v, self.failsafe_v = pack, float(warn), float(fs)

    def reset(self, soc: float = 1.0) -> None:
        """A freshly charged (or ``soc``-charged) pack at ambient temperature; latches cleared."""
        self._soc0 = float(soc)
        self.consumed_mah = 0.0
        self.current_a = 0.0
        self.temperature_c = self.ambient_c
        self._level = CHARGE_OK
        self.filtered_v = self.voltage_v
        self._judge(self.remaining)

    @property
    def pack(self) -> BatteryPack:
        """The hardware (setting it takes the new pack's constants from the next step on)."""
        return self._pack

    @pack.setter
    def pack(self, pack: BatteryPack) -> None:
        self._pack = pack
        #: what a step takes of the pack, read once (it runs at every control tick): cells,
        #: the cell's OCV curve, R, R_th, capacity and the empty voltage of the pack
        self._terms = (pack.cells, pack.chemistry.open_circuit_cell_v, pack.resistance_ohm,
                       pack.thermal_resistance_k_per_w, pack.capacity_mah, pack.cells * pack.chemistry.empty_cell_v)
        self._decay_dt: float | None = None  # (the thermal constants come with the pack)

    @property
    def remaining(self) -> float:
        """State of charge by coulomb counting, 0..1."""
        return self._charge_after(self.consumed_mah)

    def _charge_after(self, consumed_mah: float) -> float:
        """The state of charge once ``consumed_mah`` is drawn, 0..1."""
        x = self._soc0 - consumed_mah / self._terms[4]
        return (x if x < 1.0 else 1.0) if x > 0.0 else 0.0  # (min(1, max(0, x)) without the calls; NaN: 0)

    @property
    def open_circuit_v(self) -> float:
        """OCV(soc): the pack's rest voltage at its present charge, V."""
        return self._open_circuit_v(self.remaining)

    def _open_circuit_v(self, remaining: float) -> float:
        """OCV at state of charge ``remaining``, V."""
        terms = self._terms
        return terms[0] * terms[1](remaining)

    @property
    def voltage_v(self) -> float:
        """Terminal voltage under the present current, OCV − I R (not below 0), V."""
        return self._terminal_v(self.remaining)

    def _terminal_v(self, remaining: float) -> float:
        """:attr:`voltage_v` at state of charge ``remaining`` (what :meth:`step` has at hand)."""
        terms = self._terms
        v = terms[0] * terms[1](remaining) - self.current_a * terms[2]
        return v if v > 0.0 else 0.0

    def step(self, dt_s: float, current_a: float) -> None:
        """Draw ``current_a`` (A, negative clipped to 0: no charger here) for ``dt_s`` seconds."""
        current = float(current_a)
        if not (0.0 <= dt_s < math.inf and -math.inf < current < math.inf):  # (NaN fails both)
            raise ValueError(f"battery step needs a finite dt_s ≥ 0 and current, got {dt_s!r}, {current_a!r}")
        current = self.current_a = current if current > 0.0 else 0.0
        consumed = self.consumed_mah = self.consumed_mah + current * dt_s / 3.6
        _, _, r, r_th, _, _ = self._terms
        t_inf = self.ambient_c + current**2 * r * r_th
        heat_keep, filter_keep = self._decay if self._decay_dt == dt_s else self._decays(dt_s)
        self.temperature_c = t_inf + (self.temperature_c - t_inf) * heat_keep
        remaining = self._charge_after(consumed)  # (once a tick: the voltage and the judgement need it)
        v = self._terminal_v(remaining)
        self.filtered_v = v + (self.filtered_v - v) * filter_keep
        self._judge(remaining)

    def _decays(self, dt_s: float) -> tuple[float, float]:
        """exp(−dt/τ) of the thermal model and of the voltage filter (kept for the next steps: dt is the tick)."""
        tau = self.pack.thermal_resistance_k_per_w * self.pack.heat_capacity_j_per_k
        keep = math.exp(-dt_s / self.filter_s) if self.filter_s > 0.0 else 0.0
        self._decay_dt, self._decay = dt_s, (math.exp(-dt_s / tau), keep)
        return self._decay

    def _judge(self, remaining: float) -> None:
        """Latch the charge state the filtered voltage and the charge ``remaining`` say."""
        v = self.filtered_v
        if v < self._terms[5] or remaining <= 0.0:
            level = CHARGE_EMERGENCY
        elif v < self.failsafe_v:
            level = CHARGE_CRITICAL
        elif v < self.warn_v:
            level = CHARGE_LOW
        else:
            level = CHARGE_OK
        if level > self._level:
            self._level = level

    @property
    def charge_state(self) -> int:
        """MAV_BATTERY_CHARGE_STATE: OK, LOW (warning), CRITICAL (failsafe), EMERGENCY (empty)."""
        return self._level

    @property
    def warning(self) -> bool:
        """The voltage has gone below ``warn_v`` (latched)."""
        return self._level >= CHARGE_LOW

    @property
    def failsafe(self) -> bool:
        """The voltage has gone below ``failsafe_v`` (latched: a rebound does not clear it)."""
        return self._level >= CHARGE_CRITICAL

    @property
    def state(self) -> BatteryState:
        """The snapshot the telemetry reports."""
        v = self.voltage_v
        cells = self.pack.cells
        return BatteryState(v, self.current_a, self.remaining, self.consumed_mah,
                            (v / cells,) * cells, self._level, self.temperature_c)
