"""Observation parity: one MuJoCo state gives the same o_t in training and through the sim bridge -> policy node path.

The training env builds o_t from its MjData; on the robot path the same numbers travel as the sim bridge reads
them (`Go1Simulator.state`), are packed into /low_state (`state_topics.fill_low_state`), serialized and
deserialized as DDS would carry them, unpacked by the policy node (`low_state_sensors`) and fed to the
controller's observation pipeline in its order (observe, act, record the action). Any difference in sensors,
frames, quaternion order, units or the gait clock shows up as a difference in o_t or the history.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from impaired_loco_interfaces.msg import LowState
from impaired_loco_ros.state_topics import fill_low_state
from rclpy.serialization import deserialize_message, serialize_message

from go1_sim_bridge.simulator import Go1Simulator
from impaired_loco.observation import ObservationPipeline
from impaired_loco.train.env import Go1MaskingEnv, nominal_env_config
from impaired_loco_controller.controller import Sensors, low_state_sensors

COMMAND = np.array([1.0, 0.0, 0.0])
STEPS = 100  # 2 s of walking: strides, foot contacts, a full gait clock


def _through_ros(sim: Go1Simulator, env: Go1MaskingEnv) -> Sensors:
    """The env's current MuJoCo state read out by the sim bridge's code and carried as a /low_state message."""
    state = np.empty(env.nstate)
    state[:] = env.buf.state[0]
    mujoco.mj_setState(sim.model, sim.data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    sim.data.sensordata[:] = env.buf.sensordata[0]  # the sensors of the last substep, as the env observes them
    s = sim.state()
    msg = LowState()
    fill_low_state(msg, msg.header.stamp, s.q, s.dq, s.tau, s.quat_wxyz, s.gyro, s.acc, s.foot_force)
    wire = deserialize_message(serialize_message(msg), LowState)
    return low_state_sensors(Sensors(), 0.0, wire.position, wire.velocity, wire.imu_valid, wire.orientation,
                             wire.angular_velocity, wire.feet_valid, wire.foot_force)


def test_one_state_gives_the_same_observation_in_training_and_through_the_ros_path(bundle):
    cfg = nominal_env_config(num_envs=1, seed=0, masking=False, friction_range=(0.8, 0.8), noise_joint_pos=0.0,
                             noise_joint_vel=0.0, noise_gyro=0.0, noise_quat=0.0)
    env = Go1MaskingEnv(cfg)
    sim = Go1Simulator(model_variant="training", initial_pose="standing", command_timeout=10.0)
    try:
        env.fixed_command = COMMAND
        env.restart()
        pipeline = ObservationPipeline(num_envs=1)  # what the controller keeps (Controller.pipeline)
        obs = env.get_observations()
        worst = 0.0
        for t in range(STEPS):
            sensors = _through_ros(sim, env)
            q, dq = sensors.joints.value
            quat, gyro = sensors.imu.value
            (force,) = sensors.feet.value
            o_ros = pipeline.observe(q[None], dq[None], gyro[None], quat[None], force[None], COMMAND[None])[0]
            o_env = obs["obs"].numpy()[0]
            np.testing.assert_allclose(o_ros, o_env, atol=1e-6, err_msg=f"o_t differs at step {t}")
            np.testing.assert_allclose(pipeline.history[0], obs["history"].numpy()[0], atol=1e-6)
            worst = max(worst, float(np.abs(o_ros - o_env).max()))
            action = bundle.act(o_env, obs["history"].numpy()[0]).action
            pipeline.record_action(action[None])
            obs, _, done, _ = env.step(torch_tensor(action[None]))
            assert not bool(done[0]), "the robot fell or timed out during the parity walk"
        assert worst <= 1e-6
    finally:
        env.close()


def torch_tensor(x: np.ndarray):
    import torch

    return torch.as_tensor(x, dtype=torch.float32)
