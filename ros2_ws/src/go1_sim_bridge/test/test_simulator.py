"""The simulator core without ROS: PD every step, command timeout, faults at the actuator, lock-step, pacing."""

import math
import threading
import time

import mujoco
import numpy as np
import pytest

from go1_sim_bridge.simulator import (
    DeadlineClock,
    Go1Simulator,
    JointTargets,
    PhysicsLoop,
    RtfMeter,
)
from impaired_loco import model as go1
from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode

N = spec.NUM_JOINTS
FL_CALF = spec.resolve_joint("FL_calf").index
RR_HIP = spec.resolve_joint("RR_hip").index


def stand_command(kp: float = spec.STAND_KP, kd: float = spec.STAND_KD) -> JointTargets:
    return JointTargets(spec.DEFAULT_JOINT_POS.copy(), np.zeros(N), np.full(N, kp), np.full(N, kd), np.zeros(N))


@pytest.fixture
def sim() -> Go1Simulator:
    return Go1Simulator("training", "standing", command_timeout=0.1)


def _measured(sim):
    return sim.data.qpos[sim.ids.qpos_joints].copy(), sim.data.qvel[sim.ids.qvel_joints].copy()


def test_training_variant_actuators_are_plain_torque_motors(sim):
    m = sim.model
    assert np.all(m.actuator_biastype == mujoco.mjtBias.mjBIAS_NONE)
    np.testing.assert_array_equal(m.actuator_gainprm[:, 0], 1.0)
    # The training contact simplifications stay; only the solver's iteration cap is raised.
    trained = go1.load_model("training")
    assert m.opt.cone == trained.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert m.opt.ls_iterations == trained.opt.ls_iterations
    assert m.opt.iterations == max(trained.opt.iterations, 10)
    np.testing.assert_array_equal(m.geom_contype, trained.geom_contype)
    np.testing.assert_array_equal(m.geom_condim, trained.geom_condim)


def test_pd_law_is_applied_at_every_step(sim):
    cmd = JointTargets(
        spec.DEFAULT_JOINT_POS + 0.1, np.full(N, 0.2), np.full(N, 20.0), np.full(N, 0.7), np.full(N, 0.5)
    )
    passive = go1.load_model("training").dof_damping[sim.ids.qvel_joints]
    assert sim.set_command(cmd) is None
    taus = []
    for _ in range(5):  # one policy period: the command does not change, the torque must
        q, dq = _measured(sim)
        state, _ = sim.step()
        expected = np.clip(20.0 * (cmd.q - q) + 0.7 * (0.2 - dq) + 0.5, -spec.TORQUE_LIMIT, spec.TORQUE_LIMIT)
        np.testing.assert_allclose(state.tau, expected, atol=1e-12)
        # The kd dq term runs through MuJoCo's implicit joint damping: the motor adds it back.
        np.testing.assert_allclose(sim.data.actuator_force, expected + 0.7 * dq, atol=1e-12)
        np.testing.assert_allclose(sim.model.dof_damping[sim.ids.qvel_joints], passive + 0.7)
        taus.append(state.tau)
    assert not np.allclose(taus[0], taus[-1])
    assert not state.damping


def test_damping_before_any_command(sim):
    q, dq = _measured(sim)
    state, event = sim.step()
    assert state.damping and math.isinf(state.command_age)
    assert event is None  # damping from the start; the node logs that at start-up
    np.testing.assert_allclose(state.tau, np.clip(-spec.DAMPING_KD * dq, -spec.TORQUE_LIMIT, spec.TORQUE_LIMIT))


