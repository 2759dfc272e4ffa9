"""Battery model (thesis Section 2.2.3): discharge, thresholds, latching, calibration."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sitl.battery as battery_module
from mission.dialect import concord as mavlink
from mission.maths.linear_agents import QballX4
from sitl.battery import (
    LIPO,
    NIMH,
    QBALL_X4_PACK,
    QBOT_PACK,
    Battery,
    BatteryState,
    Chemistry,
    pack_for,
    quad_current_a,
    rover_current_a,
)
from sitl.quadrotor import INPUT_MAX, hover_duty, motor_input

HOVER_U = hover_duty(1.4) - 0.05


def _run_until(battery: Battery, current_a: float, flag: str, dt_s: float = 0.1, limit_s: float = 1e6) -> float:
    """Seconds of ``current_a`` until ``battery.<flag>`` is set."""
    t = 0.0
    while not getattr(battery, flag):
        battery.step(dt_s, current_a)
        t += dt_s
        assert t < limit_s, f"{flag} never tripped"
    return t


def test_the_thesis_packs():
    assert (QBALL_X4_PACK.cells, QBALL_X4_PACK.capacity_mah) == (3, 5000.0)  # two 3S 2500 mAh in parallel
    quad = Battery(QBALL_X4_PACK)
    assert quad.warn_v == pytest.approx(10.8) and quad.failsafe_v == pytest.approx(10.2)
    assert quad.failsafe_v < 10.0 + 0.5 and quad.failsafe_v > 10.0  # lands before the 10 V line
    assert quad.voltage_v == pytest.approx(12.6)  # 3 × 4.20 V, full and at rest
    assert pack_for("quad") is QBALL_X4_PACK and pack_for("rover") is QBOT_PACK
    assert (QBALL_X4_PACK.warn_v, QBALL_X4_PACK.failsafe_v) == (quad.warn_v, quad.failsafe_v)
    with pytest.raises(ValueError):
        pack_for("boat")
    robot = Battery(QBOT_PACK)
    assert (QBOT_PACK.cells, QBOT_PACK.capacity_mah) == (12, 3000.0)  # APS 3000 NiMH 14.4 V
    assert robot.warn_v == pytest.approx(14.0) and robot.failsafe_v == pytest.approx(13.2)
    assert robot.warn_v == pytest.approx(14.4 * 10.8 / 11.1, abs=0.05)  # in proportion to the quad's
    assert robot.failsafe_v == pytest.approx(14.4 * 10.2 / 11.1, abs=0.05)


def test_a_hovering_qball_lasts_about_twelve_minutes():
    hover_a = quad_current_a([HOVER_U] * 4)
    assert hover_a == pytest.approx(23.8, abs=0.05)
    battery = Battery(QBALL_X4_PACK)
    to_warning = _run_until(battery, hover_a, "warning")
    to_failsafe = to_warning + _run_until(battery, hover_a, "failsafe")
    assert 7.0 * 60 < to_warning < 8.5 * 60
    assert 11.5 * 60 < to_failsafe < 12.5 * 60
    assert 10.0 < battery.voltage_v < battery.failsafe_v + 0.05
    assert battery.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL
    for _ in range(30):  # a 3 s landing at hover current stays above the thesis's 10 V
        battery.step(0.1, hover_a)
    assert battery.voltage_v > 10.0


def test_the_robot_runs_for_hours():
    assert rover_current_a(0.0) == pytest.approx(0.5)
    assert rover_current_a(abs(0.5) + abs(-0.5)) == pytest.approx(1.5)  # turning in place costs as much
    battery = Battery(QBOT_PACK)
    hours = _run_until(battery, rover_current_a(1.0), "failsafe", dt_s=1.0) / 3600
    assert 1.5 < hours < 2.0


def test_quad_current_grows_with_thrust_to_the_three_halves():
    assert quad_current_a([0.0] * 4) == pytest.approx(0.8)  # avionics only
    one = quad_current_a([HOVER_U, 0, 0, 0]) - 0.8
    assert quad_current_a([HOVER_U * 2 ** (2 / 3), 0, 0, 0]) - 0.8 == pytest.approx(2 * one)  # (2^⅔)^1.5 = 2
    assert quad_current_a([1.0] * 4) == quad_current_a([INPUT_MAX] * 4)  # clipped like the plant
    assert quad_current_a([-1.0] * 4) == pytest.approx(0.8)
    assert INPUT_MAX == battery_module._INPUT_MAX
    assert hover_duty(QballX4().mass_kg) - 0.05 == pytest.approx(battery_module._HOVER_INPUT, rel=1e-12)
    assert quad_current_a(motor_input(np.full(4, hover_duty(1.4)))) == pytest.approx(23.8, abs=0.05)


def test_warning_comes_before_the_failsafe_and_both_latch():
    battery = Battery(QBALL_X4_PACK)
    _run_until(battery, 30.0, "warning")
    assert not battery.failsafe and battery.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_LOW
    _run_until(battery, 30.0, "failsafe")
    loaded_v = battery.voltage_v
    for _ in range(100):  # the motors stop: the voltage rebounds above both thresholds
        battery.step(0.1, 0.0)
    assert battery.voltage_v > battery.warn_v > loaded_v
    assert battery.failsafe and battery.warning
    assert battery.state.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL
    battery.reset()
    assert not battery.warning and not battery.failsafe and battery.remaining == 1.0


def test_a_short_current_spike_does_not_trip_the_failsafe():
    battery = Battery(QBALL_X4_PACK, soc=0.15)
    assert not battery.warning
    battery.step(0.2, 200.0)  # 5 V of sag for 0.2 s, far below both thresholds
    assert battery.voltage_v < battery.failsafe_v
    battery.step(0.5, 10.0)
    assert not battery.failsafe


def test_an_empty_pack_is_an_emergency():
    battery = Battery(QBALL_X4_PACK, soc=0.01)
    battery.step(60.0, 20.0)
    assert battery.remaining == 0.0
    assert battery.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY
    assert battery.voltage_v >= 0.0 and battery.consumed_mah == pytest.approx(20 * 60 / 3.6)


def test_starting_on_a_low_pack_warns_at_once():
    assert Battery(QBALL_X4_PACK, soc=0.02).warning


@given(st.floats(10.0, 2000.0), st.floats(1.0, 60.0))
@settings(max_examples=25, deadline=None)
def test_half_the_capacity_lasts_half_as_long(capacity_mah, current_a):
    def time_to_failsafe(capacity):
        b = Battery(QBALL_X4_PACK, capacity_mah=capacity, filter_s=0.0)
        lo, hi = 0.0, 3.6 * capacity / current_a  # bisection on one step of constant current
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            b.reset()
            b.step(mid, current_a)
            lo, hi = (mid, hi) if not b.failsafe else (lo, mid)
        return hi

    assert time_to_failsafe(capacity_mah / 2) == pytest.approx(time_to_failsafe(capacity_mah) / 2, rel=1e-6)


@given(st.lists(st.tuples(st.floats(0.0, 2.0), st.floats(0.0, 80.0)), min_size=1, max_size=40),
       st.sampled_from([QBALL_X4_PACK, QBOT_PACK]))
@settings(max_examples=60, deadline=None)
def test_discharge_is_monotone(steps, pack):
    battery = Battery(pack)
    last = battery.state
    for dt_s, current_a in steps:
        battery.step(dt_s, current_a)
        state = battery.state
        assert isinstance(state, BatteryState)
        assert state.remaining <= last.remaining and state.consumed_mah >= last.consumed_mah
        assert state.charge_state >= last.charge_state  # levels never go back up
        assert battery.open_circuit_v <= Battery(pack, soc=last.remaining).open_circuit_v + 1e-12
        assert 0.0 <= state.remaining <= 1.0 and state.voltage_v >= 0.0
        assert len(state.cell_voltages_v) == pack.cells
        assert sum(state.cell_voltages_v) == pytest.approx(state.voltage_v)
        assert state.temperature_c >= 25.0 - 1e-9
        assert not battery.failsafe or battery.warning
        last = state


@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_open_circuit_voltage_increases_with_charge(a, b):
    for chem in (LIPO, NIMH):
        lo, hi = sorted((a, b))
        assert chem.open_circuit_cell_v(lo) <= chem.open_circuit_cell_v(hi)
    assert LIPO.open_circuit_cell_v(1.0) == 4.2 and LIPO.open_circuit_cell_v(0.0) == 3.27


def test_reconfigure_keeps_the_charge_used():
    battery = Battery(QBALL_X4_PACK)
    battery.step(360.0, 10.0)  # 1000 mAh
    assert battery.remaining == pytest.approx(0.8)
    battery.reconfigure(capacity_mah=2000.0, warn_v=11.0, failsafe_v=10.5)
    assert battery.remaining == pytest.approx(0.5) and battery.consumed_mah == pytest.approx(1000.0)
    assert (battery.warn_v, battery.failsafe_v) == (11.0, 10.5)
    battery.reconfigure(cells=4)
    assert battery.open_circuit_v == pytest.approx(4 * LIPO.open_circuit_cell_v(0.5))


@pytest.mark.parametrize(
    "kwargs",
    [dict(capacity_mah=0.0), dict(capacity_mah=math.nan), dict(cells=0), dict(cells=17), dict(cells=2.5),
     dict(cells=math.nan), dict(warn_v=math.inf), dict(failsafe_v=-1.0), dict(soc=1.5), dict(filter_s=-1.0)],
)
def test_unusable_settings_are_refused_clearly(kwargs):
    with pytest.raises(ValueError):
        Battery(QBALL_X4_PACK, **kwargs)


def test_a_failsafe_above_the_warning_trips_both_at_once():
    battery = Battery(QBALL_X4_PACK, warn_v=10.0, failsafe_v=10.5)
    _run_until(battery, 30.0, "failsafe")
    assert battery.warning and battery.voltage_v > 10.0


def test_a_refused_reconfigure_changes_nothing():
    battery = Battery(QBALL_X4_PACK)
    with pytest.raises(ValueError, match="failsafe"):
        battery.reconfigure(capacity_mah=100.0, failsafe_v=math.nan)
    assert battery.pack.capacity_mah == 5000.0 and battery.warn_v == pytest.approx(10.8)


def test_bad_steps_are_refused():
    battery = Battery()
    for dt_s, current_a in [(-1.0, 1.0), (math.nan, 1.0), (1.0, math.inf)]:
        with pytest.raises(ValueError):
            battery.step(dt_s, current_a)
    battery.step(1.0, -5.0)  # no charger: a negative draw counts as none
    assert battery.consumed_mah == 0.0


def test_chemistry_curves_must_increase():
    with pytest.raises(ValueError):
        Chemistry("bad", (0.0, 0.5, 1.0), (3.0, 2.9, 4.0), 2.5)
    with pytest.raises(ValueError):
        Chemistry("bad", (0.0, 1.0), (3.0,), 2.5)
