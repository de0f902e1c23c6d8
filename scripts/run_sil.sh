#!/usr/bin/env bash
# The SIL graph as separate processes: plant, sensors, estimator, controller (and the recorder with
# --out), each `--ros-args --params-file config/sil.yaml --params-file <flags as a /** override>`.
# Waits for the plant to finish the requested distance, stops the others (SIGINT, then SIGTERM,
# then SIGKILL), prints the plant's EN 50318 statistics and exits with the plant's status.
# With --out the plant waits for the recorder's subscriptions before step 0 (wait_for_recorder), and
# after the plant exits the recorder drains its queue and stops by itself (idle_timeout_s), so the
# file holds every step 0..N of every loop topic.
#
#   scripts/run_sil.sh [--line NAME] [--speed KMH] [--spans N] [--pantograph NAME] [--control on|off]
#                      [--threshold on|off] [--seed N] [--mode lockstep|paced] [--rtf X] [--distance M]
#                      [--control-period-steps M] [--out runs/NAME.mcap] [--domain-id N] [--json]
#
# Bad flags: one line on stderr, exit 2. A node that dies before the plant finishes stops the run
# with that node's exit status (a refused parameter is 2).
set -uo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
prog=run_sil.sh
die() { echo "$prog: error: $*" >&2; exit 2; }

line=beijing_tianjin speed=280 spans=12 pantograph=dsa380 control=on threshold=off seed=0 mode=lockstep rtf=1
distance=0 period=1 out='' domain='' json=0
recorder_idle_s=1.0 recorder_drain_s=10   # the recorder stops 1 s after the last loop message; give up after 10 s
while [ $# -gt 0 ]; do
  flag=$1
  case $flag in
    --json) json=1; shift; continue ;;
    --help|-h) sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    --line|--speed|--spans|--pantograph|--control|--threshold|--seed|--mode|--rtf|--distance|--out|--domain-id|--control-period-steps) ;;
    *) die "unknown flag '$flag' (see --help)" ;;
  esac
  [ $# -ge 2 ] || die "$flag needs a value"
  value=$2; shift 2
  case $flag in
    --line) line=$value ;; --speed) speed=$value ;; --spans) spans=$value ;; --pantograph) pantograph=$value ;;
    --control) control=$value ;; --threshold) threshold=$value ;; --seed) seed=$value ;; --mode) mode=$value ;;
    --rtf) rtf=$value ;; --distance) distance=$value ;; --out) out=$value ;; --domain-id) domain=$value ;;
    --control-period-steps) period=$value ;;
  esac
done
case $control in on|off) ;; *) die "--control '$control' must be on or off" ;; esac
case $threshold in on|off) ;; *) die "--threshold '$threshold' must be on or off" ;; esac
case $mode in lockstep|paced) ;; *) die "--mode '$mode' must be lockstep or paced" ;; esac
is_number() { [[ $1 =~ ^[0-9]+([.][0-9]*)?([eE][-+]?[0-9]+)?$ ]]; }
is_int() { [[ $1 =~ ^[0-9]+$ ]]; }
is_number "$speed" || die "--speed '$speed' is not a number (km/h)"
is_number "$rtf" || die "--rtf '$rtf' is not a number"
is_number "$distance" || die "--distance '$distance' is not a number (m)"
is_int "$spans" || die "--spans '$spans' is not a whole number"
is_int "$seed" || die "--seed '$seed' is not a whole number"
is_int "$period" || die "--control-period-steps '$period' is not a whole number"
if [ -z "$domain" ]; then domain=$(( ($$ % 90) + 1 )); fi
is_int "$domain" && [ "$domain" -le 101 ] || die "--domain-id '$domain' must be a whole number in [0, 101]"

