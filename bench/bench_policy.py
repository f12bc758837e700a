"""Benchmark of the kernel-Q policy decision time (issue 4); not a test.

Synthetic inputs shaped like the paper's scenarios: 1-D, M=1440 particles, 280 stored pairs
(cups 6.1: 4 classes x N_R=10 x 7 moves); 2-D, M=6720, 700 pairs (figures 6.2: 4 x 25 x 7).
Stored states and queried beliefs come from one family (pose clusters per class, see
``synthetic_belief``), as training and evaluation states do; the stored Q rewards moves that bring the
cluster to an "informative" azimuth (so Q-hat has a clear optimum). Both backends use D = 10.

Figures: policy_decision_ms_1d / _2d (fast backend, median over decisions), policy_decision_ms_1d_faithful
(same 1-D inputs, Parzen + Monte Carlo), policy_speedup_1d (faithful / fast median), policy_agreement_1d
(share of decisions where both backends choose moves within 2 degrees); policy_decision_cpu_ms_1d/_2d:
the same decisions in process CPU time (informative when other jobs load the machine).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    p = str(ROOT / sub)
    if p not in sys.path:
        sys.path.insert(0, p)

import numpy as np  # noqa: E402

from avr_nodes.core.experience import ExperienceBase  # noqa: E402
from avr_nodes.core.policy import KernelQPolicy  # noqa: E402
from avr_nodes.core.types import Belief, PoseSpace  # noqa: E402

CLASSES = ("c0", "c1", "c2", "c3")


def synthetic_belief(rng: np.random.Generator, space: PoseSpace, m: int) -> tuple[Belief, float]:
    """A belief like those met in training and evaluation: per class a pose cluster at mu (classes 0, 1)
    or mu + 180 (classes 2, 3; a view that two pairs of classes share), spread 4-15 degrees, class
    shares near uniform. Returns it and mu."""
    mu = rng.uniform(0.0, 360.0)
    sd = rng.uniform(4.0, 15.0)
    share = rng.dirichlet(np.full(len(CLASSES), 4.0))
    offset = np.array([0.0, 0.0, 180.0, 180.0])
    cls = rng.choice(len(CLASSES), size=m, p=share)
    az = np.mod(mu + offset[cls] + sd * rng.normal(size=m), 360.0)
    if space.dims == 1:
        poses = az[:, None]
    else:
        el0 = rng.uniform(20.0, 70.0)
        el = space.wrap(np.column_stack([az, el0 + 0.5 * sd * rng.normal(size=m)]))[:, 1]
        poses = np.column_stack([az, el])
    return Belief(CLASSES, cls, poses, np.full(m, 1.0 / m), space), float(mu)


def synthetic_base(rng: np.random.Generator, space: PoseSpace, m: int, n_pairs: int) -> ExperienceBase:
    """Stored pairs whose Q rewards moves bringing mu to azimuth 90 (a Gaussian of 10 degrees)."""
    beliefs, actions, q = [], [], []
    for _ in range(n_pairs):
        b, mu = synthetic_belief(rng, space, m)
        a = np.array([rng.uniform(-180.0, 180.0)] + ([rng.uniform(-30.0, 30.0)] if space.dims == 2 else []))
        off = (mu + a[0] - 90.0 + 180.0) % 360.0 - 180.0
        beliefs.append(b)
        actions.append(a)
        q.append(float(np.exp(-0.5 * (off / 10.0) ** 2)))
    return ExperienceBase.from_triples(beliefs, np.array(actions), np.array(q))


def _decide(policy: KernelQPolicy, beliefs: list[Belief], seed: int,
            cpu: list[float] | None = None) -> tuple[list[float], list[np.ndarray]]:
    times, moves = [], []
    for i, b in enumerate(beliefs):
        rng = np.random.default_rng(seed + i)
        c0 = time.process_time()
        t0 = time.perf_counter()
        moves.append(policy.select(b, rng))
        times.append(time.perf_counter() - t0)
        if cpu is not None:
            cpu.append(time.process_time() - c0)
    return times, moves


def run(n_fast: int = 20, n_faithful: int = 8, seed: int = 0) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    s1 = PoseSpace(1)
    base1 = synthetic_base(rng, s1, 1440, 280)
    queries1 = [synthetic_belief(rng, s1, 1440)[0] for _ in range(n_fast)]
    fast1 = KernelQPolicy(base1, kernel_width=10.0, ekl="fast")
    faith1 = KernelQPolicy(base1, kernel_width=10.0, ekl="faithful")
    _decide(fast1, queries1[:2], seed)  # warm-up
    cpu1: list[float] = []
    t_fast, m_fast = _decide(fast1, queries1, seed, cpu1)
    t_faith, m_faith = _decide(faith1, queries1[:n_faithful], seed)
    agree = [abs(((a[0] - b[0]) + 180.0) % 360.0 - 180.0) <= 2.0 for a, b in zip(m_fast, m_faith)]

    s2 = PoseSpace(2)
    base2 = synthetic_base(rng, s2, 6720, 700)
    queries2 = [synthetic_belief(rng, s2, 6720)[0] for _ in range(max(5, n_fast // 2))]
    fast2 = KernelQPolicy(base2, kernel_width=10.0, ekl="fast")
    _decide(fast2, queries2[:1], seed)
    cpu2: list[float] = []
    t_fast2, _ = _decide(fast2, queries2, seed, cpu2)

    fast_ms = 1e3 * float(np.median(t_fast))
    faith_ms = 1e3 * float(np.median(t_faith))
    return {
        "policy_decision_ms_1d": fast_ms,
        "policy_decision_ms_2d": 1e3 * float(np.median(t_fast2)),
        "policy_decision_ms_1d_faithful": faith_ms,
        "policy_speedup_1d": faith_ms / fast_ms,
        "policy_agreement_1d": float(np.mean(agree)),
        # process CPU time of the same decisions (wall time inflates when other jobs share the 2 cores)
        "policy_decision_cpu_ms_1d": 1e3 * float(np.median(cpu1)),
        "policy_decision_cpu_ms_2d": 1e3 * float(np.median(cpu2)),
    }


if __name__ == "__main__":
    print(run())
