"""Benchmark of the kernel-Q policy decision time (issue 4); not a test.

Synthetic inputs shaped like the paper's scenarios: 1-D, M=1440 particles, 280 stored pairs
(cups 6.1: 4 classes x N_R=10 x 7 moves); 2-D, M=6720, 700 pairs (figures 6.2: 4 x 25 x 7).
Stored states and queried beliefs come from one family (pose clusters per class, see
``synthetic_belief``), as training and evaluation states do; the stored Q rewards moves that bring the
cluster to an "informative" azimuth (so Q-hat has a clear optimum). Both backends use D = 10.

Figures: policy_decision_ms_1d / _2d (fast backend, median over decisions; 1-D: the default sub-grid
refinement), policy_decision_ms_1d_faithful (same 1-D inputs, Parzen + Monte Carlo), policy_speedup_1d
(faithful / fast median), policy_agreement_1d (share of decisions where both backends choose moves within
2 degrees); policy_decision_cpu_ms_1d/_2d: the same decisions in process CPU time (informative when other
jobs load the machine). Measured in the same run, the refinement before/after:
policy_decision_ms_1d_nelder_mead (the former Nelder-Mead refinement, ``refine="nelder-mead"``),
policy_refine_speedup_1d (Nelder-Mead / sub-grid median), policy_refine_agreement_1d (share of decisions
within 0.5 degrees of each other); policy_decision_ms_1d_before (the former rule as a whole: Nelder-Mead in
double precision), policy_speedup_1d_vs_before and policy_agreement_1d_vs_before (moves within 0.5 degrees).

Information gain (cups-shaped 1-D Gaussian model, 4 classes x 360 views, N_c = 10, full covariance, M = 1440,
12 candidates x 16 hypotheses x 256 support particles): policy_info_gain_decision_ms_1d (batched look-ahead,
the default), policy_info_gain_decision_ms_1d_loop (one observation at a time, ``batched=False``, as before),
policy_info_gain_speedup_1d (loop / batched median), policy_info_gain_agreement_1d (share of identical moves).

Fast against faithful over many states (issue 17): policy_agreement_1d_5deg, the share of ``n_agreement``
(default 50) decisions, on states of their own, where the fast backend (grid + sub-grid) and the faithful one
(Parzen + Monte Carlo EKL, Eq. 30, random search + Nelder-Mead simplex, Eq. 23) choose moves within 5 degrees;
policy_agreement_states, the number of those states.

The faithful backend's tabulated Parzen densities (``python bench/bench_policy.py --faithful-table``, not in
``run()``: the exact path takes about a minute a decision): at the cups' 30-degree window, where the k-d tree's
cutoff prunes nothing, policy_faithful_exact_ms_w30 and policy_faithful_table_ms_w30 (median over
``n_table`` states, the same inputs), policy_faithful_table_speedup_w30 (exact / table) and
policy_faithful_table_agreement_w30 (share of moves within 0.5 degrees of each other).

``--quick`` (``run(quick=True)``): the same bases and belief sizes, the fewest decisions that give every figure
(one decision of each kind: fast, faithful, two-dimensional, information gain, one agreement state).

    .venv/bin/python bench/bench_policy.py [--quick] [--faithful-table]
"""
from __future__ import annotations

import argparse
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
from avr_nodes.core.fusion import ParticleFilter  # noqa: E402
from avr_nodes.core.likelihood import GaussianLikelihood  # noqa: E402
from avr_nodes.core.model_build import build_model  # noqa: E402
from avr_nodes.core.policy import InformationGainPolicy, KernelQConfig, KernelQPolicy  # noqa: E402
from avr_nodes.core.types import Belief, PoseSpace  # noqa: E402

CLASSES = ("c0", "c1", "c2", "c3")
FIGURES = ("policy_decision_ms_1d", "policy_decision_ms_1d_nelder_mead", "policy_refine_speedup_1d",
           "policy_refine_agreement_1d", "policy_decision_ms_1d_before", "policy_speedup_1d_vs_before",
           "policy_agreement_1d_vs_before", "policy_decision_ms_2d", "policy_decision_ms_1d_faithful",
           "policy_speedup_1d", "policy_agreement_1d", "policy_decision_cpu_ms_1d", "policy_decision_cpu_ms_2d",
           "policy_info_gain_decision_ms_1d", "policy_info_gain_decision_ms_1d_loop", "policy_info_gain_speedup_1d",
           "policy_info_gain_agreement_1d", "policy_agreement_1d_5deg", "policy_agreement_states")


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


