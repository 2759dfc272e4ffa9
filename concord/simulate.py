"""A mission's whole fleet in one process: ``concord mission simulate`` with the vehicles in the loop.

The same code as ``concord up --headless --speedup max``, with the sockets taken out:

- every vehicle is a :class:`sitl.process.SitlInstance` built from the command line the
  launcher would give its process (:meth:`gcs.launcher.FleetSpec.from_mission`), its
  links :class:`sitl.link.MemoryLink` s, run grant by grant (:meth:`SitlInstance.run_grant`);
- the world is a :class:`mission.wire.lockstep.Lockstep` with the robots' contacts resolved
  by :func:`sitl.robot.separate`, fed as :func:`sitl.world.hand` feeds the process's;
- the ground station is a :class:`gcs.station.Station` (a :class:`gcs.link.GcsLink`
  without a socket, the fleet model, the coordinator) driven by a
  :class:`gcs.lockstep.LockstepStation` as ``concord up`` drives it: its first act at 0,
  then prepare and start, then an act at every boundary it asks for until the mission
  ends, then until every vehicle has confirmed the end.

Every message between them is a datagram of bytes, through the same codecs, so float32
fields are rounded where they are in the processes; what a participant takes in at a
boundary is what the lockstep's counts say there, so the order of the calls here is
the only order there is. Hence a run gives the numbers of ``concord up`` on the same
mission (``tests/test_up.py`` checks them against each other) and is a function of the
mission alone. Only the vehicles' GCS links carry traffic: no client listens on an API link.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

from mission.files.missionfile import Mission
from mission.vocabulary import MissionState
from mission.wire import ports

if TYPE_CHECKING:
    from mission.files.summary import RunSummary
    from sitl.process import SitlInstance

#: simulated seconds after the mission has ended for the vehicles to confirm it (``concord up``
#: waits up to 3 wall seconds, which at its pace is longer than they ever need)
LINGER_S = 3.0
#: simulated seconds past the mission's duration before the run is aborted (``concord up``'s slack)
SLACK_S = 120.0


class SimulationError(RuntimeError):
    """The in-process world stopped making progress (a participant that never reports: a bug)."""


def _address(instance: int) -> tuple[str, int]:
    """Where the station's link sees vehicle ``instance`` send from (nothing listens there)."""
    return (ports.LOOPBACK, 20000 + instance)


class _Member:
    """One vehicle of the world and what has come in for it since its last grant."""

    def __init__(self, vehicle: SitlInstance) -> None:
        if vehicle.world is None:
            raise ValueError(f"vehicle {vehicle.spec.sysid} has no world link to run grants on")
        self.vehicle, self.world = vehicle, vehicle.world
        self.inbox: list[tuple[int, bytes, bool]] = []


