"""Protocol agreement: whether the protocol itself converges, judged on the states it exchanged.

A run has two verdicts (issue 14). *Physical rendezvous* is the touching criterion of
:mod:`mission.maths.criteria` (Section 3.5.1), or the spread within the tolerance for ideal
agents. *Protocol agreement* is the thesis's notion, that the protocol drives the states it
exchanges together (Theorems 3.1, 3.2, 4.1, 5.1, 6.1). Robots cannot reach x_i = x_j, so
the second cannot be read off the exchanged states' spread: stalled robots stop at the
sum of their radii, and a speed clip or a bumper can hold an unstable protocol's robots
together. What is judged instead is what the protocol does with the states it was given.

At every exchange k the protocol's own update maps the exchanged states z_k to the states
it asks for next, ξ_k. For a synchronous protocol ξ_k is z taken where its motion ends at
t_{k+1} (:meth:`~mission.protocols.base.SynchronousProtocol.step`) and only the first two
components (the position part) are judged:

- (3.3): ξ_k = Ψ_k z_k = (I − m_k h β_k L(t_k)) x(t_k), with λ_k = I;
- (3.6), (3.8): ξ_k = x + m_k h v + ½ (m_k h)² u, u = −α_k v − β_k L x (positions only);
- (5.18), (6.6): ξ_k = D(t_k) x̃(t_k), the neighbour averages.

An asynchronous protocol judges its broadcasts itself (Chapter 4's, at every broadcast:
z the latest broadcast values x̂ of every agent and ξ = x̂ − h L x̂, where the held inputs
take the agents by the next check).

With D(z) = ‖z − 1 z̄ᵀ‖_F, the disagreement about the mean, c_k = D(ξ_k) / D(z_k) is how
much one exchange contracts the states. The protocol agrees when their geometric mean over
the run is below one: the contraction compounds, so the states it exchanges would reach
agreement however far apart they start. For ideal agents of the synchronous protocols ξ_k
is z_{k+1}, so the product telescopes to D(z_K) / D(z_0). Exchanges whose states already
agree (D(z_k) below :data:`AGREED_M`) say nothing and are skipped; a run with none left
agrees. The delays of Chapter 4 are not in ξ: a divergence they alone cause shows in the
run's positions, and so in the physical verdict.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np

from mission.files.missionfile import Mission
from mission.maths.rounds import agent_parameters

if TYPE_CHECKING:
    from mission.command_line import Record
    from mission.files.summary import RunSummary
    from mission.protocols.base import SynchronousProtocol

AGREED_M = 1e-9  #: exchanged states closer than this (D(z), m) already agree


@dataclass(frozen=True)
class Agreement:
    """The protocol-agreement verdict and what it rests on."""

    holds: bool
    contraction: float | None  #: geometric mean of c_k (None: no exchange judged)
    exchanges: int  #: exchanges judged

    def as_dict(self) -> RunSummary:
        """The summary's keys: ``protocol_agreement``, ``protocol_contraction``, ``protocol_exchanges``."""
        return {"protocol_agreement": self.holds, "protocol_contraction": self.contraction,
                "protocol_exchanges": self.exchanges}


def spread(z: np.ndarray) -> float:
    """D(z) = ‖z − 1 z̄ᵀ‖_F of states ``z`` (N, d), m."""
    z = np.asarray(z, dtype=float)
    return float(np.linalg.norm(z - z.mean(axis=0)))


def verdict(pairs: Iterable[tuple[np.ndarray, np.ndarray]]) -> Agreement:
    """The verdict on exchanges given as (z_k, ξ_k) pairs."""
    logs = []
    for z, xi in pairs:
        d = spread(z)
        if d > AGREED_M:
            logs.append(np.log(max(spread(xi), 1e-300) / d))
    if not logs:
        return Agreement(True, None, 0)
    rate = float(np.exp(np.mean(logs)))
    return Agreement(rate < 1.0, rate, len(logs))


def round_pairs(mission: Mission, samples: Sequence[Record]) -> Iterable[tuple[np.ndarray, np.ndarray]]:
    """(z_k, ξ_k) of every recorded round that carries its sampled states (``positions``,
    and ``velocities`` where the protocol exchanges them, keyed by agent id)."""
    protocol = cast("SynchronousProtocol", mission.protocol)  # rounds: a synchronous mission's
    graphs = mission.schedule().graphs
    for s in samples:
        pos = s.get("positions")
        if not pos:
            continue
        full = graphs[s["graph"]]
        graph = full.without([i for i in full.ids if str(i) not in pos])
        if graph.size < 2:
            continue
        x = np.array([pos[str(i)] for i in graph.ids], dtype=float)
        vel = s.get("velocities")
        v = np.array([vel[str(i)] for i in graph.ids], dtype=float) if vel else np.zeros_like(x)
        p = agent_parameters(mission, graph.ids)
        period = float(s["period_s"])
        z = protocol.exchange(p, x, v)
        motion = protocol.step(z, graph, p, tuple(s["common"]), period)
        xi = protocol.exchange(p, motion.target(period), motion.end_velocity(period))
        yield z[:, :2], xi[:, :2]


def protocol_agreement(mission: Mission, samples: Sequence[Record],
                       events: Sequence[Record]) -> Agreement:
    """The protocol-agreement verdict of a run of ``mission`` from its recorded rounds
    (``samples``) or broadcast ``events``: the protocol's own judgement."""
    return mission.protocol.agreement(mission, list(samples), list(events))


def agreement_line(summary: RunSummary) -> str:
    """The protocol-agreement verdict of a run's ``summary`` as one line for people."""
    rate, n = summary.get("protocol_contraction"), summary.get("protocol_exchanges", 0)
    if rate is None:
        return "protocol agreement: yes (the exchanged states agreed at every exchange)"
    if summary["protocol_agreement"]:
        return (f"protocol agreement: yes, each exchange contracts the states it was given "
                f"by {rate:.3f} (geometric mean over {n} exchanges)")
    return (f"protocol agreement: no, each exchange spreads the states it was given "
            f"by {rate:.3f} (geometric mean over {n} exchanges): the protocol diverges")


def verdict_lines(summary: RunSummary, shape: bool = False) -> list[str]:
    """A run's three verdicts for people: consensus, then its two parts (``shape``: its
    protocol holds a shape, whose agents are judged by x_i − d_i)."""
    ttc = summary.get("time_to_consensus_s")
    met = f"yes, from t = {ttc:.1f} s" if summary["physical_rendezvous"] and ttc is not None else (
        "yes" if summary["physical_rendezvous"] else "no")
    if shape:
        criterion = f"every x_i − d_i within {summary['tolerance_m']:g} m of every other: in shape"
    elif summary["model"] == "ideal":
        criterion = f"spread below {summary['tolerance_m']:g} m"
    else:
        criterion = "robots' edges touching within 5 cm, quadrotors over the robots"
    return [f"consensus: {'yes' if summary['reached'] else 'no'}", agreement_line(summary),
            f"physical rendezvous ({criterion}): {met}; spread at the end "
            f"{summary['max_pairwise_distance_m']:.4f} m"]
