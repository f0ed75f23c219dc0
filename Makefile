# Thin wrappers; the work is done by scripts/setup.sh and Python modules. `make help` lists the targets.
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
.DEFAULT_GOAL := help

# Extra arguments for demo/train/eval/bench, e.g. make train ARGS="--smoke".
ARGS ?=
# A recipe of recipes/ for make train, e.g. make train RECIPE=go1_fault_aware (the bundle's whole line, resumable).
RECIPE ?=
# Extra arguments for pytest, e.g. make test PYTEST_ARGS="-m 'not slow' -x".
PYTEST_ARGS ?=
ENV := source scripts/env.sh &&

.PHONY: help setup test demo train eval eval-record bench lock clean distclean

help: ## List the targets
	@awk 'BEGIN {FS = ":.*## "} /^[a-z][a-z-]*:.*## / {printf "  make %-10s %s\n", $$1, $$2}' $(MAKEFILE_LIST)

setup: ## Create .venv, install the pinned packages, build ros2_ws (skips what has not changed)
	@scripts/setup.sh

test: setup ## Run the test suite (tests/ and ros2_ws/src/*/test) in the environment
	@$(ENV) python -m pytest $(PYTEST_ARGS)

demo: setup ## Run the demo: python -m impaired_loco_bringup.demo
	@$(ENV) python -m impaired_loco_bringup.demo $(ARGS)

train: setup ## Train: RECIPE=go1_fault_aware runs recipes/<RECIPE>.yaml end to end (ARGS="--resume", "--smoke"); else cli train $(ARGS)
	@$(ENV) $(if $(RECIPE),python -m impaired_loco.train.recipe run recipes/$(RECIPE).yaml,python -m impaired_loco.train.cli train) $(ARGS)

eval: setup ## Evaluate every bundle on its report seeds into runs/eval/ (ARGS=... instead: any evaluate command line)
	@$(ENV) python -m impaired_loco.train.evaluate $(if $(ARGS),$(ARGS),all --out runs/eval)

eval-record: setup ## Evaluate every bundle on its report seeds and rewrite the shipped record: policies/*/eval.json, EVAL.md
	@$(ENV) python -m impaired_loco.train.evaluate all --write-bundles $(ARGS)

bench: setup ## Benchmarks (not tests): training throughput, runtime timing, hardware-bridge timing -> benchmarks/*.json
	@$(ENV) python benchmarks/train_bench.py
	@$(ENV) python benchmarks/runtime_bench.py
	@$(ENV) python benchmarks/hw_bridge_bench.py

lock: setup ## Rewrite requirements.lock from the current .venv (after changing requirements.txt)
	@{ sed -n '/^#/p' requirements.lock; .venv/bin/python -m pip freeze --all --exclude-editable | grep -vi '^impaired[-_]loco=='; } > requirements.lock.new
	@mv requirements.lock.new requirements.lock
	@echo "requirements.lock: $$(grep -c '==' requirements.lock) pins"

clean: ## Remove the workspace build, caches and the setup stamp (keeps .venv)
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log .setup-stamp .pytest_cache *.egg-info
	find . -path ./.venv -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +

distclean: clean ## clean, and remove .venv too
	rm -rf .venv
