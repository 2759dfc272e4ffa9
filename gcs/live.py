"""The live :class:`~gcs.app.service.FleetService`: a :class:`gcs.station.Station` driven on
its own worker thread, so the app's thread never touches a socket, the fleet model or the
coordinator.

The worker runs a *driver* (``concord up``'s session, or ``concord gcs``'s plain loop):
``driver.begin()`` once (bring the fleet up: may take seconds), then ``driver.tick()`` in
a loop (wait on the socket at most a step, pump, step), and ``driver.end()`` when the
service is closed (stop the processes it started, write the run folder). ``driver.station``
is the station. Between ticks the worker runs the operator's actions in the order they
came and, every :data:`SNAPSHOT_EVERY_S`, copies a snapshot for the app under a lock; the
plots' series only while the app has asked for them in the last :data:`SERIES_WANTED_S`.
Making them takes at most :data:`COPY_SHARE` of the worker's wall time: a fleet whose
snapshot takes longer to make (40 ms at 1000 vehicles) gets them less often, so that the
link is still read and the app's thread still gets the interpreter.

An action is handed to the worker and waited for up to :data:`ACTION_WAIT_S`: a refusal
(:class:`~gcs.station.StationError`) comes back to the app as a
:class:`~gcs.app.service.ServiceError` with its message; one still queued then (the
worker busy bringing the fleet up) runs later and any refusal goes to the event log.
An exception in a tick is logged as an error event and the loop goes on.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from queue import Empty, SimpleQueue
from typing import Protocol

from gcs.app.service import ServiceError
from gcs.app.snapshot import FleetSnapshot, SeriesData
from gcs.station import Station, StationError

SNAPSHOT_EVERY_S = 0.1  #: wall seconds between snapshots
SERIES_EVERY_S = 0.5  #: wall seconds between series, while they are wanted
SERIES_WANTED_S = 2.0  #: series are made for this long after the app last asked
COPY_SHARE = 0.2  #: the most of the worker's wall time that making snapshots and series may take
ACTION_WAIT_S = 0.3  #: how long an action call waits for the worker's verdict
ERROR_QUIET_S = 5.0  #: a repeated tick error is logged at most this often


class Driver(Protocol):
    """What the worker runs: a station and the loop around it."""

    @property
    def station(self) -> Station | None:
        """The station (None only before it is made: :meth:`gcs.session.Session.open` makes
        it before the session is given to a :class:`LiveService`)."""
        ...

    def begin(self) -> None:
        """Bring up what the run needs (on the worker thread)."""

    def tick(self) -> None:
        """One pass of the loop: wait at most a step, take in, step."""

    def end(self) -> None:
        """Stop what :meth:`begin` started and write what the run leaves."""


class LiveService:
    """A :class:`~gcs.app.service.FleetService` over a driver run on a worker thread
    (started by the constructor; :meth:`close` stops it and returns once ``driver.end()``
    has run)."""

    def __init__(self, driver: Driver, *, clock: Callable[[], float] = time.monotonic,
                 wall: Callable[[], float] = time.monotonic) -> None:
        #: ``clock`` is the station's ``now`` (simulated seconds in a world's lockstep);
        #: ``wall`` paces the snapshots
        self.driver, self.clock, self.wall = driver, clock, wall
        self._actions: SimpleQueue[tuple[Callable[[float], None], Future[None]]] = SimpleQueue()
        self._lock = threading.Lock()
        self._snapshot = self._station().snapshot(clock())
        self._series: tuple[SeriesData, ...] = ()
        self._series_wanted = -float("inf")
        self._stop = threading.Event()
        self.done = threading.Event()  #: set once the worker has ended the driver
        self._thread = threading.Thread(target=self._work, name="concord-gcs", daemon=True)
        self._thread.start()

    # --- the worker --------------------------------------------------------------------------

    def _station(self) -> Station:
        station = self.driver.station
        assert station is not None, "a driver's station is made before the service runs it"
        return station

    def _work(self) -> None:
        station = self._station()
        try:
            self._guarded(self.driver.begin)
            next_snapshot = next_series = 0.0
            last_error = -float("inf")
            while not self._stop.is_set():
                try:
                    self.driver.tick()
                except Exception as error:  # noqa: BLE001 - the station must outlive one bad pass
                    now = self.clock()
                    if now - last_error >= ERROR_QUIET_S:
                        station.note(now, f"ground station error: {type(error).__name__}: {error}", level="error")
                        last_error = now
                self._run_actions()
                now, wall = self.clock(), self.wall()
                if wall >= next_series and wall - self._series_wanted < SERIES_WANTED_S:
                    series = station.series(now)
                    with self._lock:
                        self._series = series
                    next_series = wall + max(SERIES_EVERY_S, (self.wall() - wall) / COPY_SHARE)
                    wall = self.wall()
                if wall >= next_snapshot:
                    snapshot = station.snapshot(now)
                    with self._lock:
                        self._snapshot = snapshot
                    next_snapshot = wall + max(SNAPSHOT_EVERY_S, (self.wall() - wall) / COPY_SHARE)
        finally:
            self._run_actions(cancel=True)
            self._guarded(self.driver.end)
            self.done.set()

    def _guarded(self, call: Callable[[], None]) -> None:
        try:
            call()
        except Exception as error:  # noqa: BLE001 - logged for the operator, the app goes on
            self._station().note(self.clock(), f"{type(error).__name__}: {error}", level="error")

    def _run_actions(self, cancel: bool = False) -> None:
        """Run the queued actions; the snapshot is made again before their callers hear
        back, so the app's redraw after an action shows what it did."""
        outcomes: list[tuple[Future[None], ServiceError | None]] = []
        while True:
            try:
                call, future = self._actions.get_nowait()
            except Empty:
                break
            if cancel:
                outcomes.append((future, ServiceError("the ground station is closing")))
                continue
            try:
                call(self.clock())
            except StationError as error:
                outcomes.append((future, ServiceError(str(error))))
            except Exception as error:  # noqa: BLE001 - reported, never raised in the worker
                outcomes.append((future, ServiceError(f"{type(error).__name__}: {error}")))
            else:
                outcomes.append((future, None))
        if not outcomes:
            return
        if not cancel:
            snapshot = self._station().snapshot(self.clock())
            with self._lock:
                self._snapshot = snapshot
        for future, failure in outcomes:
            if failure is None:
                future.set_result(None)
            else:
                future.set_exception(failure)

    def _do(self, call: Callable[[float], None]) -> None:
        """Hand ``call(now)`` to the worker and wait briefly for its verdict."""
        if self.done.is_set() or self._stop.is_set():
            raise ServiceError("the ground station is closing")
        future: Future[None] = Future()
        self._actions.put((call, future))
        try:
            future.result(timeout=ACTION_WAIT_S)
        except FutureTimeout:
            future.add_done_callback(self._late)

    def _late(self, future: Future[None]) -> None:
        error = future.exception()
        if error is not None:
            self._station().note(self.clock(), str(error), level="warning")

    def close(self, timeout: float | None = None) -> bool:
        """Stop the worker; returns once it has ended the driver (True) or ``timeout`` has
        passed (False)."""
        self._stop.set()
        self._thread.join(timeout)
        return not self._thread.is_alive()

    # --- the FleetService --------------------------------------------------------------------

    def snapshot(self) -> FleetSnapshot:
        """The worker's latest snapshot."""
        with self._lock:
            return self._snapshot

    def series(self, max_points: int = 200) -> tuple[SeriesData, ...]:
        """The worker's latest series (it makes them while they are asked for)."""
        self._series_wanted = self.wall()
        with self._lock:
            return self._series

    def start(self, override: bool = False) -> None:
        """Start the mission (with ``override`` although its conditions fail)."""
        self._do(lambda now: self._station().start(now, override))

    def pause(self) -> None:
        """Pause the mission."""
        self._do(self._station().pause)

    def resume(self) -> None:
        """Resume the mission."""
        self._do(self._station().resume)

    def abort(self) -> None:
        """Abort the mission."""
        self._do(self._station().abort)

    def _vehicle(self, name: str, sysid: int, *args: object) -> None:
        method = getattr(self._station(), name)
        self._do(lambda now: method(now, sysid, *args))

    def arm(self, sysid: int) -> None:
        """Arm a vehicle."""
        self._vehicle("arm", sysid)

    def disarm(self, sysid: int) -> None:
        """Disarm a vehicle."""
        self._vehicle("disarm", sysid)

    def land(self, sysid: int) -> None:
        """Land a vehicle."""
        self._vehicle("land", sysid)

    def takeoff(self, sysid: int) -> None:
        """Take a quadrotor off."""
        self._vehicle("takeoff", sysid)

    def rtl(self, sysid: int) -> None:
        """Return a vehicle to launch."""
        self._vehicle("rtl", sysid)

    def set_mode(self, sysid: int, label: str) -> None:
        """Put a vehicle in a mode."""
        self._vehicle("set_mode", sysid, label)

    def fetch_params(self, sysid: int) -> None:
        """Ask a vehicle for its parameters."""
        self._vehicle("fetch_params", sysid)

    def set_param(self, sysid: int, name: str, value: float) -> None:
        """Set one of a vehicle's parameters."""
        self._vehicle("set_param", sysid, name, value)
