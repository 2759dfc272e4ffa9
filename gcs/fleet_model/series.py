"""The history a vehicle keeps for plots and trails: a bounded ring buffer of rows of
floats, one row per LOCAL_POSITION_NED at least ``history_period_s`` of vehicle time after
the last (docs/internals.md, "The ground station's fleet model")."""

from __future__ import annotations

import numpy as np

from gcs.history_budget import HISTORY_LEN

FIRST_ROWS = 64  #: rows a history holds room for at first (it grows as it fills)


class Series:
    """A bounded ring buffer of rows of floats, one column per name in :attr:`COLUMNS`.

    Appending is O(1) (amortised: the buffer starts at :data:`FIRST_ROWS` rows and doubles
    up to ``capacity``, so a vehicle heard rarely holds little) and, once full, drops the
    oldest row; :meth:`column` and :meth:`arrays` return copies in time order (oldest first).
    """

    #: t: the ``now`` of the update; boot_s: the vehicle's clock; x, y, z: arena ENU, m;
    #: heading, roll, pitch: rad (FLU/ENU); pwm1..pwm4: the first servo outputs, µs;
    #: wheel_l, wheel_r: a rover's wheel speeds, m/s (NaN for a quad).
    COLUMNS = ("t", "boot_s", "x", "y", "z", "heading", "roll", "pitch", "pwm1", "pwm2", "pwm3", "pwm4",
               "wheel_l", "wheel_r")

    def __init__(self, capacity: int = HISTORY_LEN) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be ≥ 1, got {capacity}")
        self.capacity = int(capacity)
        self._data = np.full((min(self.capacity, FIRST_ROWS), len(self.COLUMNS)), np.nan)
        self._next = 0
        self._count = 0
        self.appended = 0  #: rows appended in all (what changes when the history does)
        self._index = {name: j for j, name in enumerate(self.COLUMNS)}

    def __len__(self) -> int:
        return self._count

    def append(self, row: tuple[float, ...]) -> None:
        """Add one row (a value per column, in :attr:`COLUMNS` order)."""
        size = len(self._data)
        if self._next == size < self.capacity:  # full before its capacity: room for twice as many
            grown = np.full((min(2 * size, self.capacity), len(self.COLUMNS)), np.nan)
            grown[:size] = self._data
            self._data = grown
        self._data[self._next] = row
        self._next = (self._next + 1) % self.capacity  # (it wraps only once grown to its capacity)
        self.appended += 1
        if self._count < self.capacity:
            self._count += 1

    def _ordered(self, data: np.ndarray) -> np.ndarray:
        if self._count < self.capacity:
            return data[: self._count].copy()
        return np.concatenate((data[self._next :], data[: self._next]))

    def column(self, name: str) -> np.ndarray:
        """One column, oldest first (a copy). KeyError for an unknown name."""
        return self._ordered(self._data[:, self._index[name]])

    def arrays(self) -> dict[str, np.ndarray]:
        """Every column by name, oldest first (copies)."""
        table = self._ordered(self._data)
        return {name: table[:, j] for name, j in self._index.items()}

    def last(self) -> dict[str, float] | None:
        """The newest row by column name, or None when empty."""
        if not self._count:
            return None
        row = self._data[(self._next - 1) % len(self._data)]
        return {name: float(row[j]) for name, j in self._index.items()}

    def limit(self, capacity: int) -> None:
        """Hold at most ``capacity`` rows from now on, the newest if it holds more."""
        if capacity >= self.capacity:
            return
        if self._count < self.capacity and self._count <= capacity and len(self._data) <= capacity:
            self.capacity = int(capacity)  # the rows and their buffer fit: nothing to move (a fleet joining)
            self._next = self._count % self.capacity
            return
        rows = self._ordered(self._data)[-capacity:]
        self.capacity = int(capacity)
        self._data = np.full((max(len(rows), min(self.capacity, FIRST_ROWS)), len(self.COLUMNS)), np.nan)
        self._data[: len(rows)] = rows
        self._count = len(rows)
        self._next = self._count % self.capacity
        self.appended += 1  # (changed)

    def clear(self) -> None:
        """Forget every row."""
        self._data = np.full((min(self.capacity, FIRST_ROWS), len(self.COLUMNS)), np.nan)
        self._next = self._count = 0
        self.appended += 1  # (changed)
