#!/usr/bin/env bash
# The test suite: lint, then pytest on 2 workers. `--fast` runs the inner loop: every test but
# the long ones (marked `slow`: the campaigns and the long full-loop runs). `--campaign` widens
# the randomized tests (pytest's --campaign: the campaign tests run `swarmstage campaign` with
# the built-in spec `default`, 200 full-loop episodes, and `ideal-random`, 500 episodes); the
# full-loop campaign's log is kept in out/campaign-tests/ (a cut-short run resumes it). Other
# arguments go to pytest.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/bootstrap.sh"
cd "$root"
export CI=1  # rerun's command-line tools never open a viewer
args=()
campaign=0
for a in "$@"; do
  if [ "$a" = "--fast" ]; then
    args+=(-m "not slow")
  elif [ "$a" = "--campaign" ]; then
    campaign=1
    args+=("$a")
  else
    args+=("$a")
  fi
done
ruff check .
if [ "$campaign" = 1 ]; then
  # the full-loop campaign's log survives the run (resumable: rerun to finish a cut-short one)
  mkdir -p out/campaign-tests
  export CAMPAIGN_LOG="$root/out/campaign-tests/full-loop-default.jsonl"
fi
python -m pytest -n 2 -q ${args[@]+"${args[@]}"}
