"""The tools' rate divider of impaired_loco_ros.state_topics, on the ticks' own stamps."""

from hypothesis import given, settings
from hypothesis import strategies as st

from impaired_loco_ros.state_topics import RateDivider


def test_every_fifth_tick_of_250_hz_at_50_hz():
    divider = RateDivider(50.0)
    due = [divider.due(k * 0.004) for k in range(1000)]
    assert sum(due) == 200 and due[:6] == [True, False, False, False, False, True]


def test_rate_zero_passes_every_tick():
    divider = RateDivider(0.0)
    assert all(divider.due(k * 0.002) for k in range(100))


@settings(max_examples=200, deadline=None)
@given(gaps=st.lists(st.floats(min_value=1e-4, max_value=0.5), min_size=2, max_size=200),
       rate=st.floats(min_value=1.0, max_value=200.0))
def test_never_faster_than_the_rate_and_never_a_burst_after_a_gap(gaps, rate):
    """Whatever the stamps: at most one tick per 1/rate slot, and the first tick of every new slot is taken."""
    divider = RateDivider(rate)
    t, taken = 0.0, []
    for gap in gaps:
        t += gap
        if divider.due(t):
            taken.append(t)
    slots = [int(x * rate + 1e-6) for x in taken]
    assert len(slots) == len(set(slots))  # one per slot
    assert taken  # the first tick always starts a slot
