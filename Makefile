# uavtrack developer tasks. `make help` lists them.
PYTHON ?= python3

# uavtrack.model's torch modules are type-checked where torch is installed (pip install
# '.[train]'); without it, mypy checks the rest of the package (the config module included).
MYPY_EXCLUDE := $(shell $(PYTHON) -c "import torch" 2>/dev/null || echo "--exclude 'python/uavtrack/model/(?!configuration|__init__)[a-z_]+[.]py$$'")

.PHONY: help install test test-fast test-rust test-python bench lint fmt run servo-curve grounding tracking tracking-ablations clean \
	paper-model \
	verify-lerobot \
	reference-model reference-eval ablations ablation-eval

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*## "} {printf "  %-16s %s\n", $$1, $$2}'

install: ## build the Rust core and install the package with test tools
	$(PYTHON) -m pip install '.[test]'

test: test-rust test-python ## all tests: cargo test, pytest (fast and slow)
	$(PYTHON) -m pytest -m slow

test-fast: test-python ## the fast pytest run only

test-rust: ## cargo test for the whole workspace
	cargo test --workspace

test-python: ## pytest without the slow closed-loop acceptance runs
	$(PYTHON) -m pytest

bench: ## criterion, renderer vs PyBullet, harness, collection, Ray, model latency; BENCHMARKS.md
	$(PYTHON) benchmarks/core_bench.py
	$(PYTHON) benchmarks/render_bench.py
	$(PYTHON) benchmarks/harness_bench.py
	$(PYTHON) benchmarks/collect_bench.py
	$(PYTHON) benchmarks/reader_bench.py
	@if $(PYTHON) -c "import ray" 2>/dev/null; then $(PYTHON) benchmarks/ray_bench.py; \
	else echo "ray_bench.py skipped: pip install '.[ray]'"; fi
	$(PYTHON) -c "import torch" 2>/dev/null && $(PYTHON) benchmarks/model_bench.py || echo "model_bench.py skipped: needs pip install '.[train]'"

lint: ## rustfmt, clippy (warnings are errors), ruff, mypy, stubtest (needs the built extension)
	cargo fmt --all --check
	cargo clippy --workspace --all-targets -- -D warnings
	$(PYTHON) -m ruff check python tests benchmarks docs scripts
	$(PYTHON) -m ruff format --check python tests benchmarks docs scripts
	$(PYTHON) -m mypy python/uavtrack $(MYPY_EXCLUDE)
	$(PYTHON) -m mypy.stubtest uavtrack._core

fmt: ## format Rust and Python sources
	cargo fmt --all
	$(PYTHON) -m ruff format python tests benchmarks docs scripts

servo-curve: ## the servo's SR against pose noise beside hover and the bundled model (docs/results/servo/, ~3 min)
	$(PYTHON) scripts/perception_curve.py --no-progress

run: ## the main job: expert and hover baselines on all towns
	uavtrack run-expert --episodes-per-cell 20

BUNDLED := python/uavtrack/policies/uavtrack-vla.onnx
# The bundled model (docs/TRACKING.md): the grounding head, then the tracking model with its
# seven on-line rounds; the chosen version (v7, by ATF on the validation episodes) exported
# under the package's name. Every step resumes where it stopped.
TRACK_CHOSEN := 7
reference-model: grounding tracking ## needs [train]: the bundled tracking model's whole recipe, exported into the package (~5 h)
	rounds=$(TRACK_ROUNDS); for n in $$(seq 5 $(TRACK_CHOSEN)); do \
	  rounds=$$rounds,runs/tracking-v$$((n - 1))/round-$$((2999 + n)).npz; done; \
	$(TRACK) --rounds $$rounds --init runs/tracking-v$$(($(TRACK_CHOSEN) - 1)) --epochs 4 \
	  --out runs/tracking-v$(TRACK_CHOSEN) --name uavtrack-vla
	cp runs/tracking-v$(TRACK_CHOSEN)/model.onnx $(BUNDLED)

# The paper's architecture (docs/MODEL.md), bundled until the tracking model: its recipe on the
# seen towns on CARLA's road networks (the default roads); every step resumes.
# The reference recipe on the procedural towns (configs/vla-procedural.toml): the model bundled
# before CARLA's roads became the default, and the full model of the ablations.
PROCEDURAL := docs/training/uavtrack-vla-procedural/uavtrack-vla-procedural.onnx

paper-model: ## needs [train]: collect 150,000 frames, train configs/vla.toml, export to runs/ (~2 h)
	uavtrack collect --out data/train --frames 150000 --resume
	uavtrack train configs/vla.toml --out runs/uavtrack-vla --resume
	uavtrack export runs/uavtrack-vla --out runs/uavtrack-vla/uavtrack-vla.onnx

