"""The Go1 model: mass, joint order, standing, and the physics of a zero-torque joint."""

import mujoco
import numpy as np
import pytest

from impaired_loco import model as go1
from impaired_loco import robot_spec as spec


@pytest.fixture(scope="module")
def full_model() -> mujoco.MjModel:
    return go1.load_model("full")


def test_total_mass_within_one_percent(full_model):
    mass = float(np.sum(full_model.body_mass))
    assert mass == pytest.approx(12.74, rel=0.01)
    assert mass == pytest.approx(spec.TOTAL_MASS, abs=1e-3)


def test_joint_and_actuator_order_equal_robot_spec(full_model):
    hinge_names = [full_model.joint(i).name for i in range(full_model.njnt) if full_model.jnt_type[i] == 3]
    assert tuple(hinge_names) == spec.JOINT_NAMES
    actuator_joints = [full_model.joint(full_model.actuator_trnid[i, 0]).name for i in range(full_model.nu)]
    assert tuple(actuator_joints) == spec.JOINT_NAMES
    assert tuple(full_model.actuator(i).name for i in range(full_model.nu)) == spec.JOINT_SHORT_NAMES


def test_model_limits_equal_robot_spec(full_model):
    ids = go1.ModelIds.of(full_model)
    jnt = [full_model.joint(n).id for n in spec.JOINT_NAMES]
    np.testing.assert_allclose(full_model.jnt_range[jnt, 0], spec.POSITION_LOWER)
    np.testing.assert_allclose(full_model.jnt_range[jnt, 1], spec.POSITION_UPPER)
    np.testing.assert_allclose(full_model.actuator_ctrlrange[:, 1], spec.TORQUE_LIMIT)
    home = full_model.key("home").qpos
    np.testing.assert_allclose(home[ids.qpos_joints], spec.DEFAULT_JOINT_POS)
    assert home[2] == pytest.approx(spec.DEFAULT_TRUNK_HEIGHT)
    assert full_model.opt.timestep == pytest.approx(spec.PHYSICS_DT)


def test_unknown_variant_names_the_valid_ones():
    with pytest.raises(ValueError, match="full, training"):
        go1.load_model("fast")


def _simulate_pd(model, seconds, q_target, kp, kd, zero_joint=None):
    """Run the motor-board PD law in Python every physics step, as the sim bridge does; returns trunk heights."""
    data = mujoco.MjData(model)
    go1.reset_to_home(model, data)
    ids = go1.ModelIds.of(model)
    kp = np.full(spec.NUM_JOINTS, kp)
    kd = np.full(spec.NUM_JOINTS, kd)
    if zero_joint is not None:
        kp[zero_joint] = kd[zero_joint] = 0.0
    zeros = np.zeros(spec.NUM_JOINTS)
    heights, qs = [], []
    for _ in range(int(round(seconds / model.opt.timestep))):
        q = data.qpos[ids.qpos_joints]
        dq = data.qvel[ids.qvel_joints]
        data.ctrl[:] = go1.pd_torque(q_target, zeros, kp, kd, zeros, q, dq)
        mujoco.mj_step(model, data)
        heights.append(data.qpos[2])
        qs.append(data.qpos[ids.qpos_joints].copy())
    return np.array(heights), np.array(qs)


@pytest.mark.parametrize("variant", go1.VARIANTS)
def test_standing_under_pd_keeps_trunk_height(variant):
    model = go1.load_model(variant)
    if variant == "training":
        # The training variant carries its PD law in the actuators; drive it with the same law in Python
        # through plain motors to test the contact simplifications alone.
        go1.to_torque_motors(model)
    heights, _ = _simulate_pd(model, 11.0, spec.DEFAULT_JOINT_POS, spec.STAND_KP, spec.STAND_KD)
    settled = heights[int(1.0 / model.opt.timestep)]
    after = heights[int(1.0 / model.opt.timestep):]
    assert settled > 0.2, "the robot did not stand"
    assert np.max(np.abs(after - settled)) < 0.02


def test_zero_torque_knee_folds_under_load(full_model):
    knee = spec.resolve_joint("FL_calf").index
    _, qs_normal = _simulate_pd(full_model, 2.0, spec.DEFAULT_JOINT_POS, spec.STAND_KP, spec.STAND_KD)
    heights, qs = _simulate_pd(full_model, 2.0, spec.DEFAULT_JOINT_POS, spec.STAND_KP, spec.STAND_KD, zero_joint=knee)
    # Healthy knee holds its angle; the limp knee is pushed away from its target by the robot's weight.
    assert abs(qs_normal[-1, knee] - spec.DEFAULT_JOINT_POS[knee]) < 0.15
    assert abs(qs[-1, knee] - spec.DEFAULT_JOINT_POS[knee]) > 0.5
    assert heights[-1] < 0.26


