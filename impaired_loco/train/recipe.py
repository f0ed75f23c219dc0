"""Recipes: a bundle's whole line from scratch in one file (recipes/<bundle>.yaml), run end to end by one command.

    python -m impaired_loco.train.recipe run recipes/go1_fault_aware.yaml [--out DIR] [--smoke] [--resume]
    python -m impaired_loco.train.recipe check recipes/*.yaml      # load, validate, print each stage's settings
    make train RECIPE=go1_fault_aware [ARGS="--resume"]

Stages run in the file's order; each names its `kind`:

* `train`: PPO from scratch (`runner.Runner`): variant, curriculum, the training randomization (`env`: EnvConfig
  fields; those not named take the code's defaults), `ppo` (PPOConfig fields); `candidates`: the checkpoint
  iterations handed to the next stages.
* `distill`: `distill-student` (distill.py) of every candidate of the stage `from`.
* `calibrate_status`: `calibrate-status` (status_head.py) of every candidate of the stage `from`.
* `select`: every candidate of the stage `from` on the recipe's selection seeds (Table I on each evaluation seed,
  the robustness grid, the fall screen; `full` model, the bundle as deployed), ranked by `rank`, lexicographic
  (`-key`: higher is better).
* `export`: the selected checkpoint as the bundle, `<out>/bundle`, its metadata carrying the recipe, both seed
  sets and every stage's provenance.
* `evaluate`: the bundle on the recipe's report seeds (the suites of evaluate.py and the fall screen) into
  `<out>/bundle/eval.json`, `fall_screen.json` and `<out>/EVAL.md`. Shipping is copying `<out>/bundle` to
  `policies/<name>` once its figures meet the targets.

`<out>/recipe_state.json` records each stage when it is done: its commit, full configuration, wall time, env
steps and outputs. `--resume` skips the stages done and continues the one that was interrupted (PPO from its
`latest.pt`; distillation, calibration and selection per candidate; evaluation per suite); a changed recipe or
code configuration is refused rather than resumed. A real run refuses a dirty tree (at every stage); `--smoke`
allows it and records it, runs every stage tiny (a short evaluation protocol: plumbing, not figures) and puts
the run in a fresh `runs/smoke/<name>_<UTC time>`, never `runs/<name>`.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import json
import re
import signal
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from unittest import mock

import numpy as np
import yaml
from tqdm import tqdm

from impaired_loco.train import distill, export, seed_sets, status_head
from impaired_loco.train import runner as runner_mod
from impaired_loco.train.env import EnvConfig
from impaired_loco.train.ppo import PPOConfig

STATE_FILE = "recipe_state.json"
BUNDLE_DIR = "bundle"
KINDS = ("train", "distill", "calibrate_status", "select", "export", "evaluate")
SELECT_METRICS = ("falls", "normal_rmse", "fault_avg_rmse", "fault_max_rmse", "grid_passed", "estimator_accuracy")
# Keys of each kind (beyond name, kind, from); a key not listed is a typo and refused.
KEYS: dict[str, tuple[str, ...]] = {
    "train": ("variant", "iterations", "seed", "num_envs", "checkpoint_interval", "curriculum_thresholds",
              "curriculum_min_iterations", "candidates", "env", "ppo"),
    "distill": tuple(f.name for f in dataclasses.fields(distill.DistillConfig)),
    "calibrate_status": tuple(f.name for f in dataclasses.fields(status_head.StatusHeadConfig)),
    "select": ("episodes", "fall_screen_episodes", "rank"),
    "export": ("description", "diagnosis_filter"),
    "evaluate": ("episodes", "suites", "fall_screen_episodes"),
}


class RecipeError(ValueError):
    """A recipe that does not load, or a run that cannot go on as asked: one line for the user."""


@dataclass
class Stage:
    name: str
    kind: str
    source: str | None  # the stage whose candidates this one takes (`from`)
    settings: dict


@dataclass
class Recipe:
    name: str
    description: str
    path: Path
    seeds: seed_sets.RecipeSeeds
    stages: list[Stage]
    sha256: str = field(default="")  # of every stage's resolved configuration (code defaults filled in)

    def stage(self, name: str) -> Stage:
        return next(s for s in self.stages if s.name == name)


# ------------------------------------------------------------------------------------------------- loading
def load(path: Path) -> Recipe:
    """Load and validate a recipe; RecipeError (or seed_sets.SeedError) with one line when it is wrong."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise RecipeError(f"{path}: {str(err).splitlines()[0]}") from None
    if not isinstance(raw, dict) or set(raw) - {"name", "description", "seeds", "stages"} or "stages" not in raw:
        raise RecipeError(f"{path}: expected the keys name, description, seeds, stages")
    seeds = seed_sets.RecipeSeeds.from_dict(raw.get("seeds"), f"{path.name}: seeds")
    stages = []
    for i, s in enumerate(raw["stages"] or []):
        where = f"{path.name}: stage {i + 1}"
        if not isinstance(s, dict) or "name" not in s or s.get("kind") not in KINDS:
            raise RecipeError(f"{where}: needs a name and a kind (one of {', '.join(KINDS)})")
        where = f"{path.name}: stage {s['name']}"
        if any(s["name"] == t.name for t in stages):
            raise RecipeError(f"{where}: the name is used twice")
        settings = {k: v for k, v in s.items() if k not in ("name", "kind", "from")}
        unknown = sorted(set(settings) - set(KEYS[s["kind"]]))
        if unknown:
            raise RecipeError(f"{where}: unknown key(s) {', '.join(unknown)} for kind {s['kind']}; valid: "
                              f"{', '.join(KEYS[s['kind']])}")
        source = s.get("from")
        if s["kind"] in ("distill", "calibrate_status", "select", "export"):
            if source not in [t.name for t in stages if t.kind in ("train", "distill", "calibrate_status", "select")]:
                raise RecipeError(f"{where}: 'from' must name an earlier stage with candidates, got {source!r}")
        elif source is not None:
            raise RecipeError(f"{where}: a {s['kind']} stage takes no 'from'")
        stages.append(Stage(s["name"], s["kind"], source, settings))
    recipe = Recipe(str(raw.get("name") or ""), str(raw.get("description") or ""), path, seeds, stages)
    _validate(recipe)
    recipe.sha256 = hashlib.sha256(json.dumps(_resolved(recipe, smoke=False), sort_keys=True).encode()).hexdigest()
    return recipe