reference-eval: ## the bundled model, the procedural-trained one and hover on the three suites; tables in docs/results/
	for s in seen unseen zero-shot; do \
	  uavtrack evaluate vla --suite $$s --batch 8 --resume --no-progress && \
	  uavtrack evaluate $(PROCEDURAL) --suite $$s --batch 8 --resume --no-progress \
	    --run uavtrack-vla-procedural-$$s && \
	  uavtrack evaluate hover --suite $$s --resume --no-progress && \
	  uavtrack report --paper results/uavtrack-vla-$$s results/uavtrack-vla-procedural-$$s \
	    results/hover-$$s --out docs/results/$$s || exit $$?; done

# The dense grounding head (docs/GROUNDING.md): short seen-town episodes that record the
# target's box, the head trained on the backbone's cached features (v2), two on-line rounds
# flown by the head itself (seeds 2000 and 2001; v3, v4), then v4 measured along its own
# flights on validation episodes (seed 1000). Every step resumes.
GROUND_MIX := expert=0.1,perturbed=0.3,wander=0.6
GROUND_SERVO_MIX := perturbed=0.2,wander=0.2,servo=0.6
GROUND_COLLECT := uavtrack collect --horizon 100 --resume --no-progress
GROUND_TRAIN := data/ground-a,data/ground-far,data/ground-servo,data/ground-servo-far
GROUND_VAL := data/ground-val-seen,data/ground-val-seen-far,data/ground-val-seen-servo,data/ground-val-unseen

grounding: ## needs [train]: the grounding head's data, training, two on-line rounds and flights (docs/GROUNDING.md, ~1.5 h)
	$(GROUND_COLLECT) --out data/ground-a --episodes 360 --mix $(GROUND_MIX) --seed 11
	$(GROUND_COLLECT) --out data/ground-far --episodes 240 --mix $(GROUND_MIX) --seed 12 --start legacy
	$(GROUND_COLLECT) --out data/ground-servo --episodes 300 --mix $(GROUND_SERVO_MIX) --seed 16
	$(GROUND_COLLECT) --out data/ground-servo-far --episodes 200 --mix $(GROUND_SERVO_MIX) --seed 17 --start legacy
	$(GROUND_COLLECT) --out data/ground-val-seen --episodes 48 --mix $(GROUND_MIX) --seed 13
	$(GROUND_COLLECT) --out data/ground-val-seen-far --episodes 24 --mix $(GROUND_MIX) --seed 15 --start legacy
	$(GROUND_COLLECT) --out data/ground-val-seen-servo --episodes 48 --mix servo=1 --seed 18
	$(GROUND_COLLECT) --out data/ground-val-unseen --episodes 48 --mix $(GROUND_MIX) --seed 14 --towns unseen --allow-unseen
	$(PYTHON) scripts/grounding.py --train $(GROUND_TRAIN) --val $(GROUND_VAL) --out runs/grounding-v2 --no-progress
	test -f runs/grounding-v2/round-1.npz || $(PYTHON) scripts/fly_grounding.py runs/grounding-v2 --seed 2000 \
	  --episodes-per-cell 16 --beta 0.3 --record runs/grounding-v2/round-1.npz --out runs/grounding-v2/round-1 --no-progress
	$(PYTHON) scripts/grounding.py --train $(GROUND_TRAIN),runs/grounding-v2/round-1.npz --val $(GROUND_VAL) \
	  --out runs/grounding-v3 --no-progress
	test -f runs/grounding-v3/round-2.npz || $(PYTHON) scripts/fly_grounding.py runs/grounding-v3 --seed 2001 \
	  --episodes-per-cell 16 --beta 0.3 --record runs/grounding-v3/round-2.npz --out runs/grounding-v3/round-2 --no-progress
	$(PYTHON) scripts/grounding.py --train $(GROUND_TRAIN),runs/grounding-v2/round-1.npz,runs/grounding-v3/round-2.npz \
	  --val $(GROUND_VAL) --out runs/grounding-v4 --no-progress
	$(PYTHON) scripts/fly_grounding.py runs/grounding-v4 --seed 1000 --no-progress
	$(PYTHON) scripts/fly_grounding.py runs/grounding-v4 --suite unseen --seed 1000 --no-progress
	for s in seen unseen; do $(PYTHON) scripts/evaluate_grounding.py runs/grounding-v4 --suite $$s --no-progress || exit $$?; done

