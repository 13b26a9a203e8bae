# Quick start (see README.md):  make demo   |   make test
# Both create a virtual environment in .venv, install the project into it, then run.

PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

# PyTorch: a CPU-only machine should not download a multi-GB CUDA build. If a local
# torch 2.13.0 wheel is on pip's find-links (as on the project's CI machines) it is used;
# otherwise, without an NVIDIA driver, the CPU wheel index of PyTorch is used; with one,
# the default (CUDA) build from PyPI. Override with e.g. `make test TORCH_SPEC=torch==2.5.1`.
TORCH_LOCAL := $(shell ls /opt/wheels/torch-2.13.0+cpu-* 2>/dev/null | head -n 1)
HAVE_NVIDIA := $(shell command -v nvidia-smi 2>/dev/null)
ifneq ($(TORCH_LOCAL),)
TORCH_SPEC ?= torch==2.13.0
TORCH_INDEX ?=
else ifeq ($(HAVE_NVIDIA),)
TORCH_SPEC ?= torch
TORCH_INDEX ?= --index-url https://download.pytorch.org/whl/cpu
else
TORCH_SPEC ?= torch
TORCH_INDEX ?=
endif

export MPLBACKEND ?= Agg

.PHONY: demo test lint format bench clean venv venv-dev policy

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.torch: | $(BIN)/python
	$(BIN)/pip install --quiet $(TORCH_INDEX) "$(TORCH_SPEC)"
	touch $@

$(VENV)/.installed: pyproject.toml $(VENV)/.torch
	$(BIN)/pip install --quiet -e .
	touch $@

$(VENV)/.installed-dev: pyproject.toml $(VENV)/.torch
	$(BIN)/pip install --quiet -e ".[dev,distributed]"
	touch $@ $(VENV)/.installed

venv: $(VENV)/.installed
venv-dev: $(VENV)/.installed-dev

demo: $(VENV)/.installed
	$(BIN)/maup-mj demo

test: $(VENV)/.installed-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(VENV)/.installed-dev
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: $(VENV)/.installed
	$(BIN)/maup-mj bench all

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache

# The shipped Tiny MAUP policy (maup_mj/checkpoints/), default scenario (M = 2, V = 20 m/s,
# paper power set): kinematic pretraining; gradual L1 pruning to 80 % with kinematic
# fine-tuning; final fine-tuning on the MuJoCo stack at the same sparsity (the magnitude
# masks are kept); a deployable copy without critics; seeded evaluations on both backends.
SHIP := runs/ship
policy: $(VENV)/.installed
	$(BIN)/maup-mj train --algo maup --hidden 16 --speed 20 --episodes 480 --seed 1 \
		--eval-every 160 --out $(SHIP)/pretrain --overwrite --no-progress --no-tensorboard
	$(BIN)/maup-mj prune --checkpoint $(SHIP)/pretrain/checkpoints/best.pt --sparsity 0.8 \
		--schedule gradual --steps 4 --finetune-episodes 320 --backend kinematic \
		--seed 2 --out $(SHIP)/pruned_kinematic.pt
	$(BIN)/maup-mj prune --checkpoint $(SHIP)/pruned_kinematic.pt --sparsity 0.8 \
		--schedule oneshot --finetune-episodes 96 --backend mujoco --eval-episodes 8 \
		--seed 3 --out $(SHIP)/tiny_maup.pt
	$(BIN)/maup-mj export --checkpoint $(SHIP)/tiny_maup.pt --format policy --out $(SHIP)/deploy
	mkdir -p maup_mj/checkpoints
	cp $(SHIP)/deploy/policy.pt maup_mj/checkpoints/tiny_maup.pt
	$(BIN)/maup-mj eval --policy tiny-maup --backend mujoco --episodes 4 --seed 0 --json \
		> maup_mj/checkpoints/tiny_maup_eval_mujoco.json
	$(BIN)/maup-mj eval --policy tiny-maup --backend kinematic --episodes 16 --seed 0 --json \
		> maup_mj/checkpoints/tiny_maup_eval_kinematic.json
