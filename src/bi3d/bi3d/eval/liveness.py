"""Liveness: which peer nodes each part of the stack needs, and when one counts as gone.

ROS-free. A node (or the evaluator) feeds a ``PeerWatch`` from a timer with the
fully-qualified names of the nodes now in the ROS graph (rclpy's
``Node.get_node_names_and_namespaces()``; the glue is ``bi3d_ros.liveness``) and ends the
running episode with the lost peer's code: ``EPISODE_CODES`` on ``episode_status``,
``EVALUATOR_CODES`` where the evaluator has nobody's status to go by. Without this, a dead
policy or planner was noticed only at the sim's 120 s step timeout and a dead sim bridge
only at the evaluator's episode timeout, and neither said which node.

Why the graph and not a heartbeat topic: every node is in it already, so nothing new
crosses DDS and no message changes. A node that exits (Ctrl-C, an exception) leaves the
graph at once; one that is killed (SIGKILL, the OOM killer) only when its DDS
participant's lease runs out: 3 s in the project's Fast DDS profile
(``bi3d_ros/resources/fastdds_localhost.xml``), 20 s under Fast DDS's defaults (a profile
of the user's own). Detection takes that lease, plus up to one check period, plus
``grace``.

Who needs whom (``SIM_BRIDGE_NEEDS`` and so on; each node name is a parameter):

- the sim bridge: the policy and the planner (an observation nobody answers would wait for
  the step timeout); the recorder only when asked (``recorder_node``);
- the planner: the sim bridge. It alone publishes ``episode_status``, so when it dies the
  planner ends the episode in its place, from the sim's last status, and the recorder
  closes the bag with that ending;
- the evaluator: all three, and the recorder with ``--require-recorder``.

What counts as gone: a peer that was in the graph and has been out of it for at least
``grace`` s (two checks at least, when ``grace`` is not 0). A peer never seen is not lost:
it has not started yet (``wait_for_stack`` and the step timeout cover that), or this node
runs without it on purpose (a sim bridge driven by a test). A peer that comes back under
its name (restarted) is present again from that check on.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import StrEnum

from bi3d.codes import EpisodeErrorCode, EvaluatorErrorCode, Failure

GRACE = 0.5  # s a seen peer must stay out of the graph before it counts as lost
CHECK_PERIOD = 0.5  # s between graph checks (the nodes' ``liveness_period`` default)


class Peer(StrEnum):
    """The nodes of the stack another part may depend on; the value is the default node
    name (in the stack's namespace)."""

    POLICY = "policy"
    PLANNER = "planner"
    SIM_BRIDGE = "sim_bridge"
    RECORDER = "recorder"


EPISODE_CODES: dict[Peer, EpisodeErrorCode] = {
    Peer.POLICY: EpisodeErrorCode.POLICY_LOST,
    Peer.PLANNER: EpisodeErrorCode.PLANNER_LOST,
    Peer.SIM_BRIDGE: EpisodeErrorCode.SIM_BRIDGE_LOST,
    Peer.RECORDER: EpisodeErrorCode.RECORDER_LOST,
}
EVALUATOR_CODES: dict[Peer, EvaluatorErrorCode] = {
    Peer.POLICY: EvaluatorErrorCode.POLICY_LOST,
    Peer.PLANNER: EvaluatorErrorCode.PLANNER_LOST,
    Peer.SIM_BRIDGE: EvaluatorErrorCode.SIM_BRIDGE_LOST,
    Peer.RECORDER: EvaluatorErrorCode.RECORDER_LOST,
}
# Keyed by (enum, value): IntEnum members of different enums with one value compare equal
# (EpisodeErrorCode.POLICY_LOST == EvaluatorErrorCode.SIM_BRIDGE_LOST == 6).
_PEER_OF_CODE: dict[tuple[type, int], Peer] = {
    (type(code), int(code)): peer
    for codes in (EPISODE_CODES, EVALUATOR_CODES) for peer, code in codes.items()}

# The peers each watcher needs by default. The recorder is optional for the sim bridge
# (parameter recorder_node) and required by the evaluator only with --require-recorder.
SIM_BRIDGE_NEEDS = (Peer.POLICY, Peer.PLANNER)
PLANNER_NEEDS = (Peer.SIM_BRIDGE,)
EVALUATOR_NEEDS = (Peer.POLICY, Peer.PLANNER, Peer.SIM_BRIDGE)


def qualified_name(name: str, namespace: str) -> str:
    """``/ns/name`` from a node name and namespace (as the ROS graph lists them); a name
    already starting with ``/`` is kept. ValueError for an empty or malformed name."""
    if not name or name.endswith("/") or "//" in name or " " in name:
        raise ValueError(f"node name {name!r}: give a name like 'policy' or '/bi3d/policy'")
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"


def peer_of(failure: Failure | None) -> Peer | None:
    """The peer whose loss ended an episode, read from its failure's code (never its text);
    None when the episode did not end for a lost peer."""
    if failure is None:
        return None
    return _PEER_OF_CODE.get((type(failure.code), int(failure.code)))


@dataclass(frozen=True)
class PeerLoss:
    """One required peer gone: which, under what node name, when it was last in the graph
    and when the watch noticed it missing long enough (the watcher's monotonic clock)."""

    peer: Peer
    node: str
    last_seen: float
    noticed: float

    @property
    def episode_code(self) -> EpisodeErrorCode:
        return EPISODE_CODES[self.peer]

    @property
    def evaluator_code(self) -> EvaluatorErrorCode:
        return EVALUATOR_CODES[self.peer]

    def describe(self, watcher: str) -> str:
        """For people: which node, since when, seen by whom."""
        # Last *seen*, not died: a killed node stays in the graph until its lease runs out.
        return (f"the {self.peer.value} node {self.node} left the ROS graph (last in it "
                f"{self.noticed - self.last_seen:.1f} s before the {watcher} noticed)")


@dataclass
class _PeerState:
    node: str
    seen_at: float | None = None  # the latest check that found it
    missing_since: float | None = None  # the first check that missed it after a sighting


class PeerWatch:
    """The required peers of one watcher and, from the graph checks fed to ``observe``,
    which of them are lost. Times are the caller's monotonic seconds."""

    def __init__(self, nodes: Mapping[Peer, str], grace: float = GRACE) -> None:
        """``nodes``: peer -> fully-qualified node name; an empty name is not watched (the
        nodes' way to switch one off). ``grace``: s out of the graph before lost."""
        if not (math.isfinite(grace) and grace >= 0.0):
            raise ValueError(f"grace={grace}: give a finite number of seconds >= 0")
        self.grace = grace
        self._peers: dict[Peer, _PeerState] = {}
        # Peers the latest check found for the first time, or again after a miss: what the
        # nodes log, so a log says from when a departure counts.
        self.arrivals: list[Peer] = []
        for peer, node in nodes.items():
            self.require(peer, node)

    def require(self, peer: Peer, node: str) -> None:
        """Watch ``peer`` under ``node`` (``/ns/name``) from now on; empty: stop watching."""
        peer = Peer(peer)
        if not node:
            self._peers.pop(peer, None)
            return
        if not node.startswith("/"):
            raise ValueError(f"{peer.value} node {node!r}: give a fully-qualified name "
                             "(qualified_name resolves a relative one)")
        qualified_name(node, "/")  # the same shape checks
        taken = [p for p, s in self._peers.items() if s.node == node and p != peer]
        if taken:
            raise ValueError(f"{node} is already the {taken[0].value} node: one node per peer")
        state = self._peers.get(peer)
        if state is None or state.node != node:
            self._peers[peer] = _PeerState(node)

    @property
    def nodes(self) -> dict[Peer, str]:
        """The watched peers and their node names."""
        return {peer: state.node for peer, state in self._peers.items()}

    def seen(self, peer: Peer) -> bool:
        """Whether ``peer`` was ever in the graph (only a seen peer can be lost)."""
        state = self._peers.get(peer)
        return state is not None and state.seen_at is not None

    def observe(self, present: Iterable[str], now: float) -> list[PeerLoss]:
        """One graph check: ``present`` are the fully-qualified names of the nodes in the
        graph at ``now``. Returns the peers lost as of ``now`` (``lost``)."""
        names = set(present)
        self.arrivals = []
        for peer, state in self._peers.items():
            if state.node in names:
                if state.seen_at is None or state.missing_since is not None:
                    self.arrivals.append(peer)
                state.seen_at, state.missing_since = now, None
            elif state.seen_at is not None and state.missing_since is None:
                state.missing_since = now
        return self.lost(now)

    def lost(self, now: float) -> list[PeerLoss]:
        """Seen peers missing from every check for at least ``grace`` s, in ``Peer`` order."""
        out = []
        for peer in Peer:
            state = self._peers.get(peer)
            if (state is not None and state.missing_since is not None
                    and state.seen_at is not None and now - state.missing_since >= self.grace):
                out.append(PeerLoss(peer, state.node, state.seen_at, now))
        return out
