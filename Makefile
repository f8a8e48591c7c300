# uavtrack developer tasks. `make help` lists them.
PYTHON ?= python3

# uavtrack.model's torch modules are type-checked where torch is installed (pip install
# '.[train]'); without it, mypy checks the rest of the package (the config module included).
MYPY_EXCLUDE := $(shell $(PYTHON) -c "import torch" 2>/dev/null || echo "--exclude 'python/uavtrack/model/(?!configuration|__init__)[a-z_]+[.]py$$'")

.PHONY: help install test test-fast test-rust test-python bench lint fmt run clean

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*## "} {printf "  %-12s %s\n", $$1, $$2}'

install: ## build the Rust core and install the package with test tools
	$(PYTHON) -m pip install '.[test]'

test: test-rust test-python ## all tests: cargo test, pytest (fast and slow)
	$(PYTHON) -m pytest -m slow

test-fast: test-python ## the fast pytest run only

test-rust: ## cargo test for the whole workspace
	cargo test --workspace

test-python: ## pytest without the slow closed-loop acceptance runs
	$(PYTHON) -m pytest

bench: ## criterion, renderer vs PyBullet, evaluation harness, model latency; BENCHMARKS.md
	$(PYTHON) benchmarks/core_bench.py
	$(PYTHON) benchmarks/render_bench.py
	$(PYTHON) benchmarks/harness_bench.py
	$(PYTHON) -c "import torch" 2>/dev/null && $(PYTHON) benchmarks/model_bench.py || echo "model_bench.py skipped: needs pip install '.[train]'"

lint: ## rustfmt, clippy (warnings are errors), ruff, mypy, stubtest (needs the built extension)
	cargo fmt --all --check
	cargo clippy --workspace --all-targets -- -D warnings
	$(PYTHON) -m ruff check python tests benchmarks docs
	$(PYTHON) -m ruff format --check python tests benchmarks docs
	$(PYTHON) -m mypy python/uavtrack $(MYPY_EXCLUDE)
	$(PYTHON) -m mypy.stubtest uavtrack._core

fmt: ## format Rust and Python sources
	cargo fmt --all
	$(PYTHON) -m ruff format python tests benchmarks docs

run: ## the main job: expert and hover baselines on all towns
	uavtrack run-expert --episodes-per-cell 20

clean: ## remove build outputs
	cargo clean
	rm -rf dist build results
