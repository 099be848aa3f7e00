"""bi3d.eval.liveness against a fake ROS graph: a seen peer counts as lost only after it has
been missing for the grace period; a peer never seen, one that comes back, or one not
required is never lost; the codes name the peer, and a failure's peer is read from its code."""

from __future__ import annotations

import pytest

from bi3d.codes import EpisodeErrorCode, EvaluatorErrorCode, Failure, PlanStatusCode
from bi3d.eval.liveness import (
    EPISODE_CODES,
    EVALUATOR_CODES,
    EVALUATOR_NEEDS,
    PLANNER_NEEDS,
    SIM_BRIDGE_NEEDS,
    Peer,
    PeerWatch,
    peer_of,
    qualified_name,
)

NODES = {peer: f"/bi3d/{peer.value}" for peer in Peer}


class FakeGraph:
    """Stands in for the ROS graph and a clock: nodes join and leave, time advances, and
    ``check`` feeds one snapshot to the watch as the nodes' timer does."""

    def __init__(self, watch: PeerWatch, *nodes: str) -> None:
        self.watch = watch
        self.nodes = set(nodes)
        self.now = 100.0

    def join(self, node: str) -> None:
        self.nodes.add(node)

    def leave(self, node: str) -> None:
        self.nodes.discard(node)

    def check(self, after: float = 0.0):
        self.now += after
        return self.watch.observe(set(self.nodes), self.now)


def watch_of(*peers: Peer, grace: float = 1.0) -> PeerWatch:
    return PeerWatch({p: NODES[p] for p in peers}, grace=grace)


def test_a_seen_peer_is_lost_once_missing_for_the_grace_period():
    graph = FakeGraph(watch_of(Peer.POLICY, Peer.PLANNER), "/bi3d/policy", "/bi3d/planner",
                      "/bi3d/evaluator")
    assert graph.check() == []
    graph.leave("/bi3d/policy")
    assert graph.check(0.5) == []  # first miss at t=100.5
    assert graph.check(0.5) == []  # 0.5 s missing: under the grace
    lost = graph.check(0.5)  # 1.0 s missing
    assert [(x.peer, x.node) for x in lost] == [(Peer.POLICY, "/bi3d/policy")]
    assert (lost[0].last_seen, lost[0].noticed) == (100.0, 101.5)
    assert lost[0].episode_code is EpisodeErrorCode.POLICY_LOST
    assert lost[0].evaluator_code is EvaluatorErrorCode.POLICY_LOST
    assert "policy node /bi3d/policy left the ROS graph" in lost[0].describe("sim bridge")
    assert "(last in it 1.5 s before the sim bridge noticed)" in lost[0].describe("sim bridge")
    assert graph.check(5.0)[0].peer is Peer.POLICY  # stays lost while missing


def test_grace_counts_from_the_first_check_that_missed_it_not_from_the_last_sighting():
    graph = FakeGraph(watch_of(Peer.PLANNER, grace=1.0), "/bi3d/planner")
    graph.check()
    graph.leave("/bi3d/planner")
    assert graph.check(10.0) == []  # a stalled watcher: one miss, after a long gap
    assert graph.check(0.9) == []
    assert [x.peer for x in graph.check(0.1)] == [Peer.PLANNER]


def test_zero_grace_loses_a_peer_at_the_first_check_that_misses_it():
    graph = FakeGraph(watch_of(Peer.SIM_BRIDGE, grace=0.0), "/bi3d/sim_bridge")
    graph.check()
    graph.leave("/bi3d/sim_bridge")
    assert [x.peer for x in graph.check(0.5)] == [Peer.SIM_BRIDGE]


def test_a_peer_never_seen_is_never_lost():
    # A sim bridge driven by a test probe, with no policy or planner ever started.
    graph = FakeGraph(watch_of(*SIM_BRIDGE_NEEDS), "/bi3d/sim_bridge", "/bi3d/test_probe")
    for _ in range(100):
        assert graph.check(1.0) == []
    assert not graph.watch.seen(Peer.POLICY)
    graph.join("/bi3d/policy")  # a late start is watched from its first sighting on
    graph.check(1.0)
    assert graph.watch.seen(Peer.POLICY)
    graph.leave("/bi3d/policy")
    graph.check(1.0)
    assert [x.peer for x in graph.check(1.0)] == [Peer.POLICY]


def test_a_peer_that_comes_back_within_the_grace_is_not_lost_and_one_restarted_is_present():
    graph = FakeGraph(watch_of(Peer.POLICY), "/bi3d/policy")
    graph.check()
    graph.leave("/bi3d/policy")
    graph.check(0.5)
    graph.join("/bi3d/policy")
    assert graph.check(0.5) == []
    graph.leave("/bi3d/policy")
    assert graph.check(0.5) == []  # the grace starts again from this miss
    assert graph.check(1.0) != []
    graph.join("/bi3d/policy")  # restarted under its name
    assert graph.check(0.5) == []


