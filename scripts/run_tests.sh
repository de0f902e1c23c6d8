#!/usr/bin/env bash
# Install what is needed (scripts/setup.sh) and run the whole test suite. Exit status is pytest's.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$repo/scripts/setup.sh"
source "$repo/scripts/env.sh"
# A domain of its own for this test run, so concurrent runs never cross-talk (0-101 are valid).
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( ($$ % 90) + 5 ))}
cd "$repo"
exec "$repo/.venv/bin/python" -m pytest "$@"
