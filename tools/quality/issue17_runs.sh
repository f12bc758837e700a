#!/bin/bash
# The issue-17 runs (docs/results/cups_table1_scale10_terminal, docs/results/cups_faithful_d5): Table 1 at the paper's
# 250 episodes per class with the EKL distances normalised by 10 (ekl_distance_scale=10) and training episodes that end
# at the class certainty (train_returns=terminal), then the faithful row (Parzen + Monte Carlo EKL with tabulated
# densities, random search + simplex) at gamma 0, D 5 with 100 episodes per class, then the agreement bench (50 states).
# About 12 + 6 + 5 minutes on 2 cores. Usage: nohup bash tools/quality/issue17_runs.sh > /tmp/issue17_runs.log 2>&1 &
set -u
cd "$(dirname "$0")/../.."
run() { env PYTHONPATH=avr_nodes:sim:avr_interfaces .venv/bin/python -m avr_nodes.experiments --scenario cups \
        --seed 0 --workers 2 --no-progress --set ekl_distance_scale=10 --set train_returns=terminal "$@"; }
date -u
run --episodes-per-class 250 --policies rl --gammas 0,0.5,1 --kernel-widths 2,5,10,20,50 \
    --out docs/results/cups_table1_scale10_terminal
date -u
# the cups' Parzen window is 30 degrees: tables at a sixteenth of it (core.ekl.faithful; exact sums take ~1 min a decision)
run --episodes-per-class 100 --policies rl --gammas 0 --kernel-widths 5 --set ekl=faithful \
    --set ekl_parzen_table_step_deg=1.875 --out docs/results/cups_faithful_d5
date -u
# the agreement bench (50 states, moves within 5 degrees), printed into the log
.venv/bin/python -c "
import sys, time; sys.path[:0] = ['bench', 'avr_nodes', 'sim', 'avr_interfaces']
import numpy as np, bench_policy as bp
from avr_nodes.core.types import PoseSpace
base = bp.synthetic_base(np.random.default_rng(0), PoseSpace(1), 1440, 280)
t0 = time.perf_counter(); print(bp._agreement(base, 50, 0), round(time.perf_counter() - t0, 1), 's')"
date -u