# The tracking model (docs/TRACKING.md), after `make grounding`: the action expert trained on
# the chosen head's outputs over the grounding collections (v1), then on-line rounds flown by
# the model itself and labelled by the expert's plan, each version trained 4 epochs from the
# last on the collections and every round so far: seeds 3000, 3001 (30% of the steps by the
# expert; v2, v3), v3's own flight (seed 3002, no expert steps; v4), then 3004 .. 3007 (v5 ..
# v8). Each version is measured on the validation episodes of the seen towns (seed 1000).
# Every step resumes.
TRACK := $(PYTHON) scripts/tracking.py --head runs/grounding-v4 --train $(GROUND_TRAIN)
TRACK_VAL := uavtrack evaluate --seed 1000 --episodes-per-cell 8 --batch 8 --out runs/val --resume --no-progress
TRACK_FLY := $(PYTHON) scripts/fly_tracking.py
TRACK_ROUNDS := runs/tracking-v1/round-3000.npz,runs/tracking-v2/round-3001.npz,runs/tracking-v3/flight-3002.npz
TRACK_LAST := 8

tracking: ## needs [train] and `make grounding`: the tracking model, seven on-line rounds, validation (docs/TRACKING.md, ~3.5 h)
	$(TRACK) --out runs/tracking-v1 --epochs 10
	$(TRACK_VAL) runs/tracking-v1/model.onnx --run tracking-v1-seen
	test -f runs/tracking-v1/round-3000.npz || $(TRACK_FLY) runs/tracking-v1 --seed 3000 --steps 2500 --beta 0.3
	$(TRACK) --rounds runs/tracking-v1/round-3000.npz --init runs/tracking-v1 --epochs 4 --out runs/tracking-v2
	$(TRACK_VAL) runs/tracking-v2/model.onnx --run tracking-v2-seen
	test -f runs/tracking-v2/round-3001.npz || $(TRACK_FLY) runs/tracking-v2 --seed 3001 --steps 2500 --beta 0.3
	$(TRACK) --rounds runs/tracking-v1/round-3000.npz,runs/tracking-v2/round-3001.npz --init runs/tracking-v2 \
	  --epochs 4 --out runs/tracking-v3
	$(TRACK_VAL) runs/tracking-v3/model.onnx --run tracking-v3-seen
	test -f runs/tracking-v3/flight-3002.npz || $(TRACK_FLY) runs/tracking-v3 --seed 3002 --steps 1000 --beta 0 \
	  --out runs/tracking-v3/flight-3002.npz
	$(TRACK) --rounds $(TRACK_ROUNDS) --init runs/tracking-v3 --epochs 4 --out runs/tracking-v4
	$(TRACK_VAL) runs/tracking-v4/model.onnx --run tracking-v4-seen
	rounds=$(TRACK_ROUNDS); for n in $$(seq 5 $(TRACK_LAST)); do \
	  last=runs/tracking-v$$((n - 1)); round=$$last/round-$$((2999 + n)).npz; rounds=$$rounds,$$round; \
	  (test -f $$round || $(TRACK_FLY) $$last --seed $$((2999 + n)) --steps 2500 --beta 0.3) \
	  && $(TRACK) --rounds $$rounds --init $$last --epochs 4 --out runs/tracking-v$$n \
	  && $(TRACK_VAL) runs/tracking-v$$n/model.onnx --run tracking-v$$n-seen || exit $$?; done

# The tracking model's ablations (docs/ABLATIONS.md), after `make tracking`: without the
# grounding (the expert reads neither the head's map nor its estimate) and without language
# (a head trained and flown on one fixed text), each through the recipe to v2 (10 epochs
# offline, its own on-line round on seed 3000, 4 epochs), beside the full model's v2 on the
# validation episodes and the seen suite. Every step resumes.
GROUND_ROUNDS := runs/grounding-v2/round-1.npz,runs/grounding-v3/round-2.npz
TRACK_SEEN := uavtrack evaluate --suite seen --batch 8 --out results/tracking-ablations --resume --no-progress