def test_training_servo_matches_motor_board_law():
    """One physics step with the in-actuator PD equals one with the PD computed in Python."""
    servo = go1.load_model("training")
    motor = go1.load_model("full")
    go1.apply_training_simplifications(motor)
    go1.to_torque_motors(motor)
    ids = go1.ModelIds.of(servo)
    rng = np.random.default_rng(0)
    target = spec.DEFAULT_JOINT_POS + rng.uniform(-0.3, 0.3, spec.NUM_JOINTS)
    d_servo, d_motor = mujoco.MjData(servo), mujoco.MjData(motor)
    for m, d in ((servo, d_servo), (motor, d_motor)):
        go1.reset_to_home(m, d)
        d.qvel[ids.qvel_joints] = rng.uniform(-2, 2, spec.NUM_JOINTS) if m is servo else d_servo.qvel[ids.qvel_joints]
    d_servo.ctrl[:] = target
    n = spec.NUM_JOINTS
    d_motor.ctrl[:] = go1.pd_torque(
        target, np.zeros(n), np.full(n, spec.POLICY_KP), np.full(n, spec.POLICY_KD), np.zeros(n),
        d_motor.qpos[ids.qpos_joints], d_motor.qvel[ids.qvel_joints],
    )
    mujoco.mj_forward(servo, d_servo)
    mujoco.mj_forward(motor, d_motor)
    np.testing.assert_allclose(d_servo.actuator_force, d_motor.actuator_force, atol=1e-9)


@pytest.mark.parametrize("variant", go1.VARIANTS)
def test_torque_motors_apply_ctrl_as_joint_torque_without_clamp(variant):
    """After to_torque_motors, actuator force = ctrl exactly, whatever q and dq, also beyond the motor's range."""
    model = go1.load_model(variant)
    go1.to_torque_motors(model)
    data = mujoco.MjData(model)
    go1.reset_to_home(model, data)
    ids = go1.ModelIds.of(model)
    rng = np.random.default_rng(1)
    data.qpos[ids.qpos_joints] += rng.uniform(-0.2, 0.2, spec.NUM_JOINTS)  # a servo's bias would show here
    data.qvel[ids.qvel_joints] = rng.uniform(-3.0, 3.0, spec.NUM_JOINTS)
    tau = spec.LOCK_TORQUE_LIMIT * np.where(np.arange(spec.NUM_JOINTS) % 2 == 0, 1.0, -1.0)  # beyond TORQUE_LIMIT
    assert np.all(np.abs(tau) > spec.TORQUE_LIMIT)
    data.ctrl[:] = tau
    mujoco.mj_forward(model, data)
    np.testing.assert_array_equal(data.actuator_force, tau)
    np.testing.assert_allclose(data.qfrc_actuator[ids.qvel_joints], tau, rtol=1e-12)


@pytest.mark.parametrize("variant", go1.VARIANTS)
def test_place_lying_is_at_rest_one_millimetre_above_first_contact(variant):
    model = go1.load_model(variant)
    data = mujoco.MjData(model)
    ids = go1.ModelIds.of(model)
    go1.reset_to_home(model, data)
    data.qvel[:] = 1.0
    data.time = 3.0
    go1.place_lying(model, data)
    np.testing.assert_array_equal(data.qpos[ids.qpos_joints], spec.LYING_JOINT_POS)
    np.testing.assert_array_equal(data.qpos[3:7], [1.0, 0.0, 0.0, 0.0])
    assert not np.any(data.qvel) and data.time == 0.0
    height = float(data.qpos[2])
    assert 0.0 < height < spec.DEFAULT_TRUNK_HEIGHT
    assert data.ncon == 0
    # The lowest contact-free height is 1 mm below: 0.9 mm lower still has no contact, 1.1 mm lower has one.
    probe = mujoco.MjData(model)
    probe.qpos[:] = data.qpos
    for drop, contact in ((0.9e-3, False), (1.1e-3, True)):
        probe.qpos[2] = height - drop
        mujoco.mj_forward(model, probe)
        assert (probe.ncon > 0) == contact, f"{drop * 1e3} mm lower: ncon {probe.ncon}"