def _validate(recipe: Recipe) -> None:
    where = recipe.path.name
    if not recipe.name or recipe.name != recipe.path.stem:
        raise RecipeError(f"{where}: name must be the file's ({recipe.path.stem}), got {recipe.name!r}")
    kinds = [s.kind for s in recipe.stages]
    if kinds.count("train") != 1 or kinds[0] != "train":
        raise RecipeError(f"{where}: the first stage, and only it, trains (kind train)")
    for kind in ("select", "export"):
        if kinds.count(kind) != 1:
            raise RecipeError(f"{where}: needs exactly one {kind} stage")
    if kinds.index("export") < kinds.index("select") or recipe.stage(_of(recipe, "export")).kind != "select":
        raise RecipeError(f"{where}: the export stage takes the select stage's choice ('from' the select stage)")
    if "evaluate" in kinds and kinds.index("evaluate") < kinds.index("export"):
        raise RecipeError(f"{where}: evaluate runs on the exported bundle: put it after the export stage")
    for stage in recipe.stages:
        try:
            _CONFIG[stage.kind](stage, False)
        except (TypeError, ValueError) as err:
            raise RecipeError(f"{where}: stage {stage.name}: {err}") from None


def _of(recipe: Recipe, kind: str) -> str:
    return next(s.source for s in recipe.stages if s.kind == kind)


# -------------------------------------------------------------------------------------- stage configurations
def _fields(cls: type, values: dict, where: str) -> dict:
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {', '.join(unknown)} of {cls.__name__}")
    return {k: tuple(tuple(x) if isinstance(x, list) else x for x in v) if isinstance(v, list) else v
            for k, v in values.items()}


