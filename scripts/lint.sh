#!/usr/bin/env bash
# ruff (ament-compatible settings in pyproject.toml) on everything, mypy --strict on the pure code.
set -euo pipefail
cd "$(dirname "$0")/.."
ruff check src tests bench scripts
mypy src/jamming_sim/jamming_sim src/jamming_control/jamming_control
