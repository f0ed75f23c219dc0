"""impaired_loco_ros.sources without a ROS graph: a node restarted after SIGKILL is the same source by name."""

from __future__ import annotations

from dataclasses import dataclass

from impaired_loco_ros.sources import SEVERAL, GraphSource, NamedSource


@dataclass
class Endpoint:
    """What get_publishers_info_by_topic gives per publisher (the fields the sources read)."""

    endpoint_gid: bytes
    node_name: str
    node_namespace: str = "/"


class Graph:
    """A node's view of one topic's publishers, set by the test."""

    def __init__(self) -> None:
        self.endpoints: list[Endpoint] = []

    def get_publishers_info_by_topic(self, _topic: str) -> list[Endpoint]:
        return list(self.endpoints)

    def count_publishers(self, _topic: str) -> int:
        return len(self.endpoints)


def seq(n: int) -> dict:
    return {"publication_sequence_number": n}


def test_a_restart_beside_its_dead_endpoint_is_taken_by_name_not_by_endpoint():
    graph, clock = Graph(), [0.0]
    named = NamedSource(graph, "/faults", "/fault_manager", clock=lambda: clock[0])
    by_endpoint = GraphSource(graph, "/faults", "/fault_manager", clock=lambda: clock[0])
    graph.endpoints = [Endpoint(b"dead", "fault_manager")]
    for n in (1, 2, 3):
        assert named.admit(seq(n)) is None and by_endpoint.admit(seq(n)) is None
    # SIGKILL: its endpoint stays listed for the DDS lease (~20 s); the restart publishes beside it from 1 again.
    graph.endpoints.append(Endpoint(b"restarted", "fault_manager"))
    clock[0] += 1.0
    assert named.admit(seq(1))[0] == SEVERAL  # a number going back: a second writer's, until it goes on
    clock[0] += 0.5
    assert named.admit(seq(2)) is None
    assert by_endpoint.admit(seq(1))[0] == SEVERAL and by_endpoint.admit(seq(2))[0] == SEVERAL  # for ~20 s


def test_of_two_live_nodes_of_one_name_the_one_whose_numbers_go_back_is_refused():
    graph = Graph()
    named = NamedSource(graph, "/faults", "/fault_manager")
    graph.endpoints = [Endpoint(b"a", "fault_manager"), Endpoint(b"b", "fault_manager")]
    assert named.admit(seq(10)) is None
    assert named.admit(seq(1))[0] == SEVERAL  # b's numbers are behind a's
    assert named.admit(seq(11)) is None
    assert named.admit(seq(2))[0] == SEVERAL


def test_another_node_beside_the_followed_one_is_still_several():
    graph = Graph()
    named = NamedSource(graph, "/faults", "/fault_manager")
    graph.endpoints = [Endpoint(b"a", "fault_manager"), Endpoint(b"r", "rogue")]
    assert named.admit(seq(1))[0] == SEVERAL