def test_a_stale_command_is_held_then_the_robot_stops_lies_down_and_damps_once(sim):
    cmd = JointTargets(spec.DEFAULT_JOINT_POS.copy(), np.full(N, 1.0), np.full(N, spec.POLICY_KP),
                       np.full(N, spec.POLICY_KD), np.full(N, 0.5))
    sim.set_command(cmd)
    ladder = sim.ladder.config
    events, first_damped, held = [], None, None
    steps = int(round((0.1 + ladder.to_damping()) / spec.PHYSICS_DT)) + 3
    for k in range(steps):
        _, dq = _measured(sim)
        state, event = sim.step()
        if event:
            events.append((k, event))
            if "holding" in event:
                held = sim._effective  # the last command's pose and gains, no velocity target, no feed-forward
        if state.damping and first_damped is None:
            first_damped = k
            np.testing.assert_allclose(state.tau, np.clip(-spec.DAMPING_KD * dq, -spec.TORQUE_LIMIT, spec.TORQUE_LIMIT))
    # The command is taken at t0; step k starts at t0 + k dt and sees age k dt: the hold at the first age > 0.1 s.
    assert [k for k, _ in events][:2] == [0, 25] or [k for k, _ in events][:2] == [0, 26]
    assert "following commands" in events[0][1] and "timeout 0.1 s): holding" in events[1][1]
    np.testing.assert_allclose(held[0], cmd.q)
    assert np.all(held[1] == 0.0) and np.all(held[2] == spec.POLICY_KP) and np.all(held[4] == 0.0)
    assert [e.split(":")[0] for _, e in events[2:]] == ["commands still late", "no commands", "lying down done"]
    assert first_damped is not None
    assert first_damped * spec.PHYSICS_DT <= 0.1 + ladder.to_damping() + 2 * spec.PHYSICS_DT
    sim.set_command(stand_command())
    state, event = sim.step()
    assert not state.damping and "following commands" in event


def test_a_fresh_command_during_the_hold_is_followed_again(sim):
    sim.set_command(stand_command())
    for _ in range(33):  # 132 ms: past the command timeout, inside the hold (50 ms)
        sim.step()
    assert sim.ladder.rung.value == "hold_last_command" and not sim.following
    sim.set_command(stand_command(kp=30.0))
    state, event = sim.step()
    assert sim.following and "following commands" in event and np.all(sim._effective[2] == 30.0)


@pytest.mark.parametrize(
    "bad, why",
    [
        (JointTargets(np.full(N, np.nan), np.zeros(N), np.zeros(N), np.zeros(N), np.zeros(N)), "NaN"),
        (JointTargets(np.zeros(N), np.zeros(N), np.full(N, -1.0), np.zeros(N), np.zeros(N)), ">= 0"),
        (JointTargets(np.zeros(4), np.zeros(N), np.zeros(N), np.zeros(N), np.zeros(N)), "4 entries"),
    ],
)
def test_bad_command_is_refused_and_drops_to_damping(sim, bad, why):
    sim.set_command(stand_command())
    sim.step()
    assert why in sim.set_command(bad)
    state, event = sim.step()
    assert state.damping and "damping" in event


def _faults(**modes):
    mode = np.zeros(N, dtype=np.uint8)
    lock = np.full(N, np.nan)
    for name, (m, angle) in modes.items():
        idx = spec.resolve_joint(name).index
        mode[idx], lock[idx] = m, angle
    return mode, lock


def test_zero_torque_fault_gives_no_torque_even_in_damping(sim):
    assert sim.set_faults(*_faults(FL_calf=(FaultMode.ZERO_TORQUE, np.nan))) is None
    cmd = stand_command()
    sim.set_command(JointTargets(cmd.q + 0.05, cmd.dq, cmd.kp, cmd.kd, cmd.tau))  # off the home pose: torque != 0
    for _ in range(10):
        state, _ = sim.step()
        assert state.tau[FL_CALF] == 0.0
        assert np.all(state.tau[np.arange(N) != FL_CALF] != 0.0)
    # Down the stop ladder into damping: the limp joint gets no torque at any rung, no damping either.
    for _ in range(int((0.1 + sim.ladder.config.to_damping()) / spec.PHYSICS_DT) + 5):
        state, _ = sim.step()
        assert state.tau[FL_CALF] == 0.0
    assert state.damping and state.tau[FL_CALF] == 0.0


