"""The student's distillation (impaired_loco/train/distill.py): its learning-rate schedule and its fault draws."""

import numpy as np
import pytest
import torch

from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode
from impaired_loco.train import scenarios


def test_the_distillation_learning_rate_falls_linearly_to_its_final_fraction():
    from impaired_loco.train.distill import student_schedule

    def rates(final_fraction: float, iterations: int) -> list[float]:
        optimizer = torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))], lr=0.1)  # replaced by the start rate
        schedule = student_schedule(optimizer, 1e-3, final_fraction, iterations)
        seen = []
        for _ in range(iterations):
            seen.append(optimizer.param_groups[0]["lr"])
            optimizer.step()
            schedule.step()
        return seen

    falling = rates(0.05, 5)
    assert falling[0] == pytest.approx(1e-3) and falling[-1] == pytest.approx(5e-5)
    assert all(a > b for a, b in zip(falling, falling[1:]))
    assert rates(1.0, 5)[3] == pytest.approx(1e-3)
    assert rates(0.05, 1) == [pytest.approx(1e-3)]  # a single iteration keeps the start rate


def test_the_distillation_draws_faults_from_where_the_runs_sampler_ended():
    """The student's rollouts start with the run's fault errors (a fault it fell under stays drawn more), and the
    report carries each condition's error at the end."""
    from impaired_loco.train import distill
    from impaired_loco.train import runner as runner_mod

    cfg = runner_mod.TrainConfig(name="dis", variant="fault_aware")
    cfg.env.num_envs, cfg.ppo.num_steps_per_env = 8, 4
    run = runner_mod.Runner(cfg)
    run.curriculum.level = scenarios.NUM_LEVELS - 1
    rl_calf = spec.JOINT_SHORT_NAMES.index("RL_calf") + 1
    (hard,) = scenarios.condition_index(np.array([rl_calf]), np.array([FaultMode.ZERO_TORQUE]))
    run.env.fault_sampler.error[hard] = 1.0
    report = distill.distill(run, distill.DistillConfig(iterations=1, num_steps=4, num_envs=8, warmup_iterations=0),
                             progress=False)
    assert report["fault_error_last"]["RL_calf zero_torque"] > 0.9
    assert report["fault_error_last"]["FL_calf zero_torque"] == pytest.approx(0.2)
