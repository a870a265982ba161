#!/usr/bin/env bash
# Create or reuse the checkout's virtual environment and install hrgl-bench into it, every package at the
# exact version in requirements.lock (refresh it with scripts/lock.sh). torch is the CPU build (torch==2.13.0);
# a torch the user already installed in the venv is kept. HRGL_BENCH_UNLOCKED=1 installs from pyproject's
# ranges instead (what scripts/lock.sh does).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
python="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  echo "[setup] creating $venv" >&2
  "$python" -m venv "$venv"
fi
stamp="$venv/.hrgl-bench-installed"
lock=(-c "$root/requirements.lock")
[ "${HRGL_BENCH_UNLOCKED:-0}" = 1 ] && lock=()
want="$(cat "$root/pyproject.toml" "$root/requirements.lock" | sha256sum | cut -d' ' -f1)${lock:+-locked}"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
export PIP_DISABLE_PIP_VERSION_CHECK=1
if ! "$venv/bin/python" -c "import torch" >/dev/null 2>&1; then
  echo "[setup] installing torch==2.13.0 (CPU build)" >&2
  "$venv/bin/pip" install -q "torch==2.13.0" "${lock[@]}"
fi
echo "[setup] installing hrgl-bench and its dependencies" >&2
"$venv/bin/pip" install -q -e "$root[dev,bench,video,ray,sb3]" "${lock[@]}"
echo "$want" > "$stamp"
