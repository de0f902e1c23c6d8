#!/usr/bin/env bash
# The README's first command: install what is needed, then run the SIL graph (separate rclpy nodes
# over DDS, lock-step on simulated time) at 280 km/h passive and active, record both runs to MCAP
# under runs/, and print the comparison with `panto report`. The four loop nodes run composed in one
# process (--deploy composed: the same nodes, topics, parameters and numbers as one process per node,
# 1.7x faster in lock-step on 2 cores, one process to stop); the recorder is its own process.
# A rerun replaces the main job's own outputs (--overwrite).
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$repo/scripts/setup.sh"
source "$repo/scripts/env.sh"
cd "$repo"
speed=${SPEED:-280}
spans=${SPANS:-12}
mkdir -p runs
echo "== passive pantograph, ${speed} km/h, ${spans} spans (SIL graph) ==" >&2
bash scripts/run_sil.sh --deploy composed --speed "$speed" --spans "$spans" --control off --out "runs/main_passive_${speed}.mcap" --overwrite
echo "== H-infinity controlled pantograph, ${speed} km/h (SIL graph) ==" >&2
bash scripts/run_sil.sh --deploy composed --speed "$speed" --spans "$spans" --control on --out "runs/main_active_${speed}.mcap" --overwrite
echo "== comparison (panto report, read back from the MCAP logs) ==" >&2
"$repo/.venv/bin/panto" report "runs/main_passive_${speed}.mcap" "runs/main_active_${speed}.mcap" --out-dir runs/main_report --overwrite