def test_arrivals_are_the_first_sighting_and_each_return():
    graph = FakeGraph(watch_of(Peer.POLICY, Peer.PLANNER), "/bi3d/planner")
    graph.check()
    assert graph.watch.arrivals == [Peer.PLANNER]
    graph.join("/bi3d/policy")
    graph.check(0.5)
    assert graph.watch.arrivals == [Peer.POLICY]
    graph.check(0.5)
    assert graph.watch.arrivals == []  # still there: no news
    graph.leave("/bi3d/policy")
    graph.check(0.5)
    graph.join("/bi3d/policy")
    graph.check(0.5)
    assert graph.watch.arrivals == [Peer.POLICY]  # back (restarted, or a blip)


def test_only_required_peers_count_and_other_nodes_leaving_do_not():
    graph = FakeGraph(watch_of(Peer.SIM_BRIDGE), "/bi3d/sim_bridge", "/bi3d/policy",
                      "/other/sim_bridge")
    graph.check()
    graph.leave("/bi3d/policy")  # not a peer of this watcher (the planner's default)
    graph.leave("/other/sim_bridge")  # same name, another namespace
    assert graph.check(5.0) == [] and graph.check(5.0) == []


def test_several_lost_peers_come_in_peer_order():
    graph = FakeGraph(watch_of(*EVALUATOR_NEEDS, Peer.RECORDER, grace=0.0),
                      *NODES.values())
    graph.check()
    for node in ("/bi3d/recorder", "/bi3d/sim_bridge", "/bi3d/policy"):
        graph.leave(node)
    assert [x.peer for x in graph.check(1.0)] == [Peer.POLICY, Peer.SIM_BRIDGE,
                                                  Peer.RECORDER]


def test_require_adds_replaces_and_removes_peers():
    watch = PeerWatch({Peer.POLICY: "/bi3d/policy", Peer.RECORDER: ""})
    assert watch.nodes == {Peer.POLICY: "/bi3d/policy"}  # empty name: not watched
    watch.require(Peer.RECORDER, "/bi3d/recorder")
    watch.observe({"/bi3d/policy", "/bi3d/recorder"}, 0.0)
    watch.require(Peer.RECORDER, "/bi3d/recorder")  # unchanged: keeps its sighting
    assert watch.seen(Peer.RECORDER)
    watch.require(Peer.RECORDER, "/lab/recorder")  # another node: not seen yet
    assert not watch.seen(Peer.RECORDER)
    watch.require(Peer.POLICY, "")
    assert watch.nodes == {Peer.RECORDER: "/lab/recorder"}


@pytest.mark.parametrize("nodes, grace, match", [
    ({Peer.POLICY: "policy"}, 0.5, "fully-qualified"),
    ({Peer.POLICY: "/bi3d/"}, 0.5, "node name"),
    ({Peer.POLICY: "/bi3d//policy"}, 0.5, "node name"),
    ({Peer.POLICY: "/bi3d/x", Peer.PLANNER: "/bi3d/x"}, 0.5, "one node per peer"),
    ({Peer.POLICY: "/bi3d/policy"}, -1.0, "grace"),
    ({Peer.POLICY: "/bi3d/policy"}, float("nan"), "grace"),
])
def test_bad_configuration_is_refused(nodes, grace, match):
    with pytest.raises(ValueError, match=match):
        PeerWatch(nodes, grace=grace)


def test_qualified_name_resolves_a_relative_node_name_in_a_namespace():
    assert qualified_name("policy", "/bi3d") == "/bi3d/policy"
    assert qualified_name("policy", "/") == "/policy"
    assert qualified_name("/lab/policy", "/bi3d") == "/lab/policy"
    with pytest.raises(ValueError):
        qualified_name("", "/bi3d")


def test_every_peer_has_a_code_of_its_own_and_a_failure_names_its_peer_by_code():
    assert set(EPISODE_CODES) == set(EVALUATOR_CODES) == set(Peer)
    assert len(set(EPISODE_CODES.values())) == len(Peer)
    assert len(set(EVALUATOR_CODES.values())) == len(Peer)
    for peer in Peer:
        assert peer_of(Failure.of(EPISODE_CODES[peer], "gone")) is peer
        assert peer_of(Failure.of(EVALUATOR_CODES[peer], "gone")) is peer
    # Same values in other enums are other causes: SIM_BRIDGE_LOST (evaluator) is 6, as is
    # the episode's POLICY_LOST; UPSTREAM_FAILURE is 4, as is the evaluator's POLICY_LOST.
    assert peer_of(Failure.of(EpisodeErrorCode.UPSTREAM_FAILURE, "x")) is None
    assert peer_of(Failure.of(EpisodeErrorCode.STEP_TIMEOUT, "x")) is None
    assert peer_of(Failure.of(PlanStatusCode.IK_FAILED, "x")) is None
    assert peer_of(Failure.of(EvaluatorErrorCode.EPISODE_TIMEOUT, "x")) is None
    assert peer_of(None) is None


def test_who_needs_whom():
    assert set(SIM_BRIDGE_NEEDS) == {Peer.POLICY, Peer.PLANNER}
    assert set(PLANNER_NEEDS) == {Peer.SIM_BRIDGE}
    assert set(EVALUATOR_NEEDS) == {Peer.POLICY, Peer.PLANNER, Peer.SIM_BRIDGE}
