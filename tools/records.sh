#!/usr/bin/env bash
# Fixed-seed short experiment runs whose summary.json records prove "no behaviour change" across a
# refactor: run it before and after into two folders (each with its own fresh cache, so the model
# build and the training are part of the proof), then `python tools/same_records.py BEFORE AFTER`.
# Usage: tools/records.sh OUT_DIR [cups figures clutter]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out=${1:?usage: tools/records.sh OUT_DIR [scenario ...]}
shift
scenarios=("$@")
[ ${#scenarios[@]} -gt 0 ] || scenarios=(cups figures clutter)
export AVR_CACHE_DIR=${AVR_CACHE_DIR:-$out/cache}
export MPLBACKEND=Agg
run() {
  local name=$1; shift
  echo "records: $name"
  "$root/.venv/bin/python" "$root/tools/ros2_run.py" avr_nodes experiment --out "$out/$name" \
      --no-plots --no-progress --workers 2 "$@"
}
for s in "${scenarios[@]}"; do
  case $s in
    cups) run cups --scenario cups --seed 3 --episodes-per-class 10 --gammas 0,1 --kernel-widths 3 ;;
    figures) run figures --scenario figures --seed 4 --episodes-per-class 2 --gammas 0 --kernel-widths 2 \
                 --set n_train_episodes=3 ;;
    clutter) run clutter --scenario clutter --seed 5 --episodes-per-class 1 --backgrounds mild \
                 --policies rl,random --set n_train_episodes=2 ;;
    *) echo "records: unknown scenario $s (cups, figures, clutter)" >&2; exit 2 ;;
  esac
done
