#!/usr/bin/env bash
# The SIL graph as separate processes: plant, sensors, estimator, controller (and the recorder with
# --out), each `--ros-args --params-file config/sil.yaml --params-file <flags as a /** override>`.
# Waits for the plant to finish the requested distance, stops the others (SIGINT, then SIGTERM,
# then SIGKILL), prints the plant's EN 50318 statistics and exits with the plant's status.
# With --out the plant waits for the recorder's subscriptions before step 0 (wait_for_recorder), and
# after the plant exits the recorder drains its queue and stops by itself (idle_timeout_s), so the
# file holds every step 0..N of every loop topic. The recorder writes NAME.partial.mcap, renamed to
# NAME.mcap only when the run finished; an existing --out is refused unless --overwrite.
#
#   scripts/run_sil.sh [--line NAME] [--speed KMH] [--spans N] [--pantograph NAME] [--control on|off]
#                      [--threshold on|off] [--seed N] [--mode lockstep|paced] [--rtf X] [--distance M]
#                      [--control-period-steps M] [--catenary-stiffness N_PER_M] [--out runs/NAME.mcap] [--overwrite]
#                      [--domain-id N] [--allow-supercritical] [--faults FILE] [--controller SPEC] [--json]
#                      [--deploy processes|composed] [--kernel blas|numba]
#   --controller SPEC: the controller node's plug-in (hinf, hinf-paper, lqr, pid, skyhook, scheduled,
#                      passive, module:Class, path/to/file.py:Class or a panto.controllers entry point)
#
# --deploy composed: the four loop nodes in one process on one executor (panto-graph,
# panto_sim.workbench.composed_node), same nodes, topics and parameters; the recorder stays its own process.
# --kernel numba: the plant node's kernel parameter (compiled plant step, equal to round-off; needs numba).
#
# Bad flags: one line on stderr, exit 2. A node that dies before the plant finishes stops the run
# with that node's exit status (a refused parameter is 2). Without --domain-id a ROS domain nobody
# publishes the loop topics on is picked; a given --domain-id whose topics are taken is refused.
# SIGINT/SIGTERM to this script stop every node within 3 s (the recorder finalises its file, kept as
# NAME.partial.mcap) and exit 130/143.
set -uo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
prog=run_sil.sh
die() { echo "$prog: error: $*" >&2; exit 2; }

line=beijing_tianjin speed=280 spans=12 pantograph=dsa380 control=on threshold=off seed=0 mode=lockstep rtf=1
distance=0 period=1 deploy=processes out='' domain='' json=0 overwrite=0 stiffness='' supercritical=false faults='' controller=hinf kernel=blas
recorder_idle_s=1.0 recorder_drain_s=10   # the recorder stops 1 s after the last loop message; give up after 10 s
while [ $# -gt 0 ]; do
  flag=$1
  case $flag in
    --json) json=1; shift; continue ;;
    --overwrite) overwrite=1; shift; continue ;;
    --allow-supercritical) supercritical=true; shift; continue ;;
    --help|-h) sed -n '2,27p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    --line|--speed|--spans|--pantograph|--control|--threshold|--seed|--mode|--rtf|--distance|--out|--domain-id|--control-period-steps|--catenary-stiffness|--deploy|--faults|--controller|--kernel) ;;
    *) die "unknown flag '$flag' (see --help)" ;;
  esac
  [ $# -ge 2 ] || die "$flag needs a value"
  value=$2; shift 2
  case $flag in
    --line) line=$value ;; --speed) speed=$value ;; --spans) spans=$value ;; --pantograph) pantograph=$value ;;
    --control) control=$value ;; --threshold) threshold=$value ;; --seed) seed=$value ;; --mode) mode=$value ;;
    --rtf) rtf=$value ;; --distance) distance=$value ;; --out) out=$value ;; --domain-id) domain=$value ;;
    --control-period-steps) period=$value ;; --catenary-stiffness) stiffness=$value ;; --deploy) deploy=$value ;; --faults) faults=$value ;; --controller) controller=$value ;;
    --kernel) kernel=$value ;;
  esac