def test_locked_fault_holds_the_joint_stiffly(sim):
    lock = spec.DEFAULT_JOINT_POS[RR_HIP] + 0.2
    sim.set_faults(*_faults(RR_hip=(FaultMode.LOCKED, lock)))
    cmd = stand_command()
    q, dq = _measured(sim)
    sim.set_command(cmd)
    state, _ = sim.step()
    # 300 (lock - q) - 3 dq: 0.2 rad from the lock is 60 N m, beyond the 23.7 N m motor limit, inside the lock's.
    expected = np.clip(spec.LOCK_KP * (lock - q[RR_HIP]) - spec.LOCK_KD * dq[RR_HIP], -200, 200)
    assert state.tau[RR_HIP] == pytest.approx(expected)
    assert abs(state.tau[RR_HIP]) > spec.TORQUE_LIMIT[RR_HIP]
    for k in range(250):
        if k % 5 == 0:
            sim.set_command(cmd)
        state, _ = sim.step()
    assert state.q[RR_HIP] == pytest.approx(lock, abs=0.03)


def test_bad_faults_are_refused_and_the_old_ones_kept(sim):
    good = _faults(FL_calf=(FaultMode.ZERO_TORQUE, np.nan))
    sim.set_faults(*good)
    mode, lock = _faults(FL_calf=(FaultMode.LOCKED, 1.0))  # FL_calf range is -2.818 .. -0.888 rad
    assert "outside" in sim.set_faults(mode, lock)
    np.testing.assert_array_equal(sim.faults[0], good[0])
    assert sim.active_fault_count() == 1


def test_standing_sensors(sim):
    for k in range(250):
        if k % 5 == 0:
            sim.set_command(stand_command())
        state, _ = sim.step()
    weight = spec.TOTAL_MASS * 9.81
    assert state.foot_force.sum() == pytest.approx(weight, rel=0.1)
    assert state.contact.all()
    assert state.acc[2] == pytest.approx(9.81, abs=0.3)  # specific force: gravity, at rest
    np.testing.assert_allclose(state.gyro, 0.0, atol=0.05)
    assert state.quat_wxyz[0] == pytest.approx(1.0, abs=1e-3)