def train_config(stage: Stage, smoke: bool) -> runner_mod.TrainConfig:
    s = stage.settings
    if s.get("variant") not in runner_mod.VARIANTS:
        raise ValueError(f"variant must be one of {', '.join(runner_mod.VARIANTS)}, got {s.get('variant')!r}")
    for key in ("iterations", "seed", "checkpoint_interval", "num_envs"):
        if not isinstance(s.get(key), int) or s[key] < (0 if key == "seed" else 1):
            raise ValueError(f"{key} must be a positive integer, got {s.get(key)!r}")
    env_fields = _fields(EnvConfig, s.get("env") or {}, "env")
    for owned in ("num_envs", "seed", "masking"):
        if owned in env_fields:
            raise ValueError(f"env.{owned} is the stage's ({'num_envs, seed' if owned != 'masking' else 'variant'})")
    cfg = runner_mod.TrainConfig(name=stage.name, variant=s["variant"], iterations=s["iterations"], seed=s["seed"],
                                 checkpoint_interval=s["checkpoint_interval"],
                                 env=EnvConfig(**env_fields, num_envs=s["num_envs"]),
                                 ppo=PPOConfig(**_fields(PPOConfig, s.get("ppo") or {}, "ppo")))
    if "curriculum_thresholds" in s:
        cfg.curriculum_thresholds = tuple(float(x) for x in s["curriculum_thresholds"])
    if "curriculum_min_iterations" in s:
        cfg.curriculum_min_iterations = int(s["curriculum_min_iterations"])
    candidates = s.get("candidates")
    if (not isinstance(candidates, list) or not candidates
            or any(not isinstance(c, int) or c < 1 or c > cfg.iterations
                   or (c % cfg.checkpoint_interval and c != cfg.iterations) for c in candidates)):
        raise ValueError(f"candidates must list checkpoint iterations (multiples of checkpoint_interval "
                         f"{cfg.checkpoint_interval}, at most {cfg.iterations}), got {candidates!r}")
    if smoke:
        cfg.env.num_envs, cfg.ppo.num_steps_per_env, cfg.iterations, cfg.checkpoint_interval = 16, 8, 3, 1
    return cfg


def candidate_iterations(stage: Stage, smoke: bool) -> list[int]:
    """The train stage's candidates: the recipe's, or a smoke run's last two of its three iterations."""
    return [2, 3] if smoke else sorted(set(stage.settings["candidates"]))


def distill_config(stage: Stage, smoke: bool) -> distill.DistillConfig:
    cfg = distill.DistillConfig(**_fields(distill.DistillConfig, stage.settings, "distill"))
    return dataclasses.replace(cfg, iterations=2, num_envs=16, warmup_iterations=1) if smoke else cfg


def calibrate_config(stage: Stage, smoke: bool) -> status_head.StatusHeadConfig:
    cfg = status_head.StatusHeadConfig(**_fields(status_head.StatusHeadConfig, stage.settings, "calibrate_status"))
    return dataclasses.replace(cfg, num_envs=8, steps=60, epochs=2) if smoke else cfg


def select_config(stage: Stage, smoke: bool) -> dict:
    s = {"episodes": 4, "fall_screen_episodes": 16, **stage.settings}
    rank = s.get("rank")
    if not isinstance(rank, list) or not rank or any(str(k).lstrip("-") not in SELECT_METRICS for k in rank):
        raise ValueError(f"rank must list metrics of {', '.join(SELECT_METRICS)} (-name: higher is better), "
                         f"got {rank!r}")
    for key in ("episodes", "fall_screen_episodes"):
        if not isinstance(s[key], int) or s[key] < 1:
            raise ValueError(f"{key} must be a positive integer, got {s[key]!r}")
    return {**s, "episodes": 1, "fall_screen_episodes": 1} if smoke else s


def export_config(stage: Stage, smoke: bool) -> dict:
    flt = stage.settings.get("diagnosis_filter")
    if flt is not None and (not isinstance(flt, dict) or set(flt) != {"tau_s", "hold_s", "confidence"}):
        raise ValueError(f"diagnosis_filter needs tau_s, hold_s and confidence, got {flt!r}")
    return {"description": stage.settings.get("description"), "diagnosis_filter": flt}


def evaluate_config(stage: Stage, smoke: bool) -> dict:
    from impaired_loco.train import evaluate as ev

    s = {"episodes": 10, "suites": list(ev.SUITES) + ["fall_screen"], "fall_screen_episodes": 16, **stage.settings}
    bad = [x for x in s["suites"] if x not in ev.SUITES + ("fall_screen",)]
    if bad or "table" not in s["suites"]:
        raise ValueError(f"suites must include table and be of {', '.join(ev.SUITES + ('fall_screen',))}, "
                         f"got {s['suites']}")
    return {**s, "episodes": 1, "fall_screen_episodes": 1} if smoke else s


_CONFIG: dict[str, Callable[[Stage, bool], object]] = {
    "train": train_config, "distill": distill_config, "calibrate_status": calibrate_config,
    "select": select_config, "export": export_config, "evaluate": evaluate_config,
}