class FleetInOneProcess:
    """The fleet, the world and the ground station of ``mission`` in this process.

    Parameters
    ----------
    mission
        The validated mission.
    override
        Run it although its convergence conditions fail (recorded).
    mission_id
        The run's CONCORD ``mission_id``; by default one drawn from the mission's seed.
    """

    def __init__(self, mission: Mission, *, override: bool = False, mission_id: int | None = None) -> None:
        from gcs.coordinator import Coordinator
        from gcs.fleet_model import FleetModel
        from gcs.launcher import FREE, FleetSpec
        from gcs.link import GcsLink
        from gcs.lockstep import LockstepStation
        from gcs.station import Station
        from mission.dialect.world import WORLD_COMPONENT_ID, WORLD_SYSTEM_ID, WorldCodec
        from mission.wire.keys import fresh_key
        from mission.wire.lockstep import Lockstep
        from sitl.link import MemoryLink
        from sitl.process import SitlInstance
        from sitl.robot import separate

        self.mission = mission
        # a port for the plan only (nothing listens in memory): never the default one a running world may hold
        spec = FleetSpec.from_mission(mission).in_lockstep(speedup=None, port=FREE, extra_participants=1)
        assert spec.world is not None  # in_lockstep() gives it one
        self.lockstep = Lockstep(spec.world.participants, None, timeout_s=math.inf, resolve=separate)
        key = fresh_key()  # the world's, as the launcher makes one for a fleet of processes
        self.codec = WorldCodec(WORLD_SYSTEM_ID, WORLD_COMPONENT_ID, key=key)
        self.now_s = 0.0  #: the station's clock: simulated seconds
        names = spec.names()
        link = GcsLink(None, clock=lambda: self.now_s, unix_time=lambda: self.now_s, ids=names,
                       send_datagram=self._to_vehicle,
                       roster={names[(v.network, v.sysid)]: _address(v.instance) for v in spec.vehicles})
        self.model = FleetModel()
        if mission_id is None:
            mission_id = (mission.seed * 2654435761 % (1 << 31)) | 1
        self.coordinator = Coordinator(mission, link, self.model, override=override,
                                       mission_id=mission_id)
        self.station = Station(link, self.model, self.coordinator, mission=mission)
        self.participant = LockstepStation(None, self.station, time.monotonic, send=self._to_world, key=key)
        self.members: dict[tuple[int, int], _Member] = {}  #: by (network, system id)
        self._by_address: dict[tuple[str, int], _Member] = {}
        for v in spec.vehicles:
            address = _address(v.instance)

            def to_station(data: bytes, address=address, network=v.network) -> None:
                self.participant.take_datagram(address, data, network)

            links = ([MemoryLink("GCS", to_station)], MemoryLink("world", self._to_world))
            member = _Member(SitlInstance(v, links=links, world_key=key))
            member.vehicle.face.warm_up()
            self.members[(v.network, v.sysid)] = self._by_address[address] = member
        self.real_time_factor: float | None = None  #: simulated seconds per wall second while the mission ran

    # --- the network --------------------------------------------------------------------------

    def _to_vehicle(self, frame: bytes, address: tuple[str, int]) -> None:
        member = self._by_address.get(address)
        if member is not None:
            member.inbox.append((0, frame, True))

    def _to_world(self, data: bytes) -> None:
        from sitl.world import hand

        for item in self.codec.parse(data):
            hand(self.lockstep, item, time.monotonic())

    def _poll(self) -> None:
        """Carry what the world has to send, running each vehicle's grant as it comes."""
        from mission.dialect.world import Grant, WorldState

        items = self.lockstep.poll(time.monotonic())
        if not items:
            raise SimulationError(f"the world is stuck in its {self.lockstep.phase} phase at "
                                  f"t = {self.lockstep.time_us / 1e6:.3f} s")
        for item in items:
            data = self.codec.pack(item)
            member = self.members.get(item.receiver) if isinstance(item, (Grant, WorldState)) else None
            if member is None:
                self.participant.take_world(data)
                continue
            vehicle = member.vehicle
            for grant in vehicle.codec.parse(data):
                if isinstance(grant, Grant):
                    member.world.send(vehicle.run_grant(grant, member.inbox))

    # --- the run ------------------------------------------------------------------------------

    def _act(self) -> None:
        """Run the world until the station's next act is due, and act there."""
        participant = self.participant
        while not participant.due(time.monotonic()):
            self._poll()
        self.now_s = participant.act()
        self.station.step(self.now_s)
        participant.report()

    def run(self) -> FleetInOneProcess:
        """Run the mission to its end as ``concord up`` does; ``self``."""
        for member in self.members.values():
            member.world.send(member.vehicle.start_lockstep())
        self.participant.send_report()
        self._act()
        c = self.coordinator
        c.prepare(self.now_s)
        c.start(self.now_s)
        deadline = self.now_s + self.mission.duration_s + SLACK_S
        running_since: tuple[float, float] | None = None
        while not c.state.final:
            self._act()
            if c.state == MissionState.RUNNING and running_since is None:
                running_since = (time.monotonic(), self.now_s)
            if not c.state.final and self.now_s > deadline:
                c.abort(self.now_s)
        if running_since is not None:
            wall = time.monotonic() - running_since[0]
            self.real_time_factor = round((self.now_s - running_since[1]) / wall, 3) if wall > 0 else None
        end = self.now_s + LINGER_S
        while self.now_s < end and not c.settled:
            self._act()
        return self

    def summary(self) -> RunSummary:
        """``concord up``'s summary.json fields for this run, with ``model`` = ``"vehicles"``
        (the summary of ``concord mission simulate --json``)."""
        from gcs.session import trust_counts

        out = self.coordinator.outcome.summary()
        world = [{"refused": self.codec.refused, "refused_from": self.codec.refused_from}]
        out.update(trust_counts(self.station.link, self.participant, world,
                                [m.vehicle.counts() for m in self.members.values()]))
        out["model"] = "vehicles"
        out["reached_at_s"] = self.coordinator.outcome.reached_at
        out["lockstep"], out["speedup"] = True, "max"  # as concord up --speedup max says it
        out["real_time_factor"] = self.real_time_factor
        return out


def simulate_vehicles(mission: Mission, *, override: bool = True) -> FleetInOneProcess:
    """Run ``mission`` with its vehicles in the loop, in one process (see the module
    docstring). ``override``: run it even if its conditions fail (``concord mission
    simulate`` reports them beside the result)."""
    return FleetInOneProcess(mission, override=override).run()
