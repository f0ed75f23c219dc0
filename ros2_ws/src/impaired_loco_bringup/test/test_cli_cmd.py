"""`cli cmd` says when the policy node will not take the command as given (without a ROS graph: a stand-in
client answers as the running policy node would)."""

from __future__ import annotations

import signal

import pytest

from impaired_loco.policy_bundle import POLICIES_DIR
from impaired_loco_bringup import cli

RANGES = [[-1.0, 1.5], [-0.3, 0.3], [-0.5, 0.5]]  # go1_fault_aware's command ranges


def test_clamp_note_names_the_clamped_value_and_the_range():
    assert cli.clamp_note((5.0, 0.0, 0.0), RANGES, "go1_fault_aware") == (
        "cmd: the policy node clamps vx 5 to 1.5 m/s (range [-1, 1.5]): the command ranges of its bundle "
        "go1_fault_aware")
    assert cli.clamp_note((0.5, -0.4, 1.0), RANGES, "b") == (
        "cmd: the policy node clamps vy -0.4 to -0.3 m/s (range [-0.3, 0.3]), yaw 1 to 0.5 rad/s (range [-0.5, 0.5]): "
        "the command ranges of its bundle b")
    assert cli.clamp_note((1.5, 0.3, -0.5), RANGES, "b") is None  # the edges are inside
    assert "rejects vx nan" in cli.clamp_note((float("nan"), 0.0, 0.0), RANGES, "b")


class StandInClient:
    """What cmd_cmd uses of GraphClient, answering as a policy node running `policy` would."""

    def __init__(self, policy: str) -> None:
        self.policy = policy
        self.published = []

    def __enter__(self) -> "StandInClient":
        return self

    def __exit__(self, *exc) -> None:
        pass

    def publisher(self, msg_type, topic):
        return type("Publisher", (), {"publish": lambda _self, msg: self.published.append(msg)})()

    def wait_for_subscribers(self, publisher, timeout: float) -> bool:
        return True

    def get_parameters(self, node: str, names: list[str], timeout: float) -> dict:
        assert node == "/policy_node" and names == ["policy"]
        return {"policy": self.policy}


@pytest.fixture
def restore_signals():
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    yield
    for sig, handler in saved.items():
        signal.signal(sig, handler)


@pytest.mark.skipif(not (POLICIES_DIR / "go1_fault_aware").is_dir(), reason="needs the shipped bundle")
def test_cmd_5_0_0_says_it_is_clamped(monkeypatch, capsys, restore_signals):
    """Before, `cli cmd 5 0 0` published 5 m/s, exited 0 and said nothing; the policy node walked at 1.5."""
    client = StandInClient("go1_fault_aware")
    monkeypatch.setattr(cli, "_client", lambda: client)
    assert cli.main(["cmd", "5", "0", "0", "--duration", "0.2"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["cmd: the policy node clamps vx 5 to 1.5 m/s (range [-1, 1.5]): the command ranges of its bundle "
                   "go1_fault_aware"]
    assert client.published[0].linear.x == 5.0 and client.published[-1].linear.x == 0.0  # as given, then zero


@pytest.mark.skipif(not (POLICIES_DIR / "go1_fault_aware").is_dir(), reason="needs the shipped bundle")
def test_cmd_in_range_says_nothing_more(monkeypatch, capsys, restore_signals):
    monkeypatch.setattr(cli, "_client", lambda: StandInClient("go1_fault_aware"))
    assert cli.main(["cmd", "1.0", "0", "0", "--duration", "0.2"]) == 0
    assert capsys.readouterr().err == ""