def _synthetic_render(class_name: str, pose: np.ndarray) -> np.ndarray:
    """A 24 x 24 image varying smoothly with the azimuth; classes 0/1 and 2/3 alike except near 0 / 180."""
    k = CLASSES.index(class_name)
    t = np.deg2rad(float(np.asarray(pose).reshape(-1)[0]))
    y, x = np.mgrid[0:24, 0:24] / 24.0
    img = 0.5 + 0.2 * np.cos(2 * np.pi * x + t) * np.sin(2 * np.pi * y - t)
    mark = np.exp(-0.5 * ((np.rad2deg(t) - (0.0 if k < 2 else 180.0) + 180.0) % 360.0 - 180.0) ** 2 / 30.0 ** 2)
    img = img + (0.15 if k % 2 else -0.15) * mark * np.cos(6 * np.pi * x)
    return np.clip(np.round(img * 255), 0, 255).astype(np.uint8)


def _info_gain(n: int, seed: int) -> dict[str, float]:
    s1 = PoseSpace(1)
    model = build_model(_synthetic_render, CLASSES, s1, np.arange(0.0, 360.0, 1.0), n_components=10, n_noisy=12,
                        noise_sigma=0.02, max_shift=0, pooling=0.5, rng=seed, progress=False)
    lik = GaussianLikelihood(model, variance_floor=0.05)
    beliefs = []
    for i in range(n):
        pf = ParticleFilter(CLASSES, s1, 1440, motion_sigma=1.0, rng=seed + i)
        f = lik.observe(_synthetic_render(CLASSES[i % 4], [37.0 * i % 360.0]))
        pf.step(None, lambda c, p, _f=f: lik.log_likelihood(_f, c, p))
        beliefs.append(pf.belief)
    fast = InformationGainPolicy(lik)
    slow = InformationGainPolicy(lik, batched=False)
    fast.select(beliefs[0], np.random.default_rng(0))  # warm-up
    t_fast, m_fast, t_slow, m_slow = [], [], [], []
    for i, b in enumerate(beliefs):
        t0 = time.perf_counter()
        m_fast.append(fast.select(b, np.random.default_rng(seed + i)))
        t_fast.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        m_slow.append(slow.select(b, np.random.default_rng(seed + i)))
        t_slow.append(time.perf_counter() - t0)
    fast_ms, slow_ms = 1e3 * float(np.median(t_fast)), 1e3 * float(np.median(t_slow))
    return {"policy_info_gain_decision_ms_1d": fast_ms, "policy_info_gain_decision_ms_1d_loop": slow_ms,
            "policy_info_gain_speedup_1d": slow_ms / fast_ms,
            "policy_info_gain_agreement_1d": float(np.mean([np.array_equal(a, b) for a, b in zip(m_fast, m_slow)]))}


def _agreement(base: ExperienceBase, n: int, seed: int, tol: float = 5.0) -> dict[str, float]:
    """Fast and faithful decisions on ``n`` states of their own (D = 10, as above): share within ``tol`` degrees."""
    rng = np.random.default_rng(seed + 17)
    queries = [synthetic_belief(rng, base.space, 1440)[0] for _ in range(n)]
    fast = KernelQPolicy(base, KernelQConfig(kernel_width=10.0, ekl="fast"))
    faithful = KernelQPolicy(base, KernelQConfig(kernel_width=10.0, ekl="faithful"))
    _, m_fast = _decide(fast, queries, seed)
    _, m_faith = _decide(faithful, queries, seed)
    near = [abs(((a[0] - b[0]) + 180.0) % 360.0 - 180.0) <= tol for a, b in zip(m_fast, m_faith)]
    return {"policy_agreement_1d_5deg": float(np.mean(near)), "policy_agreement_states": float(n)}


