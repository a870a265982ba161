#!/usr/bin/env bash
# The whole test suite: set up the venv if needed, lint, then run pytest.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup-venv.sh"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
cd "$root"
"$root/.venv/bin/ruff" check hrgl_bench tests
exec "$root/.venv/bin/python" -m pytest "$@"
