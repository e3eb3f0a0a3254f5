# Entry points of the workspace. `make setup` is idempotent and runs before everything else.
SHELL := /bin/bash
.DEFAULT_GOAL := help
ENV := source scripts/env.sh &&

.PHONY: help setup shell test system-test lint demo bench clean

help:  ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/'

setup:  ## create .venv with the pinned ROS 2 wheels and build the workspace (idempotent)
	@scripts/setup.sh

shell: setup  ## open a shell with the venv and install/setup.bash sourced, localhost discovery
	@scripts/shell.sh

test: setup  ## lint, type-check and run every test (what CI runs)
	@$(ENV) scripts/test.sh

system-test: setup  ## the long whole-stack runs: fault matrix (writes docs/fault_matrix.md) and soak
	@$(ENV) JAMMING_SOAK_CYCLES=$${JAMMING_SOAK_CYCLES:-100} python -m pytest -m system -s

lint: setup  ## ruff and mypy only
	@$(ENV) scripts/lint.sh

demo: setup  ## bring up the simulated rig and run the paper's sequence
	@$(ENV) scripts/demo.sh

bench: setup  ## run the benchmarks in bench/
	@$(ENV) for b in bench/bench_*.py; do echo "== $$b"; python "$$b" || exit 1; done

clean:  ## remove build products (keeps .venv)
	rm -rf build install log
