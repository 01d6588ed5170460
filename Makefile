# Everything a fresh machine needs: `make reproduce` (main job) and `make test` (every test).
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export PYO3_PYTHON := $(abspath $(PY))
export MPLBACKEND := Agg

.PHONY: help install build runner fuzz lint test test-rust test-nostd test-python reproduce bench clean

help: ## List the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk 'BEGIN{FS=":.*## "}{printf "  %-12s %s\n", $$1, $$2}'

$(PY):
	python3 -m venv $(VENV)

$(STAMP): requirements.lock | $(PY)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.lock
	touch $@

install: $(STAMP) ## Create .venv with the pinned Python packages

build: $(STAMP) ## Build the native module mrd._core (release) into .venv
	rm -f python/mrd/_core*.so
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --release --quiet

lint: build ## rustfmt, clippy, ruff, mypy and the stub check
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets --locked -- -D warnings
	$(VENV)/bin/ruff check python tests docs/experiments
	$(VENV)/bin/ruff format --check python tests docs/experiments
	$(VENV)/bin/mypy
	$(PY) -m mypy.stubtest mrd._core

test-rust: ## Rust unit and doc tests (std)
	cargo test --locked

test-nostd: ## Build and test mrd-core as no_std, build the policy-runner library as no_std
	cargo build --locked -p mrd-core --no-default-features
	cargo test --locked -p mrd-core --no-default-features
	cargo build --locked -p policy-runner --no-default-features

test-python: build runner ## Python tests (cross-language, CLI, physics checks)
	$(VENV)/bin/pytest -q tests

test: lint test-rust test-nostd test-python ## Every test

runner: ## Build the policy-runner binary (release)
	cargo build --locked --release -p policy-runner

reproduce: build runner ## Main job at the quick budget (about 1 h 50 min on 2 cores): writes report/
	$(VENV)/bin/mrd reproduce --budget quick --out report

bench: build runner ## Benchmarks (JSON); see docs/benchmarks.md
	$(VENV)/bin/mrd bench sim --json
	$(VENV)/bin/mrd bench train --json
	$(VENV)/bin/mrd bench runner --json

fuzz: ## Long fuzz run of the runner's weights and log parsers (10^6 inputs; not part of make test)
	cargo run --locked --release -p policy-runner --example fuzz -- --iterations 1000000

clean: ## Remove build outputs (keeps .venv)
	cargo clean
	rm -f python/mrd/_core*.so
	rm -rf report runs
