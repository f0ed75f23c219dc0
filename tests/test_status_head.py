"""The status head's fit (impaired_loco/train/status_head.py)."""

import torch


def test_status_head_fit_learns_a_separable_problem_and_reports_held_out_accuracy():
    from impaired_loco.train import status_head
    from impaired_loco.train.networks import NUM_STATUS_CLASSES

    gen = torch.Generator().manual_seed(0)
    centers = torch.randn(NUM_STATUS_CLASSES, 128, generator=gen) * 3.0
    labels = torch.arange(NUM_STATUS_CLASSES).repeat(200)
    feats = centers[labels] + torch.randn(len(labels), 128, generator=gen)
    env_index = torch.arange(len(labels)) % 50
    head = torch.nn.Linear(128, NUM_STATUS_CLASSES)
    cfg = status_head.StatusHeadConfig(epochs=30, batch_size=512)
    report = status_head.fit(head, feats, labels, env_index, num_envs=50, cfg=cfg)
    assert report["samples_held_out"] == len(labels) // 5  # 10 of the 50 envs held out
    assert report["held_out_mean_accuracy_after"] > 0.95 > report["held_out_mean_accuracy_before"]
    assert len(report["held_out_accuracy_after"]) == NUM_STATUS_CLASSES
