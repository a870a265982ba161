#!/usr/bin/env bash
# Refresh requirements.lock: resolve pyproject.toml's ranges anew in a throw-away venv (torch: the CPU
# build, torch==2.13.0) and freeze every installed version. Review the diff, rerun the tests and the
# tables, then commit the lock with the figures it produced.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
"${PYTHON:-python3}" -m venv "$tmp/venv"
export PIP_DISABLE_PIP_VERSION_CHECK=1
"$tmp/venv/bin/pip" install -q "torch==2.13.0"
"$tmp/venv/bin/pip" install -q "$root[dev,bench,video,ray,sb3]"
{
  sed -n '/^#/p' "$root/requirements.lock"
  "$tmp/venv/bin/pip" freeze | grep -vi '^hrgl[-_]bench' | sed -E 's/^torch==([0-9.]+)\+cpu$/torch==\1/' | sort -f
} > "$tmp/lock"
mv "$tmp/lock" "$root/requirements.lock"
echo "wrote $root/requirements.lock ($(grep -vc '^#' "$root/requirements.lock") packages)"
