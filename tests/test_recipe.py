"""Recipes (impaired_loco/train/recipe.py, recipes/*.yaml): each shipped bundle's line in one file, validated at
load, run end to end by one command, resumable after a kill, recorded in the bundle."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from impaired_loco import policy_bundle
from impaired_loco.train import recipe, seed_sets

RECIPES = policy_bundle.REPO_ROOT / "recipes"
SHIPPED = ("go1_fault_aware", "go1_baseline", "go1_normal_only")


def write_recipe(tmp_path: Path, edit=None, name: str = "go1_fault_aware") -> Path:
    raw = yaml.safe_load((RECIPES / f"{name}.yaml").read_text())
    if edit:
        edit(raw)
    path = tmp_path / f"{raw['name']}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_bundle_has_a_recipe_that_loads_and_reports_on_the_bundles_report_seeds(name):
    r = recipe.load(RECIPES / f"{name}.yaml")
    kinds = [s.kind for s in r.stages]
    assert kinds[0] == "train" and kinds[-2:] == ["export", "evaluate"] and "select" in kinds
    meta = json.loads((policy_bundle.POLICIES_DIR / name / policy_bundle.METADATA_FILE).read_text())
    assert r.seeds.report == seed_sets.report_seeds(meta)
    assert r.seeds.report.seeds().isdisjoint(seed_sets.selection_seeds(meta).seeds())


def test_the_comparison_recipes_share_the_randomization_and_the_budget():
    stages = {n: recipe.load(RECIPES / f"{n}.yaml").stages[0] for n in SHIPPED}
    configs = {n: recipe.train_config(s, smoke=False) for n, s in stages.items()}
    ref = configs["go1_fault_aware"]
    for name, cfg in configs.items():
        assert cfg.env == ref.env and cfg.ppo == ref.ppo and cfg.iterations == ref.iterations, name
    assert [c.variant for c in configs.values()] == ["fault_aware", "baseline", "fault_aware"]
    assert min(configs["go1_normal_only"].curriculum_thresholds) > 1e6  # never leaves normal walking


def drop_key(key):
    def edit(raw):
        raw["stages"][0][key] = 1
    return edit


@pytest.mark.parametrize("edit, message", [
    (drop_key("iterationz"), "unknown key(s) iterationz for kind train"),
    (lambda r: r["stages"][0]["env"].update(friction_rnage=[0.2, 1.0]), "unknown field(s) friction_rnage"),
    (lambda r: r["stages"][0].update(candidates=[2525]), "candidates must list checkpoint iterations"),
    (lambda r: r["stages"][0].update(candidates=[3050]), "candidates must list checkpoint iterations"),
    (lambda r: r["stages"][1].update(iterations=0), "iterations must be >= 1"),
    (lambda r: r["stages"].append({**r["stages"][0], "name": "ppo2"}), "the first stage, and only it, trains"),
    (lambda r: r["stages"][3].update({"from": "distill"}), "the export stage takes the select stage's choice"),
    (lambda r: r["stages"][2].update({"from": "evaluate"}), "'from' must name an earlier stage"),
    (lambda r: r["stages"][2].update(rank=["falls", "speed"]), "rank must list metrics"),
    (lambda r: r["stages"][0]["env"].update(num_envs=8), "env.num_envs is the stage's"),
    (lambda r: r.update(name="other"), "name must be the file's"),
    (lambda r: r["seeds"]["report"].update(grid=[2001, 3003]), "seed 3003 is in selection.grid and in report.grid"),
])
def test_a_wrong_recipe_is_refused_at_load_with_one_line(tmp_path, edit, message, capsys):
    path = write_recipe(tmp_path, edit)
    if "name must be" in message:  # the file keeps its name, the recipe says another
        path = path.rename(tmp_path / "go1_fault_aware.yaml")
    with pytest.raises((recipe.RecipeError, seed_sets.SeedError), match=re.escape(message)):
        recipe.load(path)
    assert recipe.main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")


def test_selection_ranks_lexicographically_higher_is_better_with_a_minus():
    rows = [{"label": "a", "metrics": {"falls": 0, "fault_max_rmse": 0.3, "grid_passed": 60}},
            {"label": "b", "metrics": {"falls": 0, "fault_max_rmse": 0.2, "grid_passed": 50}},
            {"label": "c", "metrics": {"falls": 1, "fault_max_rmse": 0.1, "grid_passed": 75}},
            {"label": "d", "metrics": {"falls": 0, "fault_max_rmse": 0.2, "grid_passed": 55}}]
    assert recipe.choose(rows, ["falls", "fault_max_rmse", "-grid_passed"])["label"] == "d"
    assert recipe.choose(rows, ["-grid_passed"])["label"] == "c"
    assert recipe.choose(rows, ["falls", "-grid_passed"])["label"] == "a"


def test_a_real_run_refuses_a_dirty_tree_and_a_smoke_run_records_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(recipe.export, "git_commit", lambda: "0123abc+dirty")
    out = tmp_path / "run"
    assert recipe.main(["run", str(RECIPES / "go1_fault_aware.yaml"), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "uncommitted changes (0123abc+dirty)" in err and len(err.strip().splitlines()) == 1
    assert not (out / "ppo").exists()  # refused before anything ran


def test_a_resume_with_a_changed_recipe_or_of_another_run_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    path = write_recipe(tmp_path)
    recipe.Run(recipe.load(path), out, smoke=False, progress=False).start(resume=False)
    state = json.loads((out / recipe.STATE_FILE).read_text())
    assert state["done"] == [] and state["config"]["ppo"]["config"]["iterations"] == 3000
    # Started again without --resume: refused, not overwritten.
    assert recipe.main(["run", str(path), "--out", str(out)]) == 2
    assert "is not empty (a run of go1_fault_aware" in capsys.readouterr().err
    changed = write_recipe(tmp_path, lambda r: r["stages"][1].update(iterations=300))
    assert recipe.main(["run", str(changed), "--out", str(out), "--resume"]) == 2
    assert "the configuration of distill differs" in capsys.readouterr().err
    assert recipe.main(["run", str(path), "--out", str(out), "--resume", "--smoke"]) == 2
    assert "not a smoke run of go1_fault_aware" in capsys.readouterr().err


def test_a_smoke_run_gets_a_fresh_folder_never_the_real_runs(tmp_path):
    r = recipe.load(RECIPES / "go1_fault_aware.yaml")
    assert recipe.default_out(r, smoke=False, log_dir=tmp_path) == tmp_path / "go1_fault_aware"
    first = recipe.default_out(r, smoke=True, log_dir=tmp_path)
    assert first.parent == tmp_path / "smoke" and first.name.startswith("go1_fault_aware_")
    first.mkdir(parents=True)
    assert recipe.default_out(r, smoke=True, log_dir=tmp_path) != first


def recipe_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "impaired_loco.train.recipe", "run", str(RECIPES / "go1_fault_aware.yaml"), *args]


@pytest.mark.slow
@pytest.mark.timeout(1500)  # about 1 min of CPU twice; the shared 2-core machine has stretched it to 10 min
def test_the_smoke_recipe_runs_every_stage_survives_a_kill_and_records_the_line_in_the_bundle(tmp_path):
    real_run = policy_bundle.REPO_ROOT / "runs" / "go1_fault_aware"
    before = sorted(real_run.rglob("*")) if real_run.exists() else None
    out = tmp_path / "smoke"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    # Killed (SIGTERM, as a scheduler stops a job) once the PPO stage is done, in the distillation or later.
    proc = subprocess.Popen(recipe_cmd("--smoke", "--out", str(out)), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)
    state_file = out / recipe.STATE_FILE
    deadline = time.monotonic() + 400
    while time.monotonic() < deadline and proc.poll() is None:
        if state_file.is_file() and "ppo" in json.loads(state_file.read_text() or "{}").get("done", []):
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    first_output, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, first_output[-3000:]
    assert "--resume" in first_output
    interrupted = json.loads(state_file.read_text())
    assert "ppo" in interrupted["done"] and "evaluate" not in interrupted["done"]

    resumed = subprocess.run(recipe_cmd("--smoke", "--out", str(out), "--resume"), capture_output=True, text=True,
                             timeout=1200, env=env)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    output = first_output + resumed.stdout + resumed.stderr
    for stage in ("ppo", "distill", "select", "export", "evaluate"):
        assert f"] {stage} (" in output  # each stage named in the progress output
    assert "fall=nan" not in output and "Traceback" not in output
    state = json.loads(state_file.read_text())
    assert state["done"] == ["ppo", "distill", "select", "export", "evaluate"] and state["smoke"] is True
    assert len(state["stages"]["ppo"]["sessions"]) == 1  # a stage done is never run again

    bundle = policy_bundle.PolicyBundle.load(out / recipe.BUNDLE_DIR, backend="onnxruntime")
    meta = bundle.metadata
    prov = meta["recipe"]
    assert prov["name"] == "go1_fault_aware" and prov["smoke"] is True
    assert [s["name"] for s in prov["stages"]] == state["done"]
    for s in prov["stages"]:
        assert s["commit"] and s["wall_time_s"] > 0 and s["config"] and s["sessions"][0]["dirty"] in (True, False)
    steps = {s["name"]: s["env_steps"] for s in prov["stages"]}
    assert steps["ppo"] == 16 * 8 * 3 and steps["distill"] == 2 * (1 + 2) * 24 * 16 and steps["evaluate"] > 0
    r = recipe.load(RECIPES / "go1_fault_aware.yaml")
    assert seed_sets.selection_seeds(meta).seeds() == r.seeds.selection.seeds()
    assert seed_sets.report_seeds(meta) == r.seeds.report
    select = next(s for s in prov["stages"] if s["name"] == "select")
    assert select["outputs"]["seeds"] == r.seeds.selection.to_dict() and len(select["outputs"]["ranked"]) == 2
    evaluation = json.loads((out / recipe.BUNDLE_DIR / "eval.json").read_text())
    assert evaluation["table"]["full"]["seed"] == 2000 and evaluation["grid"]["seeds"] == [2001, 2002, 2003]
    assert {r["condition"] for r in evaluation["table"]["full"]["rows"]} == {"normal", *recipe.SMOKE_SCREEN_CONDITIONS}
    screen = json.loads((out / recipe.BUNDLE_DIR / "fall_screen.json").read_text())
    assert screen["seeds"] == [2004, 2005, 2006, 2007] and (out / "EVAL.md").is_file()
    # The evaluation refuses the selection's seeds on the recipe's bundle.
    refused = subprocess.run([sys.executable, "-m", "impaired_loco.train.evaluate", "table", str(out / "bundle"),
                              "--seed", "3000"], capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and "took part in the bundle's selection" in refused.stderr
    after = sorted(real_run.rglob("*")) if real_run.exists() else None
    assert after == before  # the real run's folder untouched


@pytest.mark.slow
def test_cli_train_smoke_gets_its_own_folder_and_never_reuses_one(tmp_path):
    cmd = [sys.executable, "-m", "impaired_loco.train.cli", "train", "--smoke", "--log-dir", str(tmp_path)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (run_dir,) = tmp_path.iterdir()
    assert run_dir.name.startswith("smoke_") and (run_dir / "latest.pt").is_file()
    assert "fall=nan" not in proc.stderr
    again = subprocess.run(cmd + ["--name", run_dir.name], capture_output=True, text=True, timeout=300)
    assert again.returncode == 2 and "a smoke run starts in a fresh folder" in again.stderr
