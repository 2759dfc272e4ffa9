"""A host's quadrotors' flight controllers updated together (:class:`FlightRows`): one
kernel call of :mod:`sitl.flight` for every controller of one
:meth:`sitl.flight.FlightController.batch_key`, the same duties as each alone."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sitl.flight import FlightController, Setpoint, _per_vehicle, _run


def _stacked(values: Sequence, cols: int = 0, made: dict | None = None) -> np.ndarray:
    """One-vehicle setpoint fields (floats, or (cols,) vectors) as one (k,) or (k, cols)
    array, as :func:`_per_vehicle` makes each (other shapes go through it one by one); one
    value for all is taken from ``made`` if it was made before (the kernel only reads it)."""
    shape = (len(values), cols) if cols else (len(values),)
    first = values[0]
    if type(first) in ((tuple,) if cols else (float, int)) and values.count(first) == len(values):
        if made is None:  # one value for all: NONE3, no yaw rate, one mode
            return np.full(shape, first, dtype=np.float64)
        full = made.get((shape, first))
        if full is None:
            full = made[(shape, first)] = np.full(shape, first, dtype=np.float64)
        return full
    try:
        a = np.array(values, dtype=np.float64)
        if a.shape == shape:
            return a
    except (TypeError, ValueError):  # ragged: vectors and rows mixed
        pass
    return np.concatenate([_per_vehicle(v, 1, cols) for v in values])


class FlightRows:
    """One-vehicle controllers of one :meth:`FlightController.batch_key` updated together,
    tick after tick (a host's quadrotors in a world's lockstep:
    :func:`sitl.vehicle_quad.step_each`): their packed states are the columns of one array
    that one kernel call updates in place (each vehicle's column is read whole before it is
    written). The same duties as each updating alone."""

    def __init__(self, controllers: Sequence[FlightController]) -> None:
        self.controllers = list(controllers)
        self.packed = np.concatenate([fc._previous() for fc in self.controllers], axis=1)
        for row, fc in enumerate(self.controllers):
            fc._packed, fc._unpacked = self.packed[:, row:row + 1], None
        self._columns = [fc._packed for fc in self.controllers]
        self._made: dict = {}  #: the setpoint fields of one value for all made so far (:func:`_stacked`)

    def intact(self) -> bool:
        """Every controller's state is still its column here (none was updated alone or set)."""
        return all(fc._packed is column for fc, column in zip(self.controllers, self._columns))

    def update(self, t: float, meas: np.ndarray, setpoints: Sequence[Setpoint]) -> np.ndarray:
        """The duties (k, 4) at t of the measurement rows ``meas`` (4, k, 3: positions,
        velocities, Euler angles, body rates) and each controller's setpoint."""
        lead = self.controllers[0]
        first, dt = lead._step_of(t)
        fields = list(zip(*setpoints))  # a Setpoint's fields, each over the controllers
        made = self._made
        inputs = (meas[0], meas[1], meas[2], meas[3], _stacked(fields[0], 3, made), _stacked(fields[1], 0, made),
                  _stacked(fields[2], 0, made), _stacked(fields[3], 3, made), _stacked(fields[4], 3, made),
                  _stacked(fields[5], 3, made), _stacked(fields[6], 0, made))
        _, duty = _run(inputs, self.packed, first, dt, lead._constants(), self.packed)
        for fc in self.controllers:
            fc._t_s, fc._unpacked = t, None
        return duty