tracking-ablations: ## needs [train] and `make tracking`: the tracking model without grounding, without language (docs/ABLATIONS.md, ~2 h)
	$(PYTHON) scripts/grounding.py --no-language --train $(GROUND_TRAIN),$(GROUND_ROUNDS) --val $(GROUND_VAL) \
	  --out runs/grounding-no-language --no-progress
	for v in no-grounding:runs/grounding-v4:read_grounding=false no-language:runs/grounding-no-language:read_language=false; do \
	  name=$${v%%:*}; rest=$${v#*:}; head=$${rest%%:*}; set=$${rest#*:}; run=runs/tracking-$$name; \
	  $(PYTHON) scripts/tracking.py --head $$head --train $(GROUND_TRAIN) --model $$set --out $$run-v1 --epochs 10 \
	  && (test -f $$run-v1/round-3000.npz || $(PYTHON) scripts/fly_tracking.py $$run-v1 --seed 3000 --steps 2500 --beta 0.3) \
	  && $(PYTHON) scripts/tracking.py --head $$head --train $(GROUND_TRAIN) --model $$set --rounds $$run-v1/round-3000.npz \
	    --init $$run-v1 --epochs 4 --out $$run-v2 \
	  && $(TRACK_VAL) $$run-v1/model.onnx --run tracking-$$name-v1-seen \
	  && $(TRACK_VAL) $$run-v2/model.onnx --run tracking-$$name-v2-seen \
	  && $(TRACK_SEEN) $$run-v2/model.onnx --run tracking-$$name-v2 || exit $$?; done
	$(TRACK_SEEN) runs/tracking-v2/model.onnx --run tracking-v2

# The paper's ablations (docs/ABLATIONS.md): each variant with the reference recipe on the
# procedural towns (configs/vla-procedural.toml), 2-4 h each, evaluated there beside that model.
ABLATIONS := no-aux-head no-language no-temporal-compression
ABLATION_RUNS := $(foreach v,$(ABLATIONS),results/procedural/uavtrack-vla-$(v)-SUITE)
# Each variant's export lives beside its training record, so a fresh clone evaluates them without training.
ABLATION_ONNX = docs/training/uavtrack-vla-$$v/uavtrack-vla-$$v.onnx
ON_PROCEDURAL := --roads procedural --out results/procedural --resume --no-progress

ablations: ## needs [train]: collect the procedural towns' 150,000 frames, train and export the three variants into docs/training/ (hours; every step resumes)
	uavtrack collect --out data/train-procedural --frames 150000 --roads procedural --resume
	for v in $(ABLATIONS); do \
	  uavtrack train configs/ablation-$$v.toml --out runs/uavtrack-vla-$$v --resume && \
	  uavtrack export runs/uavtrack-vla-$$v --out $(ABLATION_ONNX) || exit $$?; done

ablation-eval: ## the variants beside the procedural-trained model, hover and the expert on the procedural towns' suites; tables in docs/results/{procedural,ablations}/
	for s in seen unseen zero-shot; do \
	  uavtrack evaluate $(PROCEDURAL) --suite $$s --batch 8 --run uavtrack-vla-$$s $(ON_PROCEDURAL) \
	  && uavtrack evaluate hover --suite $$s $(ON_PROCEDURAL) \
	  && uavtrack evaluate expert --suite $$s $(ON_PROCEDURAL) || exit $$?; \
	  for v in $(ABLATIONS); do \
	    uavtrack evaluate $(ABLATION_ONNX) --suite $$s --batch 8 $(ON_PROCEDURAL) \
	    || exit $$?; done; \
	  uavtrack report --paper results/procedural/uavtrack-vla-$$s results/procedural/hover-$$s \
	    results/procedural/expert-$$s --out docs/results/procedural/$$s || exit $$?; \
	  uavtrack report --paper results/procedural/uavtrack-vla-$$s \
	    $(subst SUITE,$$s,$(ABLATION_RUNS)) results/procedural/hover-$$s \
	    --out docs/results/ablations/$$s || exit $$?; done

clean: ## remove build outputs
	cargo clean
	rm -rf dist build results

# lerobot 0.3.3 (and torch, several GB) only ever in this throwaway venv, reused between runs.
VERIFY_VENV ?= build/verify-lerobot-venv
VERIFY_WHEEL := build/verify-lerobot-wheel

verify-lerobot: ## slow: lerobot 0.3.3 (own venv) loads a small collection, checked against our reader
	test -x $(VERIFY_VENV)/bin/python || $(PYTHON) -m venv $(VERIFY_VENV)
	$(VERIFY_VENV)/bin/python -m pip install -q lerobot==0.3.3
	rm -rf $(VERIFY_WHEEL)
	$(PYTHON) -m pip wheel -q --no-deps -w $(VERIFY_WHEEL) .
	$(VERIFY_VENV)/bin/python -m pip install -q --force-reinstall --no-deps $(VERIFY_WHEEL)/uavtrack-*.whl
	$(VERIFY_VENV)/bin/python -m pip install -q $(VERIFY_WHEEL)/uavtrack-*.whl
	HF_HUB_OFFLINE=1 $(VERIFY_VENV)/bin/python scripts/verify_lerobot.py --out build/verify-lerobot-ds
