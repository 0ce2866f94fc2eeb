#!/usr/bin/env bash
# The test suite: lint, then pytest on 2 workers. `--fast` runs the inner loop: every test but
# the long ones (marked `slow`: the campaigns and the long full-loop runs). Other arguments go
# to pytest (e.g. `--campaign` for the 500-episode randomized campaign).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/bootstrap.sh"
cd "$root"
export CI=1  # rerun's command-line tools never open a viewer
args=()
for a in "$@"; do
  if [ "$a" = "--fast" ]; then
    args+=(-m "not slow")
  else
    args+=("$a")
  fi
done
ruff check .
python -m pytest -n 2 -q "${args[@]}"
