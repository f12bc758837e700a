#!/usr/bin/env bash
# The view-set figures of docs/your-objects.md ("I have photographs, not meshes"), regenerated: the SYNTHETIC
# blocks view set (tools/make_view_set.py), the example scenario on it (rl, info_gain, random), the same with a
# per-image lighting flicker of +-3 %, and the rendered blocks at the example's 10-degree grid for comparison.
# Each run in a fresh cache below OUT_DIR. Usage: tools/view_set_results.sh OUT_DIR [SEED ROLE]
# (default seed 11, role tuning: the example scenario and the view set were made while looking at seed-11 runs;
# docs/your-objects.md reports a held-out seed as well: tools/view_set_results.sh OUT 12 held-out). The runs keep
# the settings the stored ones were made with, the defaults before 2026-12-25: D = 3 in nats (ekl_distance_scale 1,
# the same kernel as today's D = 30) and training to T_max.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out=${1:?usage: tools/view_set_results.sh OUT_DIR [SEED ROLE]}
seed=${2:-11}
role=${3:-tuning}
export MPLBACKEND=Agg
py="$root/.venv/bin/python"
scenario="$root/avr_nodes/config/view_sets/coil.yaml"
blocks="$root/tests/objects/data/blocks.yaml"
run() {
  local name=$1; shift
  echo "view_set_results: $name"
  AVR_CACHE_DIR="$out/cache-$name" "$py" "$root/tools/ros2_run.py" avr_nodes experiment --out "$out/$name" \
      --scenario "$scenario" --seed "$seed" --seed-role "$role" --episodes-per-class 25 --gammas 0 --kernel-widths 3 --no-progress \
      --set ekl_distance_scale=1 --set train_returns=t_max --workers 1 "$@"
}
"$py" "$root/tools/make_view_set.py" --out "$out/blocks_synthetic" --seed 0
"$py" "$root/tools/make_view_set.py" --out "$out/blocks_flicker" --seed 0 --flicker 0.03
run synthetic --set "view_set=$out/blocks_synthetic" --policies rl,info_gain,random
run flicker --set "view_set=$out/blocks_flicker" --policies rl,random
run rendered_10deg --set "view_set=''" --set "object_set=$blocks" --policies rl,random
