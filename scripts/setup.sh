#!/usr/bin/env bash
# Create or update .venv at the repository root with every pinned dependency and the four panto
# packages installed in editable mode. Idempotent: a second run only checks and returns.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv="$repo/.venv"
python=${PANTO_PYTHON:-python3.11}
command -v "$python" >/dev/null 2>&1 || python=python3

stamp="$venv/.panto-installed"
want=$(cat "$repo/requirements.txt" "$repo/constraints.txt" "$repo"/src/*/setup.py | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
if [ ! -x "$venv/bin/python" ]; then
  echo "panto setup: creating $venv" >&2
  "$python" -m venv "$venv"
fi
echo "panto setup: installing pinned dependencies into $venv" >&2
log="$venv/pip-install.log"
# pip's own chatter goes to a log; it is shown only when the install fails.
if ! "$venv/bin/python" -m pip install --disable-pip-version-check -r "$repo/requirements.txt" -c "$repo/constraints.txt" >"$log" 2>&1; then
  cat "$log" >&2; echo "panto setup: pip install failed (log: $log)" >&2; exit 1
fi
# The packages are installed editable so `panto`, `panto-plant`, ... are console scripts in .venv/bin.
if ! "$venv/bin/python" -m pip install --disable-pip-version-check --no-deps --no-build-isolation \
  -e "$repo/src/panto_msgs_py" -e "$repo/src/panto_estimator" -e "$repo/src/panto_controller" -e "$repo/src/panto_sim" >>"$log" 2>&1; then
  cat "$log" >&2; echo "panto setup: installing the panto packages failed (log: $log)" >&2; exit 1
fi
# setup.cfg sends each package's executables to lib/<package>/ (where `ros2 run` looks); the
# user-facing console scripts (panto, panto-plant, ...) are linked into .venv/bin as well.
for script in "$venv"/lib/panto_*/panto*; do
  ln -sf "$script" "$venv/bin/$(basename "$script")"
done
echo "$want" > "$stamp"
echo "panto setup: done" >&2