def _as_dict(cfg: object) -> dict:
    if isinstance(cfg, runner_mod.TrainConfig):
        return runner_mod.config_dict(cfg)
    return json.loads(json.dumps(dataclasses.asdict(cfg) if dataclasses.is_dataclass(cfg) else cfg))


def _resolved(recipe: Recipe, smoke: bool) -> dict:
    """Every stage's full configuration (code defaults filled in): what the state file pins for a resume."""
    out = {"seeds": {"selection": recipe.seeds.selection.to_dict(), "report": recipe.seeds.report.to_dict()}}
    for stage in recipe.stages:
        cfg = _as_dict(_CONFIG[stage.kind](stage, smoke))
        if stage.kind == "train":
            cfg["candidates"] = candidate_iterations(stage, smoke)
        out[stage.name] = {"kind": stage.kind, "from": stage.source, "config": cfg}
    return out


# ------------------------------------------------------------------------------------------------ the run
@contextlib.contextmanager
def smoke_protocol() -> Iterator[None]:
    """The evaluation's protocol shortened for a smoke run: 1.5 s episodes, the fault at 0.5 s, three of the 25
    conditions, one grid cell per condition, one command beyond straight. Its figures mean nothing; it runs every
    line of the stages."""
    from impaired_loco.train import evaluate as ev

    every = ev.conditions()
    subset = [c for c in every if c[0] in ("normal", *SMOKE_SCREEN_CONDITIONS)]
    patches = {"EPISODE_S": 1.5, "ONSET_S": 0.5, "RECOVERY_END_S": 1.0, "RECOVERY_EPISODES": 1,
               "GRID_AXES": {"friction": [0.5]}, "GRID_CONDITIONS": ["normal", "FL_calf zero_torque"],
               "COMMANDS": {"lateral 0.3": (0.0, 0.3, 0.0)}, "conditions": lambda: subset}
    with contextlib.ExitStack() as stack:
        for name, value in patches.items():
            stack.enter_context(mock.patch.object(ev, name, value))
        yield


SMOKE_SCREEN_CONDITIONS = ["FL_calf zero_torque", "RR_hip locked"]


