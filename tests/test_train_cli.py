"""The training command line (impaired_loco/train/cli.py): smoke runs, SIGTERM, calibrate-status, distill-student,
export, and their one-line refusals."""

import json
import subprocess
import sys

import numpy as np
import torch

from impaired_loco import observation as obs_mod
from impaired_loco import policy_bundle
from impaired_loco.diagnosis import DiagnosisConfig
from impaired_loco.train.export import git_commit as export_git_commit


def test_smoke_training_run_exports_a_working_bundle(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "impaired_loco.train.cli", "train", "--smoke", "--no-progress", "--name", "smoke",
         "--log-dir", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "smoke ok" in proc.stdout
    assert (tmp_path / "smoke" / "latest.pt").is_file()
    # The bundle names the code it was trained with, recorded when training started.
    metadata = json.loads((tmp_path / "smoke" / "bundle" / "metadata.json").read_text())
    segments = metadata["training"]["code_commits"]
    assert [s["iteration"] for s in segments] == [0]
    assert metadata["commit"] == segments[0]["commit"] == export_git_commit()
    resumed = subprocess.run(
        [sys.executable, "-m", "impaired_loco.train.cli", "train", "--smoke", "--no-progress", "--name", "smoke",
         "--log-dir", str(tmp_path), "--resume"],
        capture_output=True, text=True, timeout=300,
    )
    assert resumed.returncode == 0 and "nothing to do" in resumed.stdout


def test_a_smoke_run_in_the_same_second_as_another_gets_a_folder_of_its_own(tmp_path, monkeypatch):
    import time

    from impaired_loco.train import cli

    monkeypatch.setattr(time, "strftime", lambda fmt, t: "smoke_20261222_070000")
    assert cli.fresh_smoke_name(tmp_path) == "smoke_20261222_070000"
    (tmp_path / "smoke_20261222_070000").mkdir()
    (tmp_path / "smoke_20261222_070000_1").mkdir()
    assert cli.fresh_smoke_name(tmp_path) == "smoke_20261222_070000_2"


def test_sigterm_saves_a_checkpoint_and_the_bundle(tmp_path):
    import signal
    import time

    proc = subprocess.Popen(
        [sys.executable, "-m", "impaired_loco.train.cli", "train", "--no-progress", "--name", "term", "--num-envs", "8",
         "--iterations", "100000", "--checkpoint-interval", "100000", "--log-dir", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    events = tmp_path / "term"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(events.glob("events.out.tfevents*")):
        time.sleep(0.2)
    time.sleep(3.0)  # a few iterations, none of them a checkpoint
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, out[-2000:]
    assert "interrupted at iteration" in out
    assert (events / "latest.pt").is_file()
    policy_bundle.PolicyBundle.load(events / "bundle")


def train_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """`python -m impaired_loco.train.cli ARGS`, required to succeed."""
    done = subprocess.run([sys.executable, "-m", "impaired_loco.train.cli", *args], capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, done.stderr[-2000:]
    return done


def smoke_checkpoint(log_dir, name: str):
    """The latest.pt of a `train --smoke` run."""
    train_cli("train", "--smoke", "--no-progress", "--name", name, "--log-dir", str(log_dir))
    return log_dir / name / "latest.pt"


def test_calibrated_checkpoint_changes_only_the_diagnosis(tmp_path):
    """calibrate-status refits the status head only: the exported policy acts and estimates z_hat exactly as
    before, the metadata carries the report and the configuration the run trained with."""
    ckpt, calibrated = smoke_checkpoint(tmp_path, "cal"), tmp_path / "calibrated.pt"
    cal = train_cli("calibrate-status", str(ckpt), str(calibrated), "--num-envs", "8", "--steps", "60", "--no-progress")
    assert "held-out status accuracy" in cal.stdout
    for src, out in ((ckpt, tmp_path / "before"), (calibrated, tmp_path / "after")):
        train_cli("export", str(src), str(out), timeout=120)
    before = policy_bundle.PolicyBundle.load(tmp_path / "before")
    after = policy_bundle.PolicyBundle.load(tmp_path / "after")
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(16, obs_mod.OBS_DIM)).astype(np.float32)
    history = rng.normal(size=(16, obs_mod.HISTORY_LENGTH, obs_mod.OBS_DIM)).astype(np.float32)
    a, b = before.act(obs, history), after.act(obs, history)
    np.testing.assert_array_equal(a.action, b.action)
    np.testing.assert_array_equal(a.latent, b.latent)
    assert not np.allclose(a.status_prob, b.status_prob)
    training = after.metadata["training"]
    assert training["status_head_calibration"]["config"]["num_envs"] == 8
    assert training["status_head_calibration"]["commit"] == export_git_commit()
    assert before.metadata["training"]["status_head_calibration"] is None
    assert training["env"]["num_envs"] == 32  # the smoke run's, not the single env export builds


def test_distilled_checkpoint_changes_only_the_student(tmp_path):
    """distill-student trains the student on its own rollouts: policy and teacher stay bit for bit, z_hat moves,
    the report travels into the bundle and a status-head calibration of the old features is dropped; export
    writes the bundle's own diagnosis filter."""
    ckpt, distilled = smoke_checkpoint(tmp_path, "dis"), tmp_path / "distilled.pt"
    dis = train_cli("distill-student", str(ckpt), str(distilled), "--iterations", "3", "--num-envs", "8",
                    "--warmup-iterations", "1", "--final-lr-fraction", "0.1", "--elliptic-cone-share", "0.25",
                    "--adaptive-faults", "0.8", "--no-progress")
    assert "action match" in dis.stdout
    before, after = (torch.load(p, map_location="cpu", weights_only=False)["model"] for p in (ckpt, distilled))
    for name, value in before.items():
        if name.startswith("student."):
            continue
        assert torch.equal(value, after[name]), name
    assert any(not torch.equal(before[n], after[n]) for n in before if n.startswith("student.latent_head"))
    train_cli("export", str(distilled), str(tmp_path / "bundle"), "--diagnosis-filter", "0.1", "0.04", "0.5", timeout=120)
    metadata = policy_bundle.PolicyBundle.load(tmp_path / "bundle").metadata
    assert DiagnosisConfig.from_metadata(metadata) == DiagnosisConfig(tau_s=0.1, hold_s=0.04, confidence=0.5)
    training = metadata["training"]
    (report,) = training["student_distillation"]
    assert report["config"]["iterations"] == 3 and report["env_steps"] == (1 + 3) * 24 * 8
    assert report["config"]["warmup_iterations"] == 1 and report["config"]["final_lr_fraction"] == 0.1
    assert report["config"]["elliptic_cone_share"] == 0.25 and report["config"]["adaptive_faults"] == 0.8
    assert len(report["fault_error_last"]) == 25 and "RL_calf zero_torque" in report["fault_error_last"]
    assert set(report["last"]) >= {"student/kd_loss", "student/action_match", "falls_per_1000_env_steps"}
    assert training["status_head_calibration"] is None


def test_a_bad_distillation_setting_is_refused_with_one_line_before_anything_loads(tmp_path):
    for flag, value, words in (("--final-lr-fraction", "1.5", "final learning-rate fraction"),
                               ("--learning-rate", "0", "learning rate must be > 0"),
                               ("--iterations", "0", "iterations must be >= 1"),
                               ("--elliptic-cone-share", "-0.1", "elliptic cone share must be in [0, 1]"),
                               ("--adaptive-faults", "1.5", "adaptive fault share must be in [0, 1]"),
                               ("--num-envs", "8", "no checkpoint at")):
        done = subprocess.run([sys.executable, "-m", "impaired_loco.train.cli", "distill-student",
                               str(tmp_path / "missing.pt"), str(tmp_path / "out.pt"), flag, value],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 2 and done.stderr.startswith("error: ") and words in done.stderr, done.stderr
        assert "Traceback" not in done.stderr


def test_export_of_a_missing_checkpoint_is_one_line(tmp_path):
    done = subprocess.run([sys.executable, "-m", "impaired_loco.train.cli", "export", str(tmp_path / "missing.pt"),
                           str(tmp_path / "bundle")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr == f"error: no checkpoint at {tmp_path / 'missing.pt'}\n"