def test_base_velocity_is_in_the_body_frame(sim):
    yaw = math.pi / 2
    sim.data.qpos[3:7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    sim.data.qvel[0:3] = (1.0, 0.0, 0.0)  # world +x; the trunk faces world +y, so that is its right (-y)
    state = sim.state()
    np.testing.assert_allclose(state.base_lin_vel, (0.0, -1.0, 0.0), atol=1e-12)


def test_lying_pose_starts_low_without_penetration():
    sim = Go1Simulator("full", "lying")
    np.testing.assert_allclose(sim.state().q, spec.LYING_JOINT_POS)
    assert sim.state().base_pos[2] < 0.5 * spec.DEFAULT_TRUNK_HEIGHT
    assert sim.data.ncon == 0
    for _ in range(50):
        state, _ = sim.step()
    assert state.base_pos[2] < 0.5 * spec.DEFAULT_TRUNK_HEIGHT and sim.data.ncon > 0


def test_divergence_resets_to_the_initial_pose_in_damping():
    warnings = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(warnings.append)  # instead of MUJOCO_LOG.TXT in the working directory
    try:
        sim = Go1Simulator("training", "lying")
        sim.set_command(stand_command())
        sim.step()
        sim.data.qvel[0] = np.nan  # what a diverged step leaves behind
        before = sim.time
        state, event = sim.step()
    finally:
        mujoco.set_mju_user_warning(previous)
    assert warnings and "diverged" in event
    assert state.time > before  # sim time stays monotonic
    assert state.damping and sim.divergences == 1
    np.testing.assert_allclose(state.q, spec.LYING_JOINT_POS)
    state, event = sim.step()
    assert event is None and sim.divergences == 1


@pytest.mark.parametrize("pose", ["standing", "lying"])
def test_damped_robot_lies_on_the_floor_for_10_s_without_diverging(pose):
    """Damping kd 5 at 250 Hz and the training contact model, the cases that once blew up."""
    sim = Go1Simulator("training", pose)
    for _ in range(int(10.0 / spec.PHYSICS_DT)):
        state, _ = sim.step()
    assert sim.divergences == 0
    assert state.base_pos[2] < 0.5 * spec.DEFAULT_TRUNK_HEIGHT  # sank or stayed down
    assert np.abs(state.dq).max() < 0.5  # at rest, not jittering


def test_rtf_meter():
    meter = RtfMeter()
    assert meter.sample(0.0, 10.0) is None
    assert meter.sample(1.0, 12.0) == pytest.approx(0.5)
    assert meter.sample(2.0, 12.0) is None  # no wall time passed
    assert meter.sample(4.0, 13.0) == pytest.approx(2.0)


def test_deadline_clock_sleeps_to_absolute_deadlines_and_resyncs():
    now = [100.0]
    sleeps = []

    def sleep(dt):
        sleeps.append(dt)
        now[0] += dt + 0.0003  # every sleep overshoots by 0.3 ms

    clock = DeadlineClock(0.004, max_lag=0.1, clock=lambda: now[0], sleep=sleep)
    clock.start()
    for _ in range(3):
        now[0] += 0.001  # 1 ms of work per step
        clock.wait_next()
    # Deadlines 100.004, 100.008, 100.012: the overshoot is not carried into the next period.
    assert sleeps == pytest.approx([0.003, 0.0027, 0.0027])
    assert now[0] == pytest.approx(100.0123)
    now[0] += 0.5  # a stall
    clock.wait_next()
    assert clock.resyncs == 1 and len(sleeps) == 3
    clock.wait_next()
    assert sleeps[-1] == pytest.approx(0.004)  # counting from the resync


def test_lockstep_advances_exactly_one_policy_period_per_command(sim):
    states = []
    loop = PhysicsLoop(sim, states.append, lockstep=True, idle_period=0.05)
    loop.start()
    try:
        time.sleep(0.2)
        assert sim.steps == 0  # nothing moves without commands
        assert states  # but the state is re-sent while waiting
        for _ in range(3):
            loop.submit(stand_command())
        deadline = time.monotonic() + 5.0
        while sim.steps < 3 * spec.CONTROL_DECIMATION and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.1)
        assert sim.steps == 3 * spec.CONTROL_DECIMATION == 15
        assert sim.time == pytest.approx(15 * spec.PHYSICS_DT)
        assert "NaN" in loop.submit(JointTargets(np.full(N, np.nan), *(np.zeros(N),) * 4))
    finally:
        loop.stop()
    stepped = [s.step for s in states if s.step > 0]
    assert stepped[:15] == list(range(1, 16)) and set(stepped[15:]) <= {15}  # then idle re-sends of step 15


def test_realtime_loop_keeps_real_time(sim):
    count = threading.Semaphore(0)
    loop = PhysicsLoop(sim, lambda state: count.release())
    start = time.perf_counter()
    loop.start()
    time.sleep(1.0)
    loop.stop()
    wall = time.perf_counter() - start
    rtf = sim.time / wall
    # Never ahead of real time; behind only by what a loaded 2-core machine costs.
    assert 0.8 < rtf <= 1.02, rtf
    assert sim.steps >= 0.8 * 1.0 / spec.PHYSICS_DT


def test_realtime_factor_scales_the_pace(sim):
    loop = PhysicsLoop(sim, lambda state: None, realtime_factor=0.5)
    start = time.perf_counter()
    loop.start()
    time.sleep(0.6)
    loop.stop()
    assert sim.time / (time.perf_counter() - start) == pytest.approx(0.5, abs=0.08)
    with pytest.raises(ValueError, match="realtime_factor"):
        PhysicsLoop(sim, lambda state: None, realtime_factor=0.0)


def test_constructor_validation():
    with pytest.raises(ValueError, match="standing, lying"):
        Go1Simulator("training", "sitting")
    with pytest.raises(ValueError, match="full, training"):
        Go1Simulator("fast")
    with pytest.raises(ValueError, match="command_timeout"):
        Go1Simulator("training", command_timeout=0.0)
