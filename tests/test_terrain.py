"""Terrain: slopes as tilted gravity, uneven ground as a periodic height field, heights above the ground, and a
blind actor."""

import mujoco
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from impaired_loco import model as go1
from impaired_loco import observation as obs_mod
from impaired_loco.train import terrain as tr
from impaired_loco.train.env import EnvConfig, Go1MaskingEnv, nominal_env_config


def batch(n: int, seed: int = 0) -> tr.TerrainBatch:
    models = [go1.load_model("training", terrain=True) for _ in range(n)]
    return tr.TerrainBatch(models, tr.TerrainConfig(share=1.0), np.random.default_rng(seed))


def ray_height(m: mujoco.MjModel, d: mujoco.MjData, xy: np.ndarray) -> float | None:
    geom = np.zeros(1, np.int32)
    dist = mujoco.mj_ray(m, d, np.array([xy[0], xy[1], 2.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geom)
    return None if m.geom_bodyid[geom[0]] != 0 else 2.0 - dist


def test_the_ground_height_is_what_mujoco_sees_on_uneven_ground():
    t = batch(2)
    t.set(np.arange(2), np.array([tr.ROUGH, tr.FLAT]), np.zeros(2), np.zeros(2), np.array([0.05, 0.0]),
          np.array([3, 0]))
    pts = np.random.default_rng(1).uniform(-1.9, 1.9, (2, 200, 2))
    ours = t.ground_height(pts)
    for i, m in enumerate(t.models):
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        seen = [(ray_height(m, d, p), h) for p, h in zip(pts[i], ours[i])]
        err = np.array([a - b for a, b in seen if a is not None])
        assert len(err) > 150 and np.abs(err).max() < 1e-3
    assert ours[0].max() > 0.04 and ours[0].min() >= 0.0 and np.all(ours[1] == 0.0)


@settings(deadline=None, max_examples=50)
@given(x=st.floats(-20.0, 20.0), y=st.floats(-20.0, 20.0))
def test_wrapping_moves_by_whole_periods_onto_the_same_ground(x, y):
    t = batch(1)
    t.set(np.array([0]), np.array([tr.ROUGH]), np.zeros(1), np.zeros(1), np.array([0.04]), np.array([1]))
    xy = np.array([[x, y]])
    moved = xy + t.wrap(xy)
    assert np.all(np.abs(moved) <= 0.5 * go1.TERRAIN_PERIOD + 1e-9)
    # Feet up to 0.4 m from the trunk stay on the field, whose edge is a full period from its centre.
    assert 0.5 * go1.TERRAIN_PERIOD + 0.4 < 0.5 * go1.TERRAIN_TILES * go1.TERRAIN_PERIOD
    assert t.ground_height(moved) == pytest.approx(t.ground_height(xy), abs=1e-9)


def test_a_slope_is_gravity_tilted_and_the_imu_reads_true_gravity():
    t = batch(1)
    angle, heading = np.deg2rad([10.0]), np.array([0.6])
    t.set(np.array([0]), np.array([tr.SLOPE]), angle, heading, np.zeros(1), np.zeros(1, int))
    up = tr.up_vector(angle, heading)[0]
    np.testing.assert_allclose(t.models[0].opt.gravity, -tr.GRAVITY * up)
    # A trunk level on the slope (MuJoCo's identity) is tilted by the slope relative to true gravity, pitched up
    # when facing uphill.
    facing_uphill = np.array([[np.cos(heading[0] / 2), 0.0, 0.0, np.sin(heading[0] / 2)]])
    g = obs_mod.projected_gravity(t.imu_quat(facing_uphill))[0]
    assert np.degrees(np.arccos(-g[2])) == pytest.approx(10.0, abs=1e-6)
    assert g[0] < 0.0 and abs(g[1]) < 1e-9  # gravity points backwards in the trunk frame: nose up
    # Going uphill means gaining true height.
    assert up @ np.array([np.cos(heading[0]), np.sin(heading[0]), 0.0]) > 0.0


def test_a_standing_robot_stays_up_on_every_terrain_and_heights_are_above_the_ground():
    env = Go1MaskingEnv(EnvConfig(num_envs=24, seed=2, terrain_share=1.0, masking=False, push_interval_s=1e6))
    try:
        n = env.num_envs
        kind = np.repeat([tr.FLAT, tr.SLOPE, tr.ROUGH], n // 3)
        env.terrain.set(np.arange(n), kind, np.deg2rad(np.where(kind == tr.SLOPE, 10.0, 4.0)),
                        np.linspace(-3, 3, n), np.where(kind == tr.ROUGH, 0.05, 0.0), np.arange(n) % tr.NUM_PATTERNS)
        env.fixed_command = np.zeros(3)
        env.restart()  # draws terrain again: pin it back as an evaluation would
        env.pin_dynamics(slope_deg=np.where(kind == tr.SLOPE, 10.0, np.where(kind == tr.ROUGH, 4.0, 0.0)),
                         roughness=np.where(kind == tr.ROUGH, 0.05, 0.0), friction=np.full(n, 1.0))
        assert np.array_equal(env.terrain.kind, kind)
        fell = np.zeros(n, bool)
        for _ in range(100):
            _, _, _, extras = env.step(torch.zeros(n, 12))
            fell |= extras["fell"]
        assert not fell.any()
        height = env._critic_extras()[:, -1]  # standing on zero actions: about 0.22 m on flat ground
        assert np.all((height > 0.17) & (height < 0.3))
        rough = kind == tr.ROUGH
        # Above the bumps, not above the height field's zero level.
        assert np.mean(env.buf.state[rough, env._qpos][:, 2] - height[rough]) > 0.01
    finally:
        env.close()


def test_the_actor_is_blind_to_the_terrain():
    """Same robot state and sensors, different ground under it: the actor's observation is the same."""
    cfg = EnvConfig(num_envs=2, seed=4, terrain_share=1.0, noise_joint_pos=0.0, noise_joint_vel=0.0, noise_gyro=0.0,
                    noise_quat=0.0, noise_foot_force=0.0, foot_force_dropout=0.0, bias_joint_pos=0.0, bias_gyro=0.0,
                    bias_tilt=0.0)
    env = Go1MaskingEnv(cfg)
    try:
        env.terrain.set(np.arange(2), np.array([tr.FLAT, tr.ROUGH]), np.zeros(2), np.zeros(2), np.array([0.0, 0.05]),
                        np.zeros(2, int))
        env.buf.state[1] = env.buf.state[0]
        env.buf.sensordata[1] = env.buf.sensordata[0]
        env.buf.command[1] = env.buf.command[0]
        env.pipeline.reset()
        obs = env._observe()
        np.testing.assert_array_equal(obs[0], obs[1])
        assert obs.shape[1] == obs_mod.OBS_DIM
    finally:
        env.close()


def test_flat_evaluations_build_the_model_as_before():
    env = Go1MaskingEnv(nominal_env_config(num_envs=1))
    try:
        plain = go1.load_model("training")
        assert env.models[0].ngeom == plain.ngeom and env.models[0].nhfield == 0 and not env.terrain.enabled
    finally:
        env.close()


def test_the_full_model_with_terrain_keeps_the_robots_collisions():
    full, with_terrain = go1.load_model("full"), go1.load_model("full", terrain=True)
    assert with_terrain.ngeom == full.ngeom + 1
    robot = [i for i in range(full.ngeom) if full.geom_bodyid[i] != 0]
    names = [full.geom(i).name for i in robot]
    assert [with_terrain.geom(n).contype for n in names if n] == [full.geom(n).contype for n in names if n]
    with pytest.raises(ValueError):
        go1.load_model("full", scene=False, terrain=True)