class Run:
    """One run of a recipe in its folder, with its state file."""

    def __init__(self, recipe: Recipe, out: Path, smoke: bool, progress: bool) -> None:
        self.recipe, self.out, self.smoke, self.progress = recipe, Path(out), smoke, progress
        self.state_path = self.out / STATE_FILE
        self.config = _resolved(recipe, smoke)
        self.state: dict = {}

    # -------------------------------------------------------------- state
    def start(self, resume: bool) -> None:
        if resume:
            if not self.state_path.is_file():
                raise RecipeError(f"--resume: no {STATE_FILE} in {self.out}")
            self.state = json.loads(self.state_path.read_text())
            if self.state.get("smoke") != self.smoke or self.state.get("recipe") != self.recipe.name:
                raise RecipeError(f"--resume: {self.out} holds a {'smoke ' if self.state.get('smoke') else ''}run of "
                                  f"{self.state.get('recipe')}, not a {'smoke ' if self.smoke else ''}run of "
                                  f"{self.recipe.name}")
            changed = [k for k in self.config if self.state["config"].get(k) != self.config[k]]
            if changed:
                raise RecipeError(f"--resume: the configuration of {', '.join(changed)} differs from the run's in "
                                  f"{self.out} (the recipe or the code's defaults changed); start a new run")
            return
        if self.out.exists() and any(self.out.iterdir()):
            done = ""
            if self.state_path.is_file():
                state = json.loads(self.state_path.read_text())
                done = f" (a run of {state.get('recipe')}, stages done: {', '.join(state.get('done', [])) or 'none'})"
            raise RecipeError(f"{self.out} is not empty{done}: --resume continues it, or choose another --out")
        self.out.mkdir(parents=True, exist_ok=True)
        self.state = {"recipe": self.recipe.name, "file": str(self.recipe.path),
                      "file_sha256": hashlib.sha256(self.recipe.path.read_bytes()).hexdigest(),
                      "config_sha256": self.recipe.sha256, "smoke": self.smoke, "config": self.config, "done": [],
                      "stages": {}}
        self._save()

    def _save(self) -> None:
        tmp = self.state_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.state, indent=1) + "\n")
        tmp.replace(self.state_path)  # a kill mid-write leaves the previous state, never half of one

    def record(self, stage: Stage) -> dict:
        return self.state["stages"].setdefault(stage.name, {"kind": stage.kind, "sessions": [], "partial": {}})

    # -------------------------------------------------------------- stages
    def run(self) -> None:
        stages = self.recipe.stages
        bar = tqdm(total=len(stages), desc=f"recipe {self.recipe.name}", unit="stage", disable=not self.progress,
                   initial=len(self.state["done"]))
        try:
            for i, stage in enumerate(stages):
                if stage.name in self.state["done"]:
                    continue
                commit = export.git_commit()
                if commit.endswith("+dirty") and not self.smoke:
                    raise RecipeError(f"stage {stage.name}: the tree has uncommitted changes ({commit}); a real run "
                                      "records clean commits only (commit first; --smoke allows a dirty tree)")
                bar.set_postfix(stage=stage.name)
                tqdm.write(f"[{i + 1}/{len(stages)}] {stage.name} ({stage.kind})")
                rec = self.record(stage)
                session = {"commit": commit, "dirty": commit.endswith("+dirty"),
                           "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
                rec["sessions"].append(session)
                self._save()
                t0, steps0 = time.perf_counter(), _env_steps()
                try:
                    outputs = STAGES[stage.kind](self, stage, rec)
                finally:
                    session["wall_time_s"] = round(time.perf_counter() - t0, 1)
                    session["env_steps"] = _env_steps() - steps0
                    self._save()
                rec.update(status="done", outputs=outputs, config=self.config[stage.name]["config"],
                           commit=commit, wall_time_s=round(sum(s["wall_time_s"] for s in rec["sessions"]), 1),
                           env_steps=rec.get("env_steps", sum(s["env_steps"] for s in rec["sessions"])))
                self.state["done"].append(stage.name)
                self._save()
                self._write_provenance()
                bar.update(1)
        finally:
            bar.close()

    def candidates(self, stage_name: str) -> list[dict]:
        return self.state["stages"][stage_name]["outputs"]["candidates"]

    def _write_provenance(self) -> None:
        """The recipe section of the bundle's metadata, once the bundle exists (again after every later stage)."""
        meta_path = self.out / BUNDLE_DIR / "metadata.json"
        if not meta_path.is_file():
            return
        meta = json.loads(meta_path.read_text())
        meta["recipe"] = provenance(self.recipe, self.state)
        meta_path.write_text(json.dumps(meta, indent=2) + "\n")


_ENV_STEPS = [0]


def _env_steps() -> int:
    """Env steps stepped in this process by training stages and by the evaluation's episodes."""
    from impaired_loco.train import episodes as ep

    return _ENV_STEPS[0] + ep.env_steps_run()


def provenance(recipe: Recipe, state: dict) -> dict:
    """What the bundle's metadata says about the recipe run that made it."""
    return {"name": recipe.name, "file": str(recipe.path), "file_sha256": state.get("file_sha256"),
            "config_sha256": recipe.sha256, "smoke": state["smoke"],
            "stages": [{"name": s.name, "kind": s.kind, "from": s.source,
                        **{k: rec[k] for k in ("commit", "wall_time_s", "env_steps", "config", "outputs", "sessions")
                           if k in rec}}
                       for s in recipe.stages if (rec := state["stages"].get(s.name)) and rec.get("status") == "done"]}


def _train(run: Run, stage: Stage, rec: dict) -> dict:
    cfg = train_config(stage, run.smoke)
    cfg.log_dir = str(run.out)
    trainer = runner_mod.Runner(cfg)
    latest = trainer.run_dir / "latest.pt"
    if latest.is_file():  # an interrupted stage: go on from its last checkpoint
        trainer.load(latest)
        tqdm.write(f"{stage.name}: resumed {latest} at iteration {trainer.iteration}")
    steps0 = trainer.total_steps
    if cfg.iterations > trainer.iteration:
        try:
            trainer.train(cfg.iterations - trainer.iteration, progress=run.progress)
        finally:
            _ENV_STEPS[0] += trainer.total_steps - steps0
    rec["env_steps"] = trainer.total_steps  # all sessions of the stage, from the checkpoint's own counter
    stats = {"training_wall_time_s": round(trainer.wall_time, 1), "curriculum_level": trainer.curriculum.level}
    cands = [{"label": f"{stage.name}@{it}", "checkpoint": str(trainer.run_dir / f"model_{it}.pt"), "iteration": it}
             for it in candidate_iterations(stage, run.smoke)]
    missing = [c["checkpoint"] for c in cands if not Path(c["checkpoint"]).is_file()]
    if missing:
        raise RecipeError(f"stage {stage.name}: candidate checkpoint(s) missing: {', '.join(missing)}")
    return {"run_dir": str(trainer.run_dir), **stats, "candidates": cands}


def _per_candidate(run: Run, stage: Stage, rec: dict, work: Callable[[dict, Path], dict]) -> dict:
    """`work(candidate, out_checkpoint)` for every candidate of the stage before, each recorded once done."""
    out = []
    for cand in run.candidates(stage.source):
        label = f"{stage.name}({cand['label']})"
        path = run.out / stage.name / f"{re.sub(r'[^A-Za-z0-9_.-]+', '_', cand['label'])}.pt"
        if label not in rec["partial"]:
            report = work(cand, path)
            rec["partial"][label] = {"checkpoint": str(path), "report": report}
            run._save()
        out.append({**cand, "label": label, "checkpoint": str(path), "from_checkpoint": cand["checkpoint"]})
    return {"candidates": out, "reports": {k: v["report"] for k, v in rec["partial"].items()}}


def _distill(run: Run, stage: Stage, rec: dict) -> dict:
    from impaired_loco.train import cli

    cfg = distill_config(stage, run.smoke)

    def work(cand: dict, path: Path) -> dict:
        report = cli.distill_checkpoint(Path(cand["checkpoint"]), path, cfg, progress=run.progress)
        _ENV_STEPS[0] += report["env_steps"]
        return {k: report[k] for k in ("commit", "env_steps", "wall_time_s", "first", "last")}

    return _per_candidate(run, stage, rec, work)


def _calibrate(run: Run, stage: Stage, rec: dict) -> dict:
    from impaired_loco.train import cli

    cfg = calibrate_config(stage, run.smoke)

    def work(cand: dict, path: Path) -> dict:
        report = cli.calibrate_checkpoint(Path(cand["checkpoint"]), path, cfg, progress=run.progress)
        _ENV_STEPS[0] += cfg.num_envs * cfg.steps
        return {k: report[k] for k in ("commit", "held_out_mean_accuracy_before", "held_out_mean_accuracy_after")}

    return _per_candidate(run, stage, rec, work)


def _export_checkpoint(checkpoint: Path, out: Path, name: str, settings: dict) -> Path:
    from impaired_loco.train import cli

    trainer, _ = cli.runner_from_checkpoint(checkpoint, name)
    return trainer.export(out, description=settings.get("description"),
                          diagnosis_filter=settings.get("diagnosis_filter"))


def _with_protocol(run: Run) -> contextlib.AbstractContextManager:
    return smoke_protocol() if run.smoke else contextlib.nullcontext()


def _select(run: Run, stage: Stage, rec: dict) -> dict:
    from impaired_loco import policy_bundle
    from impaired_loco.train import evaluate as ev
    from impaired_loco.train import fall_screen

    cfg = select_config(stage, run.smoke)
    seeds = run.recipe.seeds.selection
    export_settings = export_config(run.recipe.stage(next(s.name for s in run.recipe.stages if s.kind == "export")),
                                    run.smoke)
    rows = []
    for cand in run.candidates(stage.source):
        label = cand["label"]
        if label not in rec["partial"]:
            bundle_dir = _export_checkpoint(Path(cand["checkpoint"]), run.out / stage.name / f"bundle_{len(rows)}",
                                            run.recipe.name, export_settings)
            bundle = policy_bundle.PolicyBundle.load(bundle_dir, backend="onnxruntime")
            with _with_protocol(run):
                tables = [ev.evaluate_bundle(bundle, cfg["episodes"], s, run.progress) for s in seeds.evaluation]
                grid = ev.evaluate_grid(bundle, seeds.grid, run.progress)
                screen = fall_screen.screen(bundle, seeds.fall_screen, cfg["fall_screen_episodes"],
                                            progress=run.progress, episode_s=ev.EPISODE_S,
                                            conditions=SMOKE_SCREEN_CONDITIONS if run.smoke else None)
            rec["partial"][label] = selection_metrics(tables, grid, screen)
            run._save()
        rows.append({"label": label, "checkpoint": cand["checkpoint"], "metrics": rec["partial"][label]})
    chosen = choose(rows, cfg["rank"])
    tqdm.write(f"{stage.name}: chose {chosen['label']} of {len(rows)} by {', '.join(cfg['rank'])}: {chosen['metrics']}")
    return {"candidates": [chosen], "ranked": rows, "chosen": chosen["label"],
            "seeds": seeds.to_dict(), "rank": cfg["rank"]}


def selection_metrics(tables: list[dict], grid: dict, screen: dict) -> dict:
    """One candidate's figures over the selection seeds: falls in the tables and the screen, RMSE means over the
    seeds (the worst condition's worst), the grid's cells passed, the estimator's mean accuracy."""
    acc = [t["estimator_accuracy"] for t in tables if t["estimator_accuracy"] is not None]
    return {"falls": int(sum(t["falls"] for t in tables) + screen["falls"]),
            "normal_rmse": round(float(np.mean([t["normal_rmse"] for t in tables])), 4),
            "fault_avg_rmse": round(float(np.mean([t["fault_avg_rmse"] for t in tables])), 4),
            "fault_max_rmse": round(float(np.max([t["fault_max_rmse"] for t in tables])), 4),
            "grid_passed": int(grid["passed"]), "estimator_accuracy": round(float(np.mean(acc)), 4) if acc else None}


def choose(rows: list[dict], rank: list[str]) -> dict:
    """The row first by `rank` (lexicographic; '-key': higher is better; a missing figure ranks last)."""
    def key(row: dict) -> tuple:
        out = []
        for k in rank:
            v = row["metrics"].get(k.lstrip("-"))
            out.append(np.inf if v is None else (-v if k.startswith("-") else v))
        return tuple(out)

    return min(rows, key=key)


def _export(run: Run, stage: Stage, rec: dict) -> dict:
    (chosen,) = run.candidates(stage.source)
    bundle_dir = _export_checkpoint(Path(chosen["checkpoint"]), run.out / BUNDLE_DIR, run.recipe.name,
                                    export_config(stage, run.smoke))
    meta_path = bundle_dir / "metadata.json"
    meta = json.loads(meta_path.read_text())
    meta[seed_sets.SELECTION_KEY] = {**run.recipe.seeds.selection.to_dict(),
                                     "note": f"recipe {run.recipe.name}, stage {stage.source}"}
    meta[seed_sets.REPORT_KEY] = run.recipe.seeds.report.to_dict()
    meta_path.write_text(json.dumps(meta, indent=2) + "\n")
    return {"bundle": str(bundle_dir), "checkpoint": chosen["checkpoint"], "candidate": chosen["label"]}


def _evaluate(run: Run, stage: Stage, rec: dict) -> dict:
    from impaired_loco import policy_bundle
    from impaired_loco.train import evaluate as ev
    from impaired_loco.train import fall_screen

    cfg = evaluate_config(stage, run.smoke)
    bundle_dir = run.out / BUNDLE_DIR
    bundle = policy_bundle.PolicyBundle.load(bundle_dir, backend="onnxruntime")
    report = run.recipe.seeds.report
    seed_sets.check_unseen(bundle.metadata, report.seeds(), "report")
    results = {"bundle": bundle.name}
    with _with_protocol(run):
        for suite in cfg["suites"]:
            if suite not in rec["partial"]:
                if suite == "fall_screen":
                    rec["partial"][suite] = fall_screen.screen(
                        bundle, report.fall_screen, cfg["fall_screen_episodes"], progress=run.progress,
                        episode_s=ev.EPISODE_S, conditions=SMOKE_SCREEN_CONDITIONS if run.smoke else None)
                else:
                    rec["partial"][suite] = ev.evaluate_all(bundle, (suite,), cfg["episodes"], report.evaluation[0],
                                                            progress=run.progress, grid_seeds=report.grid)[suite]
                run._save()
            if suite != "fall_screen":
                results[suite] = rec["partial"][suite]
        # A smoke run's three conditions do not fill the per-leg figures.
        plots = [] if run.smoke else ev.plot_traces([results["table"][ev.HEADLINE_VARIANT]], run.out)
        ev.write_markdown([results], run.out / "EVAL.md", plots)
    (bundle_dir / "eval.json").write_text(json.dumps(results, indent=1) + "\n")
    written = [str(bundle_dir / "eval.json")]
    if "fall_screen" in cfg["suites"]:
        (bundle_dir / fall_screen.SCREEN_FILE).write_text(json.dumps(rec["partial"]["fall_screen"], indent=1) + "\n")
        written.append(str(bundle_dir / fall_screen.SCREEN_FILE))
    t = results["table"][ev.HEADLINE_VARIANT]
    summary = {k: t[k] for k in ("normal_rmse", "fault_avg_rmse", "fault_max_rmse", "falls", "episodes",
                                 "estimator_accuracy")}
    if "grid" in results:
        summary["grid_passed"] = results["grid"]["passed"]
    if "fall_screen" in rec["partial"]:
        summary["fall_screen_falls"] = rec["partial"]["fall_screen"]["falls"]
    return {"written": written + [str(run.out / "EVAL.md")], "seeds": report.to_dict(), "summary": summary}


STAGES: dict[str, Callable[[Run, Stage, dict], dict]] = {
    "train": _train, "distill": _distill, "calibrate_status": _calibrate, "select": _select, "export": _export,
    "evaluate": _evaluate,
}


# ------------------------------------------------------------------------------------------------- command
def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def default_out(recipe: Recipe, smoke: bool, log_dir: Path = Path("runs")) -> Path:
    """runs/<name> for a real run; a fresh runs/smoke/<name>_<UTC time> for a smoke run."""
    if not smoke:
        return log_dir / recipe.name
    stamp = time.strftime("%Y%m%d_%H%M%S", time.gmtime())
    out, k = log_dir / "smoke" / f"{recipe.name}_{stamp}", 1
    while out.exists():
        out, k = log_dir / "smoke" / f"{recipe.name}_{stamp}_{k}", k + 1
    return out


def cmd_run(args: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(2)
    try:
        recipe = load(args.recipe)
        if args.resume and args.out is None and args.smoke:
            raise RecipeError("--resume of a smoke run needs its --out (each smoke run has a folder of its own)")
        out = args.out or default_out(recipe, args.smoke)
        run = Run(recipe, out, args.smoke, progress=not args.no_progress)
        run.start(args.resume)
        print(f"{'smoke run' if args.smoke else 'run'} of {recipe.name} in {out}"
              + (f" (resumed; done: {', '.join(run.state['done']) or 'none'})" if args.resume else ""))
        signal.signal(signal.SIGTERM, _interrupt)  # a job scheduler's stop saves like Ctrl-C
        run.run()
    except (RecipeError, seed_sets.SeedError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"interrupted; continue with: python -m impaired_loco.train.recipe run {args.recipe} --out {out} "
              f"{'--smoke ' if args.smoke else ''}--resume", file=sys.stderr)
        return 130
    summary = run.state["stages"].get(next((s.name for s in recipe.stages if s.kind == "evaluate"), ""), {})
    print(f"done: bundle {out / BUNDLE_DIR}; " + ", ".join(
        f"{s}: {run.state['stages'][s]['wall_time_s']:.0f} s, {run.state['stages'][s]['env_steps']} env steps"
        for s in run.state["done"]) + (f"; report {summary['outputs']['summary']}" if summary else ""))
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    for path in args.recipes:
        try:
            recipe = load(path)
        except (RecipeError, seed_sets.SeedError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        print(f"{path}: {len(recipe.stages)} stages ({', '.join(s.name for s in recipe.stages)}), sha256 "
              f"{recipe.sha256[:12]}")
        if args.verbose:
            print(json.dumps(_resolved(recipe, smoke=False), indent=1))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="impaired_loco.train.recipe", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a recipe end to end (or --resume it)")
    run.add_argument("recipe", type=Path, help="e.g. recipes/go1_fault_aware.yaml")
    run.add_argument("--out", type=Path, help="run folder (default runs/<name>; --smoke: a fresh runs/smoke/...)")
    run.add_argument("--smoke", action="store_true", help="every stage tiny: checks the whole line in a minute or two")
    run.add_argument("--resume", action="store_true", help=f"continue the run in --out from its {STATE_FILE}")
    run.add_argument("--no-progress", action="store_true", help="no progress bars (for log files)")
    run.set_defaults(func=cmd_run)
    check = sub.add_parser("check", help="load and validate recipes")
    check.add_argument("recipes", type=Path, nargs="+")
    check.add_argument("--verbose", action="store_true", help="print every stage's full configuration")
    check.set_defaults(func=cmd_check)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