source "$repo/scripts/env.sh"
export ROS_DOMAIN_ID=$domain ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
bin="$repo/.venv/bin"
tmp=$(mktemp -d "${TMPDIR:-/tmp}/panto_sil.XXXXXX")
float() { "$bin/python" -c "import sys; print(repr(float(sys.argv[1])))" "$1"; }
bool() { [ "$1" = on ] && echo true || echo false; }
cat > "$tmp/flags.yaml" <<YAML
/**:
  ros__parameters:
    line: '$line'
    speed: $(float "$speed")
    spans: $spans
    pantograph: '$pantograph'
    seed: $seed
    control: $(bool "$control")
    threshold: $(bool "$threshold")
    control_period_steps: $period
recorder:
  ros__parameters:
    mode: $mode
plant:
  ros__parameters:
    mode: $mode
    real_time_factor: $(float "$rtf")
    distance_m: $(float "$distance")
YAML
if [ -n "$out" ]; then
  printf '    wait_for_recorder: true\n' >> "$tmp/flags.yaml"
fi
params=(--ros-args --params-file "$repo/config/sil.yaml" --params-file "$tmp/flags.yaml")

pids=() names=()
any_alive() { local pid; for pid in "${pids[@]}"; do kill -0 "$pid" 2>/dev/null && return 0; done; return 1; }
wait_exit() { local _; for _ in $(seq "$1"); do any_alive || return 0; sleep 0.1; done; return 1; }   # tenths of s
stop_all() {  # SIGINT (clean shutdown, recorder finalises), then SIGTERM after 5 s, then SIGKILL after 3 s more
  local pid
  for pid in "${pids[@]}"; do kill -INT "$pid" 2>/dev/null; done
  wait_exit 50 || { for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null; done; wait_exit 30; } \
    || for pid in "${pids[@]}"; do kill -KILL "$pid" 2>/dev/null; done
  wait 2>/dev/null
}
cleanup() { stop_all; rm -rf "$tmp"; }
trap 'cleanup; exit 130' INT TERM
start() {  # start NAME COMMAND...: background, remembered for stop_all
  local name=$1; shift
  "$@" &
  pids+=($!) names+=("$name")
}

if [ -n "$out" ]; then
  mkdir -p "$(dirname "$out")"
  start recorder "$bin/panto-recorder" "${params[@]}" -p "recorder:output:=$out" -p "recorder:ready_file:=$tmp/recorder.ready" \
    -p "recorder:idle_timeout_s:=$recorder_idle_s"
  for _ in $(seq 300); do [ -f "$tmp/recorder.ready" ] && break; kill -0 "${pids[0]}" 2>/dev/null || break; sleep 0.1; done
  if [ ! -f "$tmp/recorder.ready" ]; then
    wait "${pids[0]}"; rc=$?; echo "$prog: error: the recorder did not become ready (status $rc)" >&2
    cleanup; exit $(( rc ? rc : 1 ))
  fi
fi
start sensors "$bin/panto-sensors" "${params[@]}"
start estimator "$bin/panto-estimator" "${params[@]}"
start controller "$bin/panto-controller" "${params[@]}"
"$bin/panto-plant" "${params[@]}" > "$tmp/plant.json" &
plant=$!

status=''
while kill -0 "$plant" 2>/dev/null; do
  for i in "${!pids[@]}"; do
    if ! kill -0 "${pids[$i]}" 2>/dev/null; then
      wait "${pids[$i]}"; rc=$?
      echo "$prog: error: ${names[$i]} exited with status $rc before the plant finished" >&2
      status=$(( rc ? rc : 1 )); break 2
    fi
  done
  sleep 0.2
done
if [ -n "$status" ]; then
  kill -INT "$plant" 2>/dev/null; pids+=("$plant"); cleanup; exit "$status"
fi
wait "$plant"; status=$?
if [ -n "$out" ]; then
  # Let the recorder write what is still queued: it exits by itself once idle (idle_timeout_s).
  for _ in $(seq $(( recorder_drain_s * 10 ))); do kill -0 "${pids[0]}" 2>/dev/null || break; sleep 0.1; done
  if kill -0 "${pids[0]}" 2>/dev/null; then
    echo "$prog: warning: the recorder was still busy ${recorder_drain_s} s after the plant finished: stopping it" >&2
  fi
fi
stop_all
if [ -s "$tmp/plant.json" ]; then
  if [ $json = 1 ]; then
    tail -n 1 "$tmp/plant.json"
  else
    "$bin/python" - "$tmp/plant.json" <<'PY'
import json, sys
summary = json.loads(open(sys.argv[1]).read().strip().splitlines()[-1])
stats = summary.pop('statistics') or {}
rows = [(k, f'{v:.3f}' if isinstance(v, float) else v) for k, v in stats.items()]
rows += [(k, f'{v:.3f}' if isinstance(v, float) else v) for k, v in summary.items() if k not in ('fallback_steps',)]
width = max(len(str(k)) for k, _ in rows)
for k, v in rows:
    print(f'{str(k).ljust(width)}  {v}')
PY
  fi
fi
rm -rf "$tmp"
exit "$status"
