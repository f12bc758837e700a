#!/bin/bash
# The issue-17 runs (docs/results/cups_table1_scale10, docs/results/cups_faithful_d5): Table 1 at the paper's 250
# episodes per class with the EKL distances normalised by 10 (ekl_distance_scale=10), then the faithful row
# (Parzen + Monte Carlo EKL, random search + simplex) at gamma 0, D 5 with 100 episodes per class.
# Usage: nohup bash tools/quality/issue17_runs.sh > /tmp/issue17_runs.log 2>&1 &
set -u
cd "$(dirname "$0")/../.."
run() { nice -n 10 env PYTHONPATH=avr_nodes:sim:avr_interfaces .venv/bin/python -m avr_nodes.experiments --scenario cups \
        --seed 0 --workers 2 --no-progress "$@"; }
date -u
/usr/bin/time -v bash -c "$(declare -f run); run --episodes-per-class 250 --gammas 0,0.5,1 --kernel-widths 2,5,10,20,50 \
    --set ekl_distance_scale=10 --out docs/results/cups_table1_scale10" 2>&1 | tail -25
date -u
/usr/bin/time -v bash -c "$(declare -f run); run --episodes-per-class 100 --policies rl --gammas 0 --kernel-widths 5 \
    --set ekl=faithful --set ekl_distance_scale=10 --out docs/results/cups_faithful_d5" 2>&1 | tail -25
date -u
# the agreement bench (50 states, moves within 5 degrees), printed into the log
nice -n 10 .venv/bin/python -c "
import sys, time; sys.path[:0] = ['bench', 'avr_nodes', 'sim', 'avr_interfaces']
import numpy as np, bench_policy as bp
from avr_nodes.core.types import PoseSpace
base = bp.synthetic_base(np.random.default_rng(0), PoseSpace(1), 1440, 280)
t0 = time.perf_counter(); print(bp._agreement(base, 50, 0), round(time.perf_counter() - t0, 1), 's')"
date -u
