#!/usr/bin/env bash
# What CI runs: lint, type-check, then every test. Run inside the workspace environment
# (make test sources scripts/env.sh first). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# The soak's default length in the test run (tests/test_system_soak.py); the full 100-cycle
# soak is `JAMMING_SOAK_CYCLES=100 make test` or the command in that test's docstring.
export JAMMING_SOAK_CYCLES="${JAMMING_SOAK_CYCLES:-20}"
scripts/lint.sh
python -m pytest "$@"
