"""Command shaping: the policy sees the stick through slew-rate limits, and no in-range reversal makes it fall.

Issue 25: full-stick reversals inside the bundle's ranges ((-1.0, 0.3, -0.5) <-> (1.5, -0.3, 0.0) every 2 s) made
the simulated robot fall in 3 of 6 and 4 of 6 runs; the commands were clamped but handed to the policy at once.
The walking tests run the shipped bundle in the Controller on the sim bridge's simulator, in-process, through
benchmarks/command_slew_bench.py (which measures all 28 corner pairs: benchmarks/command_slew.json).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from impaired_loco import robot_spec as spec
from impaired_loco.policy_bundle import BundleError, PolicyBundle
from impaired_loco_controller.controller import ControllerConfig, Mode, SlewLimiter
from test_controller import make, sensors, stand_up, walking

sys.path.insert(0, str(Path(__file__).resolve().parents[4] / "benchmarks"))
import command_slew_bench as bench  # noqa: E402

RATES = np.array([ControllerConfig.slew_rate_vx, ControllerConfig.slew_rate_vy, ControllerConfig.slew_rate_yaw])
DT = spec.CONTROL_DT

commands = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3).map(np.array)


@given(st.lists(st.tuples(commands, st.floats(0.0, 0.2)), min_size=1, max_size=60))
def test_the_output_never_moves_faster_than_the_rates(steps):
    slew = SlewLimiter(RATES)
    now, previous = 0.0, slew.step(np.zeros(3), 0.0)
    for target, dt in steps:
        now += dt
        out = slew.step(target, now)
        assert np.all(np.abs(out - previous) <= RATES * dt + 1e-12)
        # It moves towards the target and never past it.
        assert np.all(np.abs(target - out) <= np.abs(target - previous) + 1e-12)
        previous = out


def test_a_reversal_moves_at_the_rate_and_ends_on_the_target():
    slew = SlewLimiter(RATES)
    slew.step(np.array([0.0, 0.0, 0.0]), 0.0)
    slew.output = np.array([-1.0, 0.3, -0.5])  # walking at one corner
    target = np.array([1.5, -0.3, 0.5])
    for k in range(1, 200):
        out = slew.step(target, k * DT)
        expected = np.array([-1.0, 0.3, -0.5]) + np.clip(target - [-1.0, 0.3, -0.5], -RATES * k * DT, RATES * k * DT)
        np.testing.assert_allclose(out, expected, atol=1e-9)
    np.testing.assert_allclose(out, target)


def test_a_stale_command_ramps_to_zero_instead_of_stepping():
    ctl = make()
    t = walking(ctl)
    seen = []
    # 100 steps of 1 m/s, then none: stale after cmd_vel_timeout (25 steps), at zero 1 s (50 steps) later.
    for i in range(200):
        if i < 100:
            ctl.commands.update(np.array([1.0, 0.0, 0.0]), t)
        ctl.step(sensors(t, q=spec.DEFAULT_JOINT_POS), t)
        seen.append(ctl.slew.output[0])
        t += DT
    assert ctl.mode is Mode.WALK
    assert max(np.abs(np.diff(seen))) <= RATES[0] * DT + 1e-9
    assert seen[99] == pytest.approx(1.0) and seen[-1] == pytest.approx(0.0)  # stopped, at the rate


def test_every_new_walk_starts_from_a_standing_command():
    ctl = make()
    t = walking(ctl)
    for _ in range(30):
        ctl.commands.update(np.array([1.5, 0.0, 0.0]), t)
        ctl.step(sensors(t, q=spec.DEFAULT_JOINT_POS), t)
        t += DT
    assert ctl.slew.output[0] > 0.5
    assert ctl.request("damp", sensors(t), t)[0]
    t = stand_up(ctl, t + DT)
    assert ctl.request("walk", sensors(t), t)[0]
    ctl.commands.update(np.array([1.5, 0.0, 0.0]), t)
    ctl.step(sensors(t, q=spec.DEFAULT_JOINT_POS), t)
    assert ctl.slew.output[0] == 0.0  # the first step of a walk: standing still


@pytest.fixture(scope="module")
def shipped_bundle() -> PolicyBundle:
    try:
        return PolicyBundle.load(bench.BUNDLE, backend="onnxruntime")
    except BundleError as exc:
        pytest.skip(f"no trained bundle: {exc}")


def vx_reversals(ranges: np.ndarray) -> list[tuple[tuple, tuple]]:
    """The corner pairs whose vx flips between its two ends: the reversals that fell without limits (5 of 56 runs
    of the 28 pairs at these two phases, all of them here; benchmarks/command_slew.json)."""
    return [(a, b) for a, b in bench.pairs(ranges) if a[0] != b[0]]


@pytest.mark.slow
def test_no_full_stick_reversal_between_range_corners_falls(shipped_bundle):
    config = ControllerConfig()
    falls = []
    for a, b in vx_reversals(shipped_bundle.command_ranges):
        for phase in (0, 3):  # the benchmark's first two gait phases
            run = bench.run_reversals(shipped_bundle, config, a, b, reversals=4, period=2.0, phase_steps=phase)
            if run.fell:
                falls.append(f"{a} <-> {b} phase {phase}: {run.why}")
    assert not falls, "\n".join(falls)
