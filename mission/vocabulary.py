"""The words every floor shares, as enums: vehicle kinds, flight controllers, robot
schemes, API access and the states of a mission's coordinator (protocols are named by
the registry, :mod:`mission.protocols`).

Each is a :class:`enum.StrEnum`: a member is its string (``Kind.QUAD == "quad"``), so a
mission file, a command line, ``summary.json`` and the app's text read and write the same
words as before, while the code names each one once and a typo is an ``AttributeError``
instead of a comparison that is silently never true.
"""

from __future__ import annotations

from enum import StrEnum


class Kind(StrEnum):
    """What a vehicle is."""

    QUAD = "quad"  #: a Quanser Qball-X4 quadrotor
    ROVER = "rover"  #: a Quanser Qbot ground robot


class AirframeName(StrEnum):
    """A vehicle's airframe, by ``--airframe``'s word (its model and limits are sitl's)."""

    QBALL_X4 = "qball-x4"  #: the thesis's quadrotor, the default
    X500 = "x500"  #: PX4's default simulated quadrotor, at PX4's speeds
    QBOT = "qbot"  #: the ground robot

    @property
    def kind(self) -> Kind:
        """What vehicle it is."""
        return Kind.ROVER if self is AirframeName.QBOT else Kind.QUAD


class Controller(StrEnum):
    """A quadrotor's attitude law (Ch. 6)."""

    ISMC = "ismc"  #: integral sliding mode on the LQR baseline (6.3)
    LQR = "lqr"  #: the LQR baseline alone


class RobotScheme(StrEnum):
    """The Rotate&Run scheme that executes a protocol on a robot, by what it is handed
    of a round's :class:`~mission.protocols.parts.Motion` (:attr:`takes`)."""

    ROTATE_RUN = "rotate-run"  #: Algorithm 3.1: to the target x̂_i(t_{k+1}) (3.3)
    ROTATE_RUN_VELOCITY = "rotate-run-velocity"  #: Algorithm 3.2: along v̂_i(t_{k+1}) (3.9)
    ROTATE_COMPENSATE_RUN = "rotate-compensate-run"  #: Algorithm 4.1: at the velocity u_i (4.2)
    LQR_ROTATE_RUN = "lqr-rotate-run"  #: Algorithm 5.1: to the target, under its LQR law (5.19)
    ROTATE_MOVE_STOP = "rotate-move-stop"  #: Section 6.3.2: to the target, then stop

    @property
    def takes(self) -> str:
        """``target`` (where the motion ends), ``end_velocity`` or ``velocity`` (its v0)."""
        return {RobotScheme.ROTATE_RUN_VELOCITY: "end_velocity",
                RobotScheme.ROTATE_COMPENSATE_RUN: "velocity"}.get(self, "target")


class ApiAccess(StrEnum):
    """What a vehicle takes on its API link (the one for scripts) from a sender without the
    run's signing key; a frame signed with the key is always taken."""

    SIGNED = "signed"  #: nothing unsigned but HEARTBEAT (a vehicle with a key, alone)
    OPEN = "open"  #: everything, as PX4's offboard port does (a fleet's vehicles: MAVSDK, MAVProxy)
    READ_ONLY = "read-only"  #: telemetry, parameters and missions to read, but nothing that acts (a mission)


class MissionState(StrEnum):
    """Where a ground station's coordinator is with its mission."""

    IDLE = "idle"  #: no mission loaded
    PREPARING = "preparing"  #: uploading the setup, arming, taking off
    READY = "ready"  #: every vehicle holds at its start, waiting for the go
    STARTING = "starting"  #: the go sent, waiting for every vehicle to run
    RUNNING = "running"
    PAUSED = "paused"
    DONE = "done"  #: consensus reached
    EXPIRED = "expired"  #: the mission's time ran out first
    ABORTED = "aborted"  #: the operator (or a fault) ended it
    FAILED = "failed"  #: it could not go on (a vehicle lost, a refusal)

    @property
    def final(self) -> bool:
        """The mission is over."""
        return self in _FINAL

    @property
    def live(self) -> bool:
        """Running or paused: the rounds (or the event network) are going on."""
        return self in (MissionState.RUNNING, MissionState.PAUSED)


_FINAL = frozenset({MissionState.DONE, MissionState.EXPIRED, MissionState.ABORTED, MissionState.FAILED})
