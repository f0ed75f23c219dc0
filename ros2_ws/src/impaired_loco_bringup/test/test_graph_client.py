"""wait_for_walk's operator-style re-stand, on scripted /diagnostics and a fake client (no ROS graph)."""

from __future__ import annotations

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from impaired_loco_bringup.graph_client import GraphError, Recording, damped_on_stale_input, wait_for_walk

STALE = "damping: stale input (joint state 264 ms old; > state_damp_timeout 250 ms)"


def status(state: str, message: str = "") -> DiagnosticArray:
    array = DiagnosticArray()
    array.status = [DiagnosticStatus(name="policy_node: control loop", message=message or state,
                                     values=[KeyValue(key="state", value=state)])]
    return array


class FakeClient:
    """Answers ~/stand and ~/walk as the policy node would, and says so on the recording."""

    def __init__(self, recording: Recording, walk_refusals: int = 2) -> None:
        self.recording, self.walk_refusals, self.calls = recording, walk_refusals, []

    def policy_state(self, request: str) -> tuple[bool, str]:
        self.calls.append(request)
        if request == "stand":
            self.recording.messages.append((0.0, status("stand_up")))
            return True, "standing up over 1.0 s"
        if self.walk_refusals:
            self.walk_refusals -= 1
            return False, "refused: walk needs the robot standing (state stand_up); call ~/stand first"
        self.recording.messages.append((0.0, status("walk")))
        return True, "walking"


def test_a_damping_on_a_stale_input_is_stood_up_again_and_walks():
    recording = Recording(messages=[(0.0, status("stand_up")), (0.0, status("damping", STALE))])
    client, seen = FakeClient(recording), []
    wait_for_walk(recording, 5.0, client=client, restands=1, on_state=seen.append)
    assert client.calls == ["stand", "walk", "walk", "walk"]
    assert any(s.startswith("restand: damping: stale input") for s in seen)


def test_without_restands_or_for_another_cause_the_damping_fails_at_once():
    stale = Recording(messages=[(0.0, status("damping", STALE))])
    with pytest.raises(GraphError, match="damping before walking"):
        wait_for_walk(stale, 5.0)
    tilt = Recording(messages=[(0.0, status("damping", "damping: tilt 62 deg > 45 deg"))])
    client = FakeClient(tilt)
    with pytest.raises(GraphError, match="damping before walking"):
        wait_for_walk(tilt, 5.0, client=client, restands=1)
    assert client.calls == [] and damped_on_stale_input(tilt) is None


def test_a_second_stall_after_the_last_restand_fails():
    recording = Recording(messages=[(0.0, status("damping", STALE))])

    class StallsAgain(FakeClient):
        def policy_state(self, request: str) -> tuple[bool, str]:
            ok, message = super().policy_state(request)
            self.recording.messages.append((0.0, status("damping", STALE)))  # the ramp damps again
            return ok, message

    client = StallsAgain(recording)
    with pytest.raises(GraphError, match="damping before walking"):
        wait_for_walk(recording, 5.0, client=client, restands=1)
    assert client.calls == ["stand"]
