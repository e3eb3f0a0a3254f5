#!/usr/bin/env bash
# Open an interactive bash with the workspace environment (scripts/env.sh) loaded.
ROOT=$(cd "$(dirname "$0")/.." && pwd)
exec bash --rcfile <(cat ~/.bashrc 2>/dev/null; echo "source '$ROOT/scripts/env.sh' && echo \"jamming workspace: ROS_DOMAIN_ID=\$ROS_DOMAIN_ID, discovery LOCALHOST\"; PS1=\"(jamming) \$PS1\"") -i