done
case $control in on|off) ;; *) die "--control '$control' must be on or off" ;; esac
case $threshold in on|off) ;; *) die "--threshold '$threshold' must be on or off" ;; esac
case $mode in lockstep|paced) ;; *) die "--mode '$mode' must be lockstep or paced" ;; esac
case $deploy in processes|composed) ;; *) die "--deploy '$deploy' must be processes or composed" ;; esac
case $kernel in blas|numba) ;; *) die "--kernel '$kernel' must be blas or numba" ;; esac
is_number() { [[ $1 =~ ^[0-9]+([.][0-9]*)?([eE][-+]?[0-9]+)?$ ]]; }
is_int() { [[ $1 =~ ^[0-9]+$ ]]; }
is_number "$speed" || die "--speed '$speed' is not a number (km/h)"
is_number "$rtf" || die "--rtf '$rtf' is not a number"
is_number "$distance" || die "--distance '$distance' is not a number (m)"
is_int "$spans" || die "--spans '$spans' is not a whole number"
is_int "$seed" || die "--seed '$seed' is not a whole number"
is_int "$period" || die "--control-period-steps '$period' is not a whole number"
[ -z "$stiffness" ] || is_number "$stiffness" || die "--catenary-stiffness '$stiffness' is not a number (N/m)"
[[ -n "$controller" && "$controller" != *[\'\"]* && "$controller" != *$'\n'* ]] \
  || die "--controller '$controller' must be a non-empty spec without quotes"
[ -z "$domain" ] || { is_int "$domain" && [ "$domain" -le 101 ]; } || die "--domain-id '$domain' must be a whole number in [0, 101]"
if [ -n "$faults" ]; then   # a faults YAML (config/faults/*.yaml) for the plant, sensors and controller nodes
  [ -f "$faults" ] || die "--faults '$faults' is not a file (see config/faults/example.yaml)"
  faults=$(cd "$(dirname "$faults")" && pwd)/$(basename "$faults")
  "$repo/.venv/bin/python" -c "import sys
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.fault_spec import load_faults
try:
    load_faults(sys.argv[1])
except PantoInputError as error:
    sys.exit(f'run_sil.sh: error: --faults: {error}')" "$faults" || exit 2
fi
partial=''
if [ -n "$out" ]; then   # refuse before anything starts: a refused run never touches an existing file
  [ -d "$out" ] && die "--out '$out' is a directory; give a file name"
  [ -e "$out" ] && [ $overwrite = 0 ] && die "--out '$out' already exists; pass --overwrite to replace it"
  out_dir=$(dirname "$out") out_base=$(basename "$out")
  case $out_base in ?*.*) partial="$out_dir/${out_base%.*}.partial.${out_base##*.}" ;; *) partial="$out.partial" ;; esac
  mkdir -p "$out_dir" 2>/dev/null || die "--out '$out': cannot create the folder $out_dir"
fi

source "$repo/scripts/env.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
bin="$repo/.venv/bin"
# Two graphs on one domain mix their messages (one records the other's plant, the other hangs at step 1):
# probe the loop topics first (panto_msgs_py.ros_graph_probe: exit 0 free, 1 taken, one line naming them).
loop_topics=plant/pantograph_state,sensors/displacement,estimator/state,controller/actuator_force
probe_wait_s=2.5   # discovery of a running graph takes ~0.3 s on an idle machine, > 1.5 s at load 4-5 on 2 cores
probe() { ROS_DOMAIN_ID=$1 "$bin/python" -m panto_msgs_py.ros_graph_probe --topics "$loop_topics" --wait "$probe_wait_s"; }
if [ -n "$domain" ]; then
  taken=$(probe "$domain"); rc=$?
  [ $rc = 1 ] && die "ROS domain $domain is in use by another graph (${taken#*: }); pick another --domain-id or omit it"
  [ $rc = 0 ] || die "cannot probe ROS domain $domain (status $rc)"
else
  for offset in 0 17 34 51 68; do
    candidate=$(( (($$ + offset) % 90) + 1 ))
    probe "$candidate" > /dev/null; rc=$?
    [ $rc = 0 ] && { domain=$candidate; break; }
    [ $rc = 1 ] || die "cannot probe ROS domain $candidate (status $rc)"
  done
  [ -n "$domain" ] || die "no free ROS domain found (5 tried): pass a free --domain-id"
fi
export ROS_DOMAIN_ID=$domain
tmp=$(mktemp -d "${TMPDIR:-/tmp}/panto_sil.XXXXXX")
# k_bar, the estimator's and controller's catenary spring, is design data of the line: the stored
# Eq. (9) fit when it was fitted on this very line, else fitted once now (panto design stiffness).
if [ -z "$stiffness" ]; then
  stiffness=$("$bin/panto" design stiffness --line "$line" --mean-only 2> "$tmp/stiffness.err") \
    || { sed 's/^panto design: /run_sil.sh: /' "$tmp/stiffness.err" >&2; rm -rf "$tmp"; exit 2; }
fi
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
    catenary_stiffness: $(float "$stiffness")
recorder:
  ros__parameters:
    mode: $mode
sensors:
  ros__parameters:
    faults_file: '$faults'
controller:
  ros__parameters:
    mode: $mode
    faults_file: '$faults'
    controller: '$controller'
plant:
  ros__parameters:
    mode: $mode
    real_time_factor: $(float "$rtf")
    distance_m: $(float "$distance")
    allow_supercritical: $supercritical
    faults_file: '$faults'
    kernel: $kernel
YAML
if [ -n "$out" ]; then
  printf '    wait_for_recorder: true\n' >> "$tmp/flags.yaml"
fi
params=(--ros-args --params-file "$repo/config/sil.yaml" --params-file "$tmp/flags.yaml")

pids=() names=() plant='' recorder='' waiter=''
any_alive() { local pid; for pid in "${pids[@]}"; do kill -0 "$pid" 2>/dev/null && return 0; done; return 1; }
wait_exit() { local _; for _ in $(seq "$1"); do any_alive || return 0; sleep 0.1; done; return 1; }   # tenths of s
signal_all() { local pid; for pid in "${pids[@]}"; do kill "-$1" "$pid" 2>/dev/null; done; }
stop_all() {  # SIGINT (clean shutdown, recorder finalises), then SIGTERM after 5 s, then SIGKILL after 3 s more
  signal_all INT
  wait_exit 50 || { signal_all TERM; wait_exit 30; } || signal_all KILL
  wait 2>/dev/null
}
keep_partial() {  # the recording of a run that did not finish stays under its .partial name, never as --out
  [ -n "$partial" ] && [ -s "$partial" ] && echo "$prog: the recording of the unfinished run is kept in $partial" >&2
}
cleanup() { stop_all; rm -rf "$tmp"; }
pid_of() { local i; for i in "${!pids[@]}"; do [ "${names[$i]}" = "$1" ] && echo "${pids[$i]}"; done; }
stop_loop_first() {  # stop_loop_first TENTHS: SIGINT to every node, none inside a callback; wait up to TENTHS/10 s
  # A node stopped inside a callback raises "context is invalid" from its publisher (node_support.run_node
  # does not catch it); an idle one exits quietly. So the sensors are frozen (SIGSTOP) first: the loop
  # starves (no measurement, estimate or force) and every other node is idle when it gets SIGINT. Once
  # those can no longer publish, the sensors resume, finish the callback they were frozen in, and get
  # SIGINT idle too. All shut down in parallel.
  local sensors pid budget=$1
  sensors=$(pid_of sensors)
  if [ -n "$sensors" ] && kill -STOP "$sensors" 2>/dev/null; then sleep 0.2; budget=$(( budget - 2 )); fi
  for pid in "${pids[@]}"; do [ "$pid" = "$sensors" ] || kill -INT "$pid" 2>/dev/null; done
  if [ -n "$sensors" ]; then
    sleep 0.3; kill -CONT "$sensors" 2>/dev/null; sleep 0.1; kill -INT "$sensors" 2>/dev/null; budget=$(( budget - 4 ))
  fi
  wait_exit "$budget"
}
alive_names() { local i; for i in "${!pids[@]}"; do kill -0 "${pids[$i]}" 2>/dev/null && printf '%s ' "${names[$i]}"; done; }
on_signal() {  # INT/TERM to this script: all nodes stopped within 3 s (SIGKILL for any still alive then)
  trap '' INT TERM
  [ -n "$waiter" ] && kill "$waiter" 2>/dev/null
  local left=''
  stop_loop_first 28 || left=$(alive_names)
  if [ -n "$left" ]; then
    echo "$prog: warning: ${left}did not stop within 2.8 s of the signal: killed" >&2
    signal_all CONT; signal_all KILL
  fi
  wait 2>/dev/null
  keep_partial; rm -rf "$tmp"
  exit "$1"
}
trap 'on_signal 130' INT
trap 'on_signal 143' TERM
start() {  # start NAME COMMAND...: background, remembered for stop_all
  local name=$1; shift
  "$@" &
  pids+=($!) names+=("$name")
}

# The plant first: the others start once it has accepted its parameters and created its publishers,
# so a refused plant parameter (--rtf 0, --distance 1e9) is the one line printed, with nothing to stop.
# --deploy composed: the plant's process is the whole loop (the plant's JSON line is its last stdout line).
if [ "$deploy" = composed ]; then
  "$bin/python" -m panto_sim.workbench.composed_node "${params[@]}" > "$tmp/plant.json" &
else
  "$bin/panto-plant" "${params[@]}" > "$tmp/plant.json" &
fi
plant=$!
pids+=("$plant") names+=(plant)
ROS_DOMAIN_ID=$domain "$bin/python" -m panto_msgs_py.ros_graph_probe --until-published --topics plant/pantograph_state \
  --wait 120 --while-alive "$plant" &
waiter=$!
wait "$waiter"; rc=$?; waiter=''
if [ $rc != 0 ]; then
  if kill -0 "$plant" 2>/dev/null; then
    echo "$prog: error: the plant did not advertise plant/pantograph_state within 120 s" >&2; status=1
  else
    wait "$plant"; status=$?; [ "$status" = 0 ] && status=1
  fi
  cleanup; exit "$status"
fi
if [ -n "$out" ]; then
  rm -f "$partial"      # a stale partial of an earlier killed run for the same --out
  start recorder "$bin/panto-recorder" "${params[@]}" -p "recorder:output:=$partial" -p "recorder:ready_file:=$tmp/recorder.ready" \
    -p "recorder:idle_timeout_s:=$recorder_idle_s"
  recorder=${pids[-1]}
  for _ in $(seq 300); do [ -f "$tmp/recorder.ready" ] && break; kill -0 "$recorder" 2>/dev/null || break; sleep 0.1; done
  if [ ! -f "$tmp/recorder.ready" ]; then
    rc=1; kill -0 "$recorder" 2>/dev/null || { wait "$recorder"; rc=$?; }
    echo "$prog: error: the recorder did not become ready (status $rc)" >&2
    cleanup; rm -f "$partial"; exit $(( rc ? rc : 1 ))
  fi
fi
if [ "$deploy" = processes ]; then
  start sensors "$bin/panto-sensors" "${params[@]}"
  start estimator "$bin/panto-estimator" "${params[@]}"
  start controller "$bin/panto-controller" "${params[@]}"
fi

status=''
while kill -0 "$plant" 2>/dev/null; do
  for (( i = 1; i < ${#pids[@]}; i++ )); do     # every node but the plant (pids[0])
    if ! kill -0 "${pids[$i]}" 2>/dev/null; then
      wait "${pids[$i]}"; rc=$?
      echo "$prog: error: ${names[$i]} exited with status $rc before the plant finished" >&2
      status=$(( rc ? rc : 1 )); break 2
    fi
  done
  sleep 0.2
done
if [ -n "$status" ]; then
  stop_loop_first 50; cleanup; [ "$status" = 2 ] && rm -f "$partial" || keep_partial; exit "$status"
fi
wait "$plant"; status=$?
if [ -n "$out" ] && [ "$status" != 2 ]; then
  # Let the recorder write what is still queued: it exits by itself once idle (idle_timeout_s).
  for _ in $(seq $(( recorder_drain_s * 10 ))); do kill -0 "$recorder" 2>/dev/null || break; sleep 0.1; done
  if kill -0 "$recorder" 2>/dev/null; then
    echo "$prog: warning: the recorder was still busy ${recorder_drain_s} s after the plant finished: stopping it" >&2
  fi
fi
stop_all
if [ -n "$out" ]; then
  if [ "$status" = 0 ] && [ -s "$partial" ]; then
    if [ $overwrite = 1 ]; then
      mv -f "$partial" "$out"
    elif ln "$partial" "$out" 2>/dev/null; then   # ln fails on an existing file: never replaces one
      rm -f "$partial"
    else
      echo "$prog: error: '$out' appeared during the run; the recording is kept in $partial" >&2; status=1
    fi
  elif [ "$status" = 2 ]; then
    rm -f "$partial"    # a refused parameter: the few messages of the start-up are not a recording
  else
    keep_partial
  fi
fi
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
