#!/usr/bin/env bash
# The main job: set up the venv if needed, then run hrgl-bench's default demo.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup-venv.sh"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
cd "$root"
exec "$root/.venv/bin/hrgl-bench" demo "$@"
