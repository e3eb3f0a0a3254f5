#!/usr/bin/env bash
# What CI runs: lint, type-check, then every test. Run inside the workspace environment
# (make test sources scripts/env.sh first). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
scripts/lint.sh
# The long whole-stack runs (soak, fault matrix; about 15 min) are `make system-test`.
python -m pytest -m "not system" "$@"
