#!/usr/bin/env bash
# The runs of docs/results/views_sectors: recognition against the reachable azimuth sector (360, 180, 90 degrees;
# scenario key view_azimuth_sectors, docs/views.md), seed 1 (held out: nothing was tuned on it). cups: rl, random and info_gain at 100 episodes per class;
# figures: rl and random at 25 per class, info_gain apart at 10 per class (its look-ahead costs ~13 s an episode
# here). rl trains one experience base per sector (its random moves drawn from the sector; cached by the sector).
# Usage: tools/views_sectors_runs.sh OUT_DIR ; then: .venv/bin/python tools/views_sectors.py OUT_DIR
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out=${1:?usage: tools/views_sectors_runs.sh OUT_DIR}
export MPLBACKEND=Agg
run() {
  local name=$1; shift
  echo "views_sectors: $name"
  "$root/.venv/bin/python" "$root/tools/ros2_run.py" avr_nodes experiment --seed 1 --seed-role held-out \
      --no-progress --workers 2 --out "$out/$name" "$@"
}
sector() {  # the --set of a sector (360: none, the scenario's default: every azimuth)
  case $1 in 360) ;; 180) echo 'view_azimuth_sectors=[[0,180]]' ;; 90) echo 'view_azimuth_sectors=[[0,90]]' ;; esac
}
for s in 360 180 90; do
  set_=(); [ "$s" = 360 ] || set_=(--set "$(sector "$s")")
  run "cups_$s" --scenario cups --episodes-per-class 100 --gammas 0 --kernel-widths 3 "${set_[@]}"
done
for s in 360 180 90; do
  set_=(); [ "$s" = 360 ] || set_=(--set "$(sector "$s")")
  run "figures_$s" --scenario figures --episodes-per-class 25 --policies rl,random --gammas 0 --kernel-widths 2 \
      "${set_[@]}"
done
for s in 360 180 90; do
  set_=(); [ "$s" = 360 ] || set_=(--set "$(sector "$s")")
  run "figures_info_gain_$s" --scenario figures --episodes-per-class 10 --policies info_gain "${set_[@]}"
done
