"""The torque bound that trusts no reported velocity (issue 25) leaves a fast walk alone.

The bound scales a joint's gains down whenever the torque the command could ask for, over every true state within
the report's plausible error (any velocity up to |dq| + velocity_error), passes the limit. A walking gait moves
its joints fast, so the worry is that the bound scales a normal gait's gains down and the robot walks softer on
the hardware than it was trained to. The shipped bundle walks at 1.0 m/s in the Controller on the sim bridge's
simulator, in-process on sim time (no timing in this test), and every command goes through the bridge's
SafetyLayer for the state of each physics step before the simulator applies it, as the hardware bridge would.
"""

from __future__ import annotations

import numpy as np
import pytest

from impaired_loco import robot_spec as spec
from impaired_loco.policy_bundle import POLICIES_DIR, PolicyBundle

from impaired_loco.safety import worst_torque

from go1_hw_bridge.safety import SafetyConfig, SafetyLayer
from go1_hw_bridge.signals import RobotState

pytestmark = pytest.mark.slow
TRAINED = POLICIES_DIR / "go1_fault_aware"
SPEED = 1.0  # m/s asked
WALK_S = 6.0  # s of walking after the stand


def walk(safety: SafetyLayer) -> dict[str, float]:
    from go1_sim_bridge.simulator import Go1Simulator
    from impaired_loco_controller.controller import Controller, ControllerConfig, Mode, Sensors, low_state_sensors

    import dataclasses

    sim = Go1Simulator("full", "standing", command_timeout=1.0)
    ctl = Controller(PolicyBundle.load(TRAINED), dataclasses.replace(ControllerConfig(), stand_duration=0.6))
    sensors, walk_start, x0 = Sensors(), None, 0.0
    steps = scaled = limited = 0
    worst = 1.0  # smallest kp factor the bound applied
    used = 0.0  # largest fraction of the torque limit the bound found the command could ask for
    limits = safety.config.limits
    while walk_start is None or sim.time < walk_start + WALK_S:
        s = sim.state()
        w, x, y, z = s.quat_wxyz
        sensors = low_state_sensors(sensors, sim.time, s.q, s.dq, True, np.array([x, y, z, w]), s.gyro, True,
                                    s.foot_force)
        if ctl.mode is Mode.PASSIVE:
            assert ctl.request("stand", sensors, sim.time)[0]
        elif ctl.mode is Mode.STAND_UP and ctl.standing(sim.time):
            assert ctl.request("walk", sensors, sim.time)[0]
            walk_start, x0 = sim.time, float(s.base_pos[0])
        if walk_start is not None:
            ctl.commands.update(np.array([SPEED, 0.0, 0.0]), sim.time)
        result = ctl.step(sensors, sim.time)
        assert result.mode is not Mode.DAMPING, [e.text for e in result.events]
        for _ in range(spec.CONTROL_DECIMATION):
            s = sim.state()
            state = RobotState(stamp=sim.time, q=s.q, dq=s.dq, tau_est=s.tau, quaternion=s.quat_wxyz)
            sent = safety.filter(result.command, state)
            assert sent.trip is None, sent.trip
            if walk_start is not None:
                steps += 1
                kp = np.asarray(result.command.kp)
                factor = np.where(kp > 0.0, np.asarray(sent.targets.kp) / np.where(kp > 0.0, kp, 1.0), 1.0)
                scaled += bool(np.any(factor < 1.0 - 1e-9))
                limited += sent.targets is not result.command and not np.allclose(
                    np.asarray(sent.targets.q), np.asarray(result.command.q))
                worst = min(worst, float(factor.min()))
                error_q, speed = limits.state_error(s.dq)
                used = max(used, float(np.max(worst_torque(result.command, s.q, error_q, speed)
                                              / limits.torque_limit)))
            assert sim.set_command(sent.targets) is None
            sim.step()
    return {"steps": steps, "gains_scaled": scaled, "targets_moved": limited, "worst_kp_factor": worst, "limit_used": used,
            "distance_m": float(sim.state().base_pos[0]) - x0,
            "torque_limited": safety.counters["torque_limited"]}


@pytest.mark.skipif(not (TRAINED / "metadata.json").is_file(), reason=f"no trained bundle at {TRAINED}")
def test_a_walk_at_one_metre_per_second_keeps_its_gains():
    result = walk(SafetyLayer(SafetyConfig()))
    print(f"1.0 m/s for {WALK_S:g} s: {result}")
    assert result["distance_m"] > SPEED * WALK_S / 2, result  # it walked
    assert result["gains_scaled"] == 0, result
