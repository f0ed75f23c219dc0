"""Commands the env trains on (every kind the paper's robot did) and the tracking rewards that pay for them."""

import json

import numpy as np
import pytest

from impaired_loco import policy_bundle
from impaired_loco.train import rewards
from impaired_loco.train.env import EnvConfig, Go1MaskingEnv
from impaired_loco.train.runner import Runner, TrainConfig


def reward_inputs(n: int, **overrides: np.ndarray) -> rewards.RewardInputs:
    """n envs upright, feet on the ground, standing still; `overrides` replace fields."""
    fields = dict(
        command=np.zeros((n, 3)), base_lin_vel=np.zeros((n, 3)), base_ang_vel=np.zeros((n, 3)),
        gravity=np.tile([0, 0, -1.0], (n, 1)), torques=np.zeros((n, 12)), action=np.zeros((n, 12)),
        last_action=np.zeros((n, 12)), joint_pos_error=np.zeros((n, 12)), first_contact=np.zeros((n, 4), bool),
        air_time=np.zeros((n, 4)), foot_force=np.zeros((n, 4)), foot_vel_xy=np.zeros((n, 4)),
        foot_height=np.zeros((n, 4)), desired_contact=np.zeros((n, 4)), swing_progress=np.zeros((n, 4)),
    )
    return rewards.RewardInputs(**{**fields, **overrides})


@pytest.fixture(scope="module")
def commands() -> tuple[EnvConfig, np.ndarray]:
    env = Go1MaskingEnv(EnvConfig(num_envs=2, seed=5, terrain_share=0.0))
    try:
        return env.cfg, env._sample_commands(np.arange(40000))
    finally:
        env.close()


def test_every_kind_of_command_has_its_share_within_the_ranges(commands):
    cfg, cmd = commands
    low, high = np.array(cfg.command_ranges).T
    assert np.all(cmd >= low) and np.all(cmd <= high)
    moving = 1.0 - cfg.zero_command_prob
    side = (np.abs(cmd[:, 1]) <= cfg.focus_lateral) & (np.abs(cmd[:, 2]) <= cfg.focus_yaw)

    def share(mask: np.ndarray) -> float:
        return float(np.mean(mask))

    fast = side & (cmd[:, 0] >= cfg.forward_focus_range[0]) & (cmd[:, 0] <= cfg.forward_focus_range[1])
    slow = side & (cmd[:, 0] >= cfg.slow_focus_range[0]) & (cmd[:, 0] <= cfg.slow_focus_range[1])
    in_place = np.all(cmd[:, :2] == 0.0, axis=1) & (np.abs(cmd[:, 2]) >= cfg.turn_in_place_range[0])
    sideways = ((np.abs(cmd[:, 1]) >= cfg.lateral_focus_range[0]) & (np.abs(cmd[:, 0]) <= cfg.focus_lateral)
                & (np.abs(cmd[:, 2]) <= cfg.focus_yaw))
    # The uniform rest lands in these boxes too, but rarely (well under the tolerance).
    assert share(fast) == pytest.approx(cfg.forward_focus_prob * moving, abs=0.02)
    assert share(slow) == pytest.approx(cfg.slow_focus_prob * moving, abs=0.02)
    assert share(in_place) == pytest.approx(cfg.turn_in_place_prob * moving, abs=0.01)
    assert share(sideways) == pytest.approx(cfg.lateral_focus_prob * moving, abs=0.02)
    assert share(np.all(cmd == 0.0, axis=1)) == pytest.approx(cfg.zero_command_prob, abs=0.01)


def test_turning_in_place_reaches_the_papers_rates_both_ways(commands):
    cfg, cmd = commands
    in_place = np.all(cmd[:, :2] == 0.0, axis=1) & (cmd[:, 2] != 0.0)
    yaw = cmd[in_place, 2]
    # Table II: 3.46 rad/s with all joints working; the range must hold it, and it is drawn up to the top.
    assert cfg.command_ranges[2][0] <= -3.46 and cfg.command_ranges[2][1] >= 3.46
    assert np.abs(yaw).max() > 3.4 and np.mean(yaw > 0) == pytest.approx(0.5, abs=0.03)
    assert np.mean(np.abs(yaw) > 2.5) > 0.25  # fast turns are not a rare tail
    assert cmd[:, 0].max() > 1.45  # forward up to the bundles' top speed


def test_the_bundle_records_the_env_configs_ranges(tmp_path):
    cfg = TrainConfig(name="ranges", log_dir=str(tmp_path), checkpoint_interval=10**9)
    cfg.env.num_envs = 2
    cfg.env.command_ranges = ((-0.8, 1.2), (-0.4, 0.4), (-3.2, 3.2))
    run = Runner(cfg)
    try:
        out = run.export(tmp_path / "bundle")
    finally:
        run.env.close()
    ranges = json.loads((out / "metadata.json").read_text())["command_ranges"]
    assert ranges == [list(r) for r in cfg.env.command_ranges]
    assert np.array_equal(policy_bundle.PolicyBundle.load(out).command_ranges, np.array(ranges))


