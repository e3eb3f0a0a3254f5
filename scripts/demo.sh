#!/usr/bin/env bash
# The README's main job: bring up the simulated rig and the whole stack, record, run the paper's
# sequence, plot, shut down. Run inside the workspace environment (make demo sources env.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
exec jamming demo "$@"
