#!/usr/bin/env bash
# Creates .venv and installs swarmstage (editable) with its test extra; re-installs only when
# pyproject.toml changed, and then compiles the numba kernels once. Sourced by scripts/sim.sh and scripts/test.sh.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
stamp="$venv/.swarmstage-installed"
want="$(sha256sum "$root/pyproject.toml" | cut -d' ' -f1)"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  "$venv/bin/python" -m pip install --quiet --upgrade pip
  "$venv/bin/python" -m pip install --quiet -e "$root[test]"
  # numba compiles the kernels on their first call and caches them on disk: do it once here,
  # saying so, rather than in the first run's silence (swarmstage/warm.py)
  (cd "$root" && CI=1 "$venv/bin/python" -m swarmstage.warm)
  echo "$want" > "$stamp"
fi
export PATH="$venv/bin:$PATH"