def run(quick: bool = False, n_fast: int = 20, n_faithful: int = 8, seed: int = 0, n_info_gain: int = 8,
        n_agreement: int = 50, n_2d: int | None = None) -> dict[str, float]:
    """Every figure of the module docstring but the faithful tables; ``quick``: the fewest decisions that give
    them (``n_2d``: the two-dimensional decisions, default max(5, n_fast // 2))."""
    if quick:
        n_fast, n_faithful, n_info_gain, n_agreement, n_2d = 1, 1, 1, 1, 1
    rng = np.random.default_rng(seed)
    s1 = PoseSpace(1)
    base1 = synthetic_base(rng, s1, 1440, 280)
    queries1 = [synthetic_belief(rng, s1, 1440)[0] for _ in range(n_fast)]
    fast1 = KernelQPolicy(base1, KernelQConfig(kernel_width=10.0, ekl="fast"))
    nm1 = KernelQPolicy(base1, KernelQConfig(kernel_width=10.0, ekl="fast", refine="nelder-mead"))
    before1 = KernelQPolicy(base1, KernelQConfig(kernel_width=10.0, ekl="fast", refine="nelder-mead",
                                                 single_precision=False))
    faith1 = KernelQPolicy(base1, KernelQConfig(kernel_width=10.0, ekl="faithful"))
    _decide(fast1, queries1[:2], seed)  # warm-up
    _decide(nm1, queries1[:2], seed)
    _decide(before1, queries1[:2], seed)
    cpu1: list[float] = []
    t_fast, m_fast = _decide(fast1, queries1, seed, cpu1)
    t_nm, m_nm = _decide(nm1, queries1, seed)
    t_before, m_before = _decide(before1, queries1, seed)
    t_faith, m_faith = _decide(faith1, queries1[:n_faithful], seed)
    agree = [abs(((a[0] - b[0]) + 180.0) % 360.0 - 180.0) <= 2.0 for a, b in zip(m_fast, m_faith)]

    s2 = PoseSpace(2)
    base2 = synthetic_base(rng, s2, 6720, 700)
    queries2 = [synthetic_belief(rng, s2, 6720)[0] for _ in range(max(5, n_fast // 2) if n_2d is None else n_2d)]
    fast2 = KernelQPolicy(base2, KernelQConfig(kernel_width=10.0, ekl="fast"))
    _decide(fast2, queries2[:1], seed)
    cpu2: list[float] = []
    t_fast2, _ = _decide(fast2, queries2, seed, cpu2)

    fast_ms = 1e3 * float(np.median(t_fast))
    faith_ms = 1e3 * float(np.median(t_faith))
    nm_ms = 1e3 * float(np.median(t_nm))
    near = [abs(((a[0] - b[0]) + 180.0) % 360.0 - 180.0) <= 0.5 for a, b in zip(m_fast, m_nm)]
    return {
        "policy_decision_ms_1d": fast_ms,
        "policy_decision_ms_1d_nelder_mead": nm_ms,
        "policy_refine_speedup_1d": nm_ms / fast_ms,
        "policy_refine_agreement_1d": float(np.mean(near)),
        "policy_decision_ms_1d_before": 1e3 * float(np.median(t_before)),
        "policy_speedup_1d_vs_before": float(np.median(t_before)) / float(np.median(t_fast)),
        "policy_agreement_1d_vs_before": float(np.mean([abs(((a[0] - b[0]) + 180.0) % 360.0 - 180.0) <= 0.5
                                                        for a, b in zip(m_fast, m_before)])),
        "policy_decision_ms_2d": 1e3 * float(np.median(t_fast2)),
        "policy_decision_ms_1d_faithful": faith_ms,
        "policy_speedup_1d": faith_ms / fast_ms,
        "policy_agreement_1d": float(np.mean(agree)),
        # process CPU time of the same decisions (wall time inflates when other jobs share the 2 cores)
        "policy_decision_cpu_ms_1d": 1e3 * float(np.median(cpu1)),
        "policy_decision_cpu_ms_2d": 1e3 * float(np.median(cpu2)),
        **_info_gain(n_info_gain, seed),
        **_agreement(base1, n_agreement, seed),
    }


def faithful_table(n_table: int = 3, seed: int = 0, window: float = 30.0) -> dict[str, float]:
    """The faithful backend with exact Parzen sums against its tables (a sixteenth of the window), same inputs."""
    rng = np.random.default_rng(seed)
    s1 = PoseSpace(1)
    base = synthetic_base(rng, s1, 1440, 280)
    queries = [synthetic_belief(rng, s1, 1440)[0] for _ in range(n_table)]
    exact = KernelQPolicy(base, KernelQConfig(kernel_width=10.0, ekl="faithful", bandwidth=window))
    table = KernelQPolicy(base, KernelQConfig(kernel_width=10.0, ekl="faithful", bandwidth=window,
                                              parzen_table_step=window / 16))
    t_exact, m_exact = _decide(exact, queries, seed)
    t_table, m_table = _decide(table, queries, seed)
    near = [abs(((a[0] - b[0]) + 180.0) % 360.0 - 180.0) <= 0.5 for a, b in zip(m_exact, m_table)]
    tag = f"w{window:g}"
    return {f"policy_faithful_exact_ms_{tag}": 1e3 * float(np.median(t_exact)),
            f"policy_faithful_table_ms_{tag}": 1e3 * float(np.median(t_table)),
            f"policy_faithful_table_speedup_{tag}": float(np.median(t_exact)) / float(np.median(t_table)),
            f"policy_faithful_table_agreement_{tag}": float(np.mean(near))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the fewest decisions that give every figure (the CI smoke)")
    ap.add_argument("--faithful-table", action="store_true",
                    help="only the faithful backend's exact sums against its tables (about a minute a decision)")
    args = ap.parse_args(argv)
    figures = faithful_table(n_table=1 if args.quick else 3) if args.faithful_table else run(args.quick)
    for key, value in figures.items():
        print(f"{key:40s} {value:10.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