def test_the_shipped_bundles_keep_their_ranges():
    loaded = policy_bundle.PolicyBundle.load("go1_fault_aware")
    np.testing.assert_array_equal(loaded.command_ranges, [[-1.0, 1.5], [-0.3, 0.3], [-0.5, 0.5]])


def test_yaw_tracking_pays_for_the_last_tenths_and_still_pulls_a_fast_turn():
    command = np.array([[0.5, 0, 0.5], [0.5, 0, 0.5], [0.0, 0, 3.0], [0.0, 0, 3.0]])
    yaw = np.array([0.5, 0.27, 1.5, 0.0])
    r = reward_inputs(4, command=command, base_lin_vel=command * [1, 1, 0],
                      base_ang_vel=np.stack([np.zeros(4), np.zeros(4), yaw], axis=1))
    fine, broad = rewards.fine_tracking_ang_vel(r), rewards.tracking_ang_vel(r)
    # Half of a 0.5 rad/s turn (the shipped bundles) loses most of the fine term.
    assert fine[1] / fine[0] < 0.4
    # Half of a 3 rad/s turn in place still earns a fifth of the broad term; a sigma of 0.25 gave exp(-9).
    assert broad[2] > 0.2 and broad[2] > 1000 * np.exp(-1.5**2 / rewards.TRACKING_SIGMA)
    assert broad[3] < broad[2]


def test_sideways_tracking_pays_for_the_last_tenth():
    command = np.array([[0.0, 0.3, 0.0], [0.0, 0.3, 0.0]])
    r = reward_inputs(2, command=command, base_lin_vel=np.array([[0.0, 0.3, 0.0], [0.0, 0.18, 0.0]]))
    _, parts = rewards.compute(r, normal=np.array([True, True]), dt=0.02)
    lost = 1.0 - parts["fine_tracking_lin_vel"][1] / parts["fine_tracking_lin_vel"][0]
    assert lost > 0.2 and lost > 3 * (1.0 - parts["tracking_lin_vel"][1] / parts["tracking_lin_vel"][0])


def test_turning_in_place_is_stepping_for_the_air_time_term():
    command = np.array([[0.0, 0, 2.0], [0.0, 0, 0.0], [0.0, 0, 0.1]])
    r = reward_inputs(3, command=command, first_contact=np.ones((3, 4), bool),
                      air_time=np.full((3, 4), rewards.AIR_TIME_MAX))
    paid = rewards.feet_air_time(r)
    assert paid[0] > 0.0 and paid[1] == 0.0 and paid[2] == 0.0


def test_the_turning_and_terrain_suites_score_what_was_asked_for(tmp_path, monkeypatch):
    from impaired_loco.train import evaluate
    from impaired_loco.train.export import export_random_bundle

    # Short episodes, one terrain: the suites' plumbing, not the policy's figures.
    monkeypatch.setattr(evaluate, "EPISODE_S", 2.5)
    monkeypatch.setattr(evaluate, "TERRAINS", {"uneven 4 cm": {"roughness": 0.04}})
    bundle = policy_bundle.PolicyBundle.load(export_random_bundle(tmp_path / "rand"))
    turning = evaluate.evaluate_turning(bundle, episodes=1, seed=0, progress=False, variant="training")
    rows = {r["condition"]: r for r in turning["rows"]}
    assert len(rows) == 2 + 12 + 24
    in_place = rows["turn in place 3.0"]
    # The random bundle's yaw range is +-0.5 rad/s: it is sent 0.5 and scored against the 3.0 asked for.
    assert in_place["command"] == [0.0, 0.0, 3.0] and in_place["sent"] == [0.0, 0.0, 0.5]
    assert in_place["rmse_yaw"] > 2.0 and not turning["targets_met"]["turn_in_place_normal"]
    assert {c.split()[0].split("_")[0] for c in rows if c.endswith("turn in place 3.0") and c[0] in "FR"} == {"FL", "RR"}
    assert sum(c.endswith("@ 0.4 + yaw 0.3") for c in rows) == 24 and "sent" not in rows["forward 1.5"]
    terrain = evaluate.evaluate_terrain(bundle, episodes=1, seed=0, progress=False, variant="training")
    assert [r["condition"] for r in terrain["rows"]][:2] == ["uneven 4 cm normal", "uneven 4 cm FL_hip zero_torque"]
    assert len(terrain["rows"]) == 13 and terrain["targets_met"] == {"terrain": False}
    lines = evaluate._turning_and_terrain_markdown([{"turning": turning, "terrain": terrain}], ["rand"])
    text = "\n".join(lines)
    assert "turn in place 3.0" in text and "(sent [0.0, 0.0, 0.5])" in text and "uneven 4 cm RR_calf locked" in text
