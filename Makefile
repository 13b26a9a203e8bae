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

.PHONY: demo test lint format bench bench-peer clean venv venv-dev policy physics-policies physics-baselines physics-report \
	physics-policies-through physics-report-through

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

# DEMO_ARGS: options of `maup-mj demo`, e.g. `make demo DEMO_ARGS=--overwrite` to replace an
# earlier demo in videos/demo (refused without it).
DEMO_ARGS ?=
demo: $(VENV)/.installed
	$(BIN)/maup-mj demo $(DEMO_ARGS)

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

# The peer simulator (Crazyflow, with JAX) in its own environment, pinned, and the stack
# against it in one run (`maup-mj bench peer`; not part of `bench all`).
PEER_VENV ?= .venv-peer
PEER_REQUIREMENTS := maup_mj/bench/peer-requirements.txt
$(PEER_VENV)/.installed: $(PEER_REQUIREMENTS)
	$(PYTHON) -m venv $(PEER_VENV)
	$(PEER_VENV)/bin/pip install --quiet -r $(PEER_REQUIREMENTS)
	touch $@

bench-peer: $(VENV)/.installed $(PEER_VENV)/.installed
	$(BIN)/maup-mj bench peer --peer-python $(PEER_VENV)/bin/python

clean:
	rm -rf $(VENV) $(PEER_VENV) build *.egg-info .pytest_cache .ruff_cache

# The shipped Tiny MAUP policies (maup_mj/checkpoints/tiny_maup_v{10,15,20}.pt): the
# physics-trained, pruned Tiny MAUP of `physics-policies` below for each speed, exported
# without learner state, with seeded evaluations on both backends. `--policy tiny-maup`
# picks the file for the scenario's speed.
SHIP := runs/ship
SHIP_SPEEDS := 10 15 20
policy: physics-policies
	mkdir -p maup_mj/checkpoints
	for v in $(SHIP_SPEEDS); do \
		rm -rf $(SHIP)/deploy-v$$v && \
		$(BIN)/maup-mj export --checkpoint $(PT)/v$$v/physics-tiny-pruned.pt --format policy \
			--out $(SHIP)/deploy-v$$v && \
		cp $(SHIP)/deploy-v$$v/policy.pt maup_mj/checkpoints/tiny_maup_v$$v.pt && \
		$(BIN)/maup-mj eval --policy tiny-maup --speed $$v --backend mujoco --episodes 4 \
			--seed 0 --json > maup_mj/checkpoints/tiny_maup_v$${v}_eval_mujoco.json && \
		$(BIN)/maup-mj eval --policy tiny-maup --speed $$v --backend kinematic --episodes 16 \
			--seed 0 --json > maup_mj/checkpoints/tiny_maup_v$${v}_eval_kinematic.json && \
		rm -rf $(SHIP)/deploy-kinematic-v$$v && \
		$(BIN)/maup-mj export --checkpoint $(PT)/v$$v/kinematic-tiny-pruned.pt --format policy \
			--out $(SHIP)/deploy-kinematic-v$$v && \
		cp $(SHIP)/deploy-kinematic-v$$v/policy.pt maup_mj/checkpoints/tiny_maup_kinematic_v$$v.pt \
		|| exit 1; \
	done

# Physics-trained Tiny MAUP at V = 10, 15 and 20 m/s,
# each from random initialisation on the MuJoCo backend (default physics: bemt rotor, stop
# waypoints, M = 2, T = 200, 8 parallel worlds on every core), pruned to 80 % with MuJoCo
# fine-tuning; beside it a kinematic-trained, pruned Tiny MAUP with the same budget shape.
# Checkpoints land in runs/physics-training/v{V}/{label}.pt for `maup-mj physics-report`.
# Resumable: re-running skips finished steps (each writes its output last), and an
# interrupted training run continues from its last checkpoint.
PT := runs/physics-training
PHYS_EPISODES ?= 400
PRUNE_EPISODES ?= 96
.PRECIOUS: $(PT)/v%/physics-tiny.pt $(PT)/v%/physics-tiny-s13.pt $(PT)/v%/kinematic-tiny.pt

# $(call physics_run,ALGO,HIDDEN,SEED,ROOT,RUN,FLAGS): train RUN on MuJoCo from random
# initialisation at the target's speed, in ROOT/v{V}/RUN, and copy its best checkpoint to $@.
define physics_run
	$(BIN)/maup-mj train --algo $(1) --hidden $(2) --speed $* --backend mujoco $(6) \
		--episodes $(PHYS_EPISODES) --seed $(3) --eval-every 80 --eval-episodes 8 \
		--out $(4)/v$*/$(5) $(if $(wildcard $(4)/v$*/$(5)/args.json),--resume,) \
		--no-progress --no-tensorboard
	cp $(4)/v$*/$(5)/checkpoints/best.pt $@
