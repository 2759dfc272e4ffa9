"""The fleet model: what the ground station knows of each vehicle, from its messages.

Pure: :meth:`FleetModel.update` takes every message a :class:`gcs.link.GcsLink` accepted,
with the system id it came from and the time ``now`` (whatever clock the caller runs,
usually the link's monotonic ``now``), and updates that vehicle's :class:`VehicleState`.
Nothing here reads a clock or touches a socket, and nothing a message carries raises (a
message whose handling fails is counted in :attr:`FleetModel.errors`).

The state is in the arena frame (ENU, body FLU, heading anticlockwise from East: the
thesis's θ), converted by :mod:`mission.frames`. Which message sets which field, and the
history kept for plots: docs/internals.md, "The ground station's fleet model".

The package: :mod:`~gcs.fleet_model.model` (the model and its handler for each message),
:mod:`~gcs.fleet_model.state` (what it keeps of each vehicle) and
:mod:`~gcs.fleet_model.series` (the history kept for plots).
"""

from gcs.fleet_model.model import CHUNK_TIMEOUT_S, KINDS, FleetModel
from gcs.fleet_model.series import Series
from gcs.fleet_model.state import CommandAck, ConsensusStatus, StatusText, VehicleState

__all__ = ["CHUNK_TIMEOUT_S", "KINDS", "CommandAck", "ConsensusStatus", "FleetModel", "Series", "StatusText",
           "VehicleState"]
