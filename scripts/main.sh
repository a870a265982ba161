#!/usr/bin/env bash
# The main job: set up the venv if needed, then run the default benchmark (Urban, quick profile, 5 seeds,
# every method) and print its tables. Extra arguments go to `hrgl-bench run`. Rerunning resumes: finished
# jobs are kept, missing ones run.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup-venv.sh"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
cd "$root"
exec "$root/.venv/bin/hrgl-bench" run --suite urban --profile quick --workers 2 --resume "$@"
