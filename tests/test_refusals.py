"""RefusalLog: every line of a repeated condition is rate-limited, the refusals and the recoveries alike."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from impaired_loco.refusals import RefusalLog


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_bad_and_valid_messages_alternating_log_once_a_period_each():
    """Issue 25: NaN /joint_commands alternating with valid ones at 50 Hz gave 3 'refused' lines and 148 'valid
    again' lines for 150 bad messages over 3 s."""
    clock = FakeClock()
    log = RefusalLog("/joint_commands", period=1.0, clock=clock)
    refused, recovered = [], []
    for _ in range(150):
        refused.append(log.note("invalid_commands", "q[FR_hip] is nan"))
        clock.now += 0.01
        recovered.append(log.recovered("invalid_commands", "valid /joint_commands again"))
        clock.now += 0.01
    refused_lines = [line for line in refused if line is not None]
    recovered_lines = [line for line in recovered if line is not None]
    assert len(refused_lines) == 3 and len(recovered_lines) == 3
    assert recovered_lines[0] == "valid /joint_commands again"
    assert recovered_lines[1] == "valid /joint_commands again (50 times since the last line)"
    assert log.totals["invalid_commands"] == log.recoveries["invalid_commands"] == 150


@given(st.lists(st.tuples(st.sampled_from(["note", "recovered"]), st.sampled_from(["a", "b"]),
                          st.floats(0.0, 0.5)), max_size=300))
def test_at_most_one_line_per_period_per_kind_and_cause_and_nothing_lost(events):
    clock = FakeClock()
    log = RefusalLog("/x", period=1.0, clock=clock)
    last: dict[tuple[str, str], float] = {}
    counted: dict[tuple[str, str], int] = {}
    for kind, cause, dt in events:
        clock.now += dt
        line = getattr(log, kind)(cause, "m")
        counted[(kind, cause)] = counted.get((kind, cause), 0) + 1
        if line is not None:
            assert clock.now - last.get((kind, cause), -1e9) >= 1.0
            last[(kind, cause)] = clock.now
    for (kind, cause), n in counted.items():
        assert (log.totals if kind == "note" else log.recoveries)[cause] == n