endef
# $(call physics_prune,SEED): prune $< to 80 % with MuJoCo fine-tuning in the checkpoint's
# own physics options.
define physics_prune
	$(BIN)/maup-mj prune --checkpoint $< --sparsity 0.8 --schedule gradual --steps 2 \
		--finetune-episodes $(PRUNE_EPISODES) --backend mujoco --eval-episodes 8 --seed $(1) \
		--out $@
endef

$(PT)/v%/physics-tiny.pt: | $(VENV)/.installed
	$(call physics_run,maup,16,11,$(PT),train-physics-tiny)
$(PT)/v%/physics-tiny-pruned.pt: $(PT)/v%/physics-tiny.pt
	$(call physics_prune,12)
$(PT)/v%/kinematic-tiny.pt: | $(VENV)/.installed
	$(BIN)/maup-mj train --algo maup --hidden 16 --speed $* --backend kinematic \
		--episodes 480 --seed 11 --eval-every 160 --out $(PT)/v$*/train-kinematic-tiny \
		--overwrite --no-progress --no-tensorboard
	cp $(PT)/v$*/train-kinematic-tiny/checkpoints/best.pt $@
$(PT)/v%/kinematic-tiny-pruned.pt: $(PT)/v%/kinematic-tiny.pt
	$(BIN)/maup-mj prune --checkpoint $< --sparsity 0.8 --schedule gradual --steps 4 \
		--finetune-episodes 320 --backend kinematic --seed 12 --out $@

# A second training seed at V = 15 m/s (same recipe, seeds 13 / 14).
$(PT)/v%/physics-tiny-s13.pt: | $(VENV)/.installed
	$(call physics_run,maup,16,13,$(PT),train-physics-tiny-s13)
$(PT)/v%/physics-tiny-s13-pruned.pt: $(PT)/v%/physics-tiny-s13.pt
	$(call physics_prune,14)

physics-policies: $(foreach v,10 15 20,$(PT)/v$(v)/physics-tiny-pruned.pt $(PT)/v$(v)/kinematic-tiny-pruned.pt) \
	$(PT)/v15/physics-tiny-s13-pruned.pt

# The comparison rows beside Tiny MAUP: MAUP (128 neurons) and the DDPG baseline trained on
# physics from random initialisation with the same recipe, and MAUP trained on the kinematic
# model.
$(PT)/v%/physics-maup.pt: | $(VENV)/.installed
	$(call physics_run,maup,128,11,$(PT),train-physics-maup)
$(PT)/v%/physics-maup-s13.pt: | $(VENV)/.installed
	$(call physics_run,maup,128,13,$(PT),train-physics-maup-s13)
$(PT)/v%/physics-ddpg.pt: | $(VENV)/.installed
	$(call physics_run,ddpg,128,11,$(PT),train-physics-ddpg)
$(PT)/v%/kinematic-maup.pt: | $(VENV)/.installed
	$(BIN)/maup-mj train --algo maup --hidden 128 --speed $* --backend kinematic \
		--episodes 480 --seed 11 --eval-every 160 --out $(PT)/v$*/train-kinematic-maup \
		--overwrite --no-progress --no-tensorboard
	cp $(PT)/v$*/train-kinematic-maup/checkpoints/best.pt $@

# The committed report's (reports/physics-training/) runs all took the default
# PHYS_EPISODES=400.
physics-baselines: $(foreach v,10 15 20,$(PT)/v$(v)/physics-maup.pt $(PT)/v$(v)/physics-ddpg.pt \
	$(PT)/v$(v)/kinematic-maup.pt) $(PT)/v15/physics-maup-s13.pt

# The same question in `through` waypoint mode at V = 15 m/s, where cruising beats hovering
# on physics: Tiny MAUP trained and pruned on MuJoCo in through mode, against the stop-mode
# and kinematic-trained policies above flown in through mode.
TPT := runs/physics-training-through
.PRECIOUS: $(TPT)/v%/physics-tiny.pt
$(TPT)/v%/physics-tiny.pt: | $(VENV)/.installed
	$(call physics_run,maup,16,11,$(TPT),train-physics-tiny,--waypoint-mode through)
$(TPT)/v%/physics-tiny-pruned.pt: $(TPT)/v%/physics-tiny.pt
	$(call physics_prune,12)
$(TPT)/v%/stop-trained-tiny-pruned.pt: $(PT)/v%/physics-tiny-pruned.pt
	mkdir -p $(@D) && cp $< $@
$(TPT)/v%/kinematic-tiny-pruned.pt: $(PT)/v%/kinematic-tiny-pruned.pt
	mkdir -p $(@D) && cp $< $@

physics-policies-through: $(foreach f,physics-tiny-pruned stop-trained-tiny-pruned \
	kinematic-tiny-pruned,$(TPT)/v15/$(f).pt)

physics-report: physics-policies physics-baselines
	$(BIN)/maup-mj physics-report --overwrite --runs $(PT) --speeds 10 15 20 --episodes 16 \
		--out reports/physics-training

physics-report-through: physics-policies-through
	$(BIN)/maup-mj physics-report --overwrite --runs $(TPT) --speeds 15 --episodes 16 --waypoint-mode through \
		--out reports/physics-training-through

