"""Reinforcement-learning training (paper 5.1): random episodes -> experience base of (s_t, a_t, R_t).

``N_R`` episodes per class, each ``T_max`` views (``run_to_t_max``: the paper's 6.1 runs all steps; the
pair counts 4 x 10 x 7 = 280 and 4 x 25 x 7 = 700 follow), random moves (``RandomPolicy``), the same
episode runner as evaluation. After each move the chosen reward r_{t+1} is computed on the fused belief;
the return ``R_t = sum_n gamma^n r_{t+n+1}`` (Eq. 19) runs to the end of the episode. The triple stores
the belief *before* the move (s_t), the commanded move a_t and R_t.

Start poses are uniform: azimuth in [0, 360), elevation in the band (2-D).
"""
from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from .episode import EpisodeResult, run_episode
from .experience import ExperienceBase, discounted_returns
from .policy import RandomPolicy
from .progress import bar as progress_bar
from .protocols import BeliefFilter, Environment, ObservationModel, RewardFunction, TerminationRule
from .types import Belief, PoseSpace

log = logging.getLogger(__name__)


def random_start_pose(space: PoseSpace, rng: np.random.Generator) -> np.ndarray:
    az = rng.uniform(0.0, 360.0)
    if space.dims == 1:
        return np.array([az])
    lo, hi = space.elevation_range
    return np.array([az, rng.uniform(lo, hi)])


def train_experience(env: Environment, observation_model: ObservationModel, filter: BeliefFilter,
                     reward: RewardFunction, termination: TerminationRule,
                     n_episodes_per_class: int, gamma: float, rng: np.random.Generator,
                     config: Mapping[str, Any] | None = None, run_to_t_max: bool = True,
                     progress: bool = True) -> ExperienceBase:
    """Run the training episodes and return the experience base (``config`` is stored with it)."""
    if int(n_episodes_per_class) < 1:
        raise ValueError(f"n_train_episodes (N_R) must be >= 1, got {n_episodes_per_class}")
    if not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
    if termination.t_max < 2:
        raise ValueError(f"t_max must be >= 2 for training (at least one move per episode), got {termination.t_max}")
    policy = RandomPolicy()
    k = len(env.class_names)
    jobs = [(c, e) for c in range(k) for e in range(int(n_episodes_per_class))]
    results: list[EpisodeResult] = []
    for c, _ in progress_bar(jobs, enabled=progress, desc="training episodes", unit="episode"):
        results.append(run_episode(env, observation_model, filter, policy, termination, c,
                                   random_start_pose(env.space, rng), rng, run_to_t_max=run_to_t_max,
                                   reward=reward, keep_beliefs=True))
    base = experience_from_episodes(results, gamma, config)
    log.info("trained experience base: %d episodes, %d triples, Q in [%.3g, %.3g]", len(results), base.size,
             float(base.q.min()), float(base.q.max()))
    return base


Episode = tuple[int, Sequence[Belief | None], Sequence[np.ndarray | None], Sequence[float] | np.ndarray]


def experience_from_sequences(episodes: Iterable[Episode],
                              gamma: float, config: Mapping[str, Any] | None = None) -> ExperienceBase:
    """The (s_t, a_t, R_t) triples of episodes given as ``(episode_id, beliefs, moves, rewards)``.

    ``beliefs[t]`` is the belief after view t + 1 (s_t), ``moves[t]`` the move made from it (a_t), ``rewards[t]``
    the reward r_{t+1} of that move; Eq. 19 within each episode: ``R_t = sum_n gamma^n r_{t+n+1}``. The one
    place both the core's training and the nodes' training mode (``planner --mode train``) build their bases.
    """
    if not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
    beliefs: list[Belief] = []
    actions: list[np.ndarray] = []
    returns: list[float] = []
    episode_ids: list[int] = []
    steps: list[int] = []
    for ep, states, moves, rewards in episodes:
        r = np.asarray(rewards, dtype=np.float64).reshape(-1)
        if len(moves) != r.size or len(states) < r.size:
            raise ValueError(f"episode {ep}: {len(states)} beliefs, {len(moves)} moves and {r.size} rewards do not "
                             "match (one move and one reward per belief but the last)")
        if np.any(np.isnan(r)):
            raise ValueError(f"episode {ep} has moves without a reward: run it with a reward function")
        big_r = discounted_returns(r, float(gamma))
        for t in range(r.size):
            state, act = states[t], moves[t]
            if state is None or act is None:
                raise ValueError(f"episode {ep} step {t} has no belief snapshot: run it with keep_beliefs=True")
            beliefs.append(state)
            actions.append(np.asarray(act, dtype=np.float64))
            returns.append(float(big_r[t]))
            episode_ids.append(int(ep))
            steps.append(t)
    if not beliefs:
        raise ValueError("the episodes hold no (state, action, Q) triple: they ended before the first move")
    return ExperienceBase.from_triples(beliefs, np.array(actions), np.array(returns), np.array(episode_ids),
                                      np.array(steps), config)


def experience_from_episodes(results: list[EpisodeResult], gamma: float,
                             config: Mapping[str, Any] | None = None) -> ExperienceBase:
    """The (s_t, a_t, R_t) triples of finished core episodes (run with ``keep_beliefs=True`` and a reward).

    s_t is the belief before move a_t (see ``experience_from_sequences``).
    """
    return experience_from_sequences(
        ((ep, [s.belief for s in res.steps[:-1]], [s.action for s in res.steps[1:]], res.rewards)
         for ep, res in enumerate(results)), gamma, config)
