#!/bin/bash
# The figures runs of issue 17 on figures geometry 3 (seed 0, 50 episodes per class, gamma {0, 0.5, 1} x
# D {2, 5, 10, 20, 50}, rl and random, EKL distances normalised by 10), each into its docs/results folder:
#   Table 3, N_c 5, 3 between-class rows, shortfall returns -> figures_g3_table3_nc5_between3_shortfall (~5 min)
#   Table 3, N_c 5, plain eigenspace, shortfall returns      -> figures_g3_table3_nc5_shortfall          (~7 min)
#   Table 3, N_c 20, shortfall returns                        -> figures_g3_table3_nc20_shortfall         (~3 min)
#   Table 4 (entropy reward), N_c 20, terminal returns        -> figures_g3_table4_entropy                (~9 min)
# then the one-view ceiling (tools/quality/figures_ceiling.py, 2000 views). On 2 cores, about 30 minutes with a fresh
# cache (each N_c's model is built once: 18 560 renders and the PCA). The geometry-2 folders (figures_table3_*,
# figures_table4_entropy_scale10_terminal) came from the version of this script before geometry 3 (git history).
# Usage: nohup bash tools/quality/issue17_figures_runs.sh > /tmp/issue17_figures_runs.log 2>&1 &
set -u
cd "$(dirname "$0")/../.."
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
run() { out="$1"; shift; date -u; env PYTHONPATH=avr_nodes:sim:avr_interfaces .venv/bin/python -m avr_nodes.experiments \
        --scenario figures --seed 0 --episodes-per-class 50 --policies rl,random --gammas 0,0.5,1 \
        --kernel-widths 2,5,10,20,50 --set ekl_distance_scale=10 --workers 2 --no-progress "$@" --out "docs/results/$out"; }
NC5=(--set n_components=5 --set gibbs_mu=0)
SPLIT=(--set n_components=5 --set between_class_components=3 --set gibbs_mu=0)
run figures_g3_table3_nc5_between3_shortfall "${SPLIT[@]}" --set train_returns=terminal_shortfall
run figures_g3_table3_nc5_shortfall "${NC5[@]}" --set train_returns=terminal_shortfall
run figures_g3_table3_nc20_shortfall --set train_returns=terminal_shortfall
run figures_g3_table4_entropy --set reward=entropy --set train_returns=terminal
date -u
.venv/bin/python tools/quality/figures_ceiling.py --views 2000 --no-progress
date -u
