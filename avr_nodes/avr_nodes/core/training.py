"""Reinforcement-learning training (paper 5.1): random episodes -> experience base of (s_t, a_t, R_t).

``N_R`` episodes per class, each ``T_max`` views (``run_to_t_max``), random moves (``RandomPolicy``), the same
episode runner as evaluation. After each move the chosen reward r_{t+1} is computed on the fused belief;
the return ``R_t = sum_n gamma^n r_{t+n+1}`` (Eq. 19) runs to the end of the episode. The triple stores
the belief *before* the move (s_t), the commanded move a_t and R_t.

Where a training episode ends (``returns``, the scenario's ``train_returns``; ``TRAIN_RETURNS``):

- ``t_max`` (default): at T_max views, also past the class certainty (4 x 10 x 7 = 280 pairs on cups).
- ``terminal``: at the first terminal state (class certainty >= the threshold, Eq. 32's terminal state) or at
  T_max, as the paper's termination component does "in both reinforcement learning training and evaluation"
  (paper 2.1; 6.2: "the episode is terminated accordingly"): the moves after it are not stored and their rewards
  enter no return; each remaining step up to T_max earns the reward's goal value instead (``Reward.goal``: 0 for the
  entropy and end-value rewards, so with gamma = 1 R_t sums the rewards up to the terminal state; 1 for the certainty
  rewards, whose positive rewards would otherwise make an early end look worse than a late one). The episodes still run to
  T_max (both rules see the same random draws); an episode certain at its first view stores no pair.
- ``terminal_shortfall`` (beyond the paper): ends as ``terminal``, but every reward counts by what it falls short
  of the goal, ``r - goal`` up to the terminal view and 0 after it, so ``R_t = -sum_n gamma^n (goal - r_{t+n+1})``.
  The same as ``terminal`` for the rewards whose goal is 0 (entropy, end value). For the certainty rewards
  ``terminal`` gives a stored state the more return the more steps it has left (each earns >= 1 / k), and with
  gamma near 1 a move that keeps the belief looking like an early, uncertain one wins; by the shortfall an
  early state is worth less than a late one, as with the entropy reward. With gamma = 0 both give the same moves
  (Eq. 22's normalised kernel mean shifts by the constant goal).

Start poses are uniform: azimuth in [0, 360), elevation in the band (2-D; with view limits that set an elevation
band, in the allowed band: ``random_start_pose(..., limits)``).

**Reachable views**: the training episodes run on the same ``run_episode`` as evaluation, so on an environment with
view limits (``RenderEnvironment(limits=...)``) the random moves are drawn from the allowed moves of each step
(``RandomPolicy.select(..., allowed=env.allowed_moves())``): the base holds the moves the arm can make.

**Randomness per episode**: training episode (class c, episode e) draws everything (start pose, motion
and image noise, filter noise, random moves, a renderer's own noise) from ``training_seed(seed, c, e)`` alone
(the streams of ``core.seeds.episode_seeds``), so the N_R x classes episodes can run anywhere and in any order
(``experiment``'s backends spread them) and give the same base as :func:`train_experience` in one process. A
finished episode travels as a :class:`TrainingEpisode` (its beliefs in float32, as the base stores them).
"""
from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .episode import EpisodeResult, run_episode
from .experience import ExperienceBase, discounted_returns
from .policy import RandomPolicy
from .progress import bar as progress_bar
from .protocols import ObservationModel, RewardFunction, Seeded, SeededEnvironment, SeededFilter, TerminationRule
from .seeds import episode_seeds
from .types import Belief, PoseSpace
from .views import ViewLimits

log = logging.getLogger(__name__)

#: the first spawn-key entry of every training episode's seed (evaluation episodes have (class, episode) only)
TRAINING_STREAM = 1

#: where a training episode ends (module doc); the first is the default
TRAIN_RETURNS = ("t_max", "terminal", "terminal_shortfall")


def ends_at_terminal(returns: str) -> bool:
    """Whether a training episode of this rule ends at its first terminal view (needs per-view terminal flags)."""
    return returns in ("terminal", "terminal_shortfall")


def random_start_pose(space: PoseSpace, rng: np.random.Generator, limits: ViewLimits | None = None) -> np.ndarray:
    """A uniform start pose: azimuth in [0, 360), elevation (2-D) in the band, or in the allowed band of ``limits``
    (``ViewLimits.band``); the same two draws either way."""
    az = rng.uniform(0.0, 360.0)
    if space.dims == 1:
        return np.array([az])
    lo, hi = space.elevation_range if limits is None else limits.band(space)
    return np.array([az, rng.uniform(lo, hi)])


@dataclass
class TrainingParts:
    """What a training episode runs on (built once, reseeded per episode): the environment and the filter draw
    from their ``rng``, and so does every object in ``reseed`` (e.g. a renderer's noise)."""

    env: SeededEnvironment
    observation_model: ObservationModel
    filter: SeededFilter
    reward: RewardFunction
    termination: TerminationRule
    reseed: tuple[Seeded, ...] = ()


@dataclass(frozen=True)
class TrainingEpisode:
    """One finished training episode, as plain arrays (it crosses processes): the belief after each of its V views
    (``classes`` (V, M) int16, ``poses`` (V, M, D) float32, ``weights`` (V, M) float32), the V - 1 moves and their
    rewards, per view whether it reached the class certainty (``terminal``), and each move's travel (rad, None
    without an arm)."""

    class_index: int
    classes: np.ndarray
    poses: np.ndarray
    weights: np.ndarray
    moves: np.ndarray
    rewards: np.ndarray
    terminal: np.ndarray
    travel: np.ndarray | None = None

    def beliefs(self, class_names: Sequence[str], space: PoseSpace) -> list[Belief]:
        return [Belief(tuple(class_names), self.classes[v], self.poses[v], self.weights[v], space)
                for v in range(len(self.classes))]


def training_seed(seed: int, class_index: int, episode: int) -> np.random.SeedSequence:
    """The randomness of training episode ``episode`` of class ``class_index`` (module doc)."""
    return np.random.SeedSequence(entropy=int(seed), spawn_key=(TRAINING_STREAM, int(class_index), int(episode)))


def run_training_episode(parts: TrainingParts, class_index: int, seed: np.random.SeedSequence,
                         run_to_t_max: bool = True) -> TrainingEpisode:
    """One training episode (random moves, the reward per move) on ``parts``, all its randomness from ``seed``."""
    seeds = episode_seeds(seed, n_extra=len(parts.reseed))
    parts.env.rng = np.random.default_rng(seeds.environment)
    parts.filter.rng = np.random.default_rng(seeds.filter)
    for obj, ss in zip(parts.reseed, seeds.extra):
        obj.rng = np.random.default_rng(ss)
    start = random_start_pose(parts.env.space, np.random.default_rng(seeds.start), getattr(parts.env, "limits", None))
    res = run_episode(parts.env, parts.observation_model, parts.filter, RandomPolicy(), parts.termination,
                      int(class_index), start, np.random.default_rng(seeds.policy), run_to_t_max=run_to_t_max,
                      reward=parts.reward, keep_beliefs=True)
    return training_episode_of(res, parts.termination)


def training_episode_of(res: EpisodeResult, termination: TerminationRule) -> TrainingEpisode:
    """A finished core episode (run with ``keep_beliefs=True`` and a reward) as a :class:`TrainingEpisode`."""
    beliefs = [s.belief for s in res.steps]
    if any(b is None for b in beliefs):
        raise ValueError("a training episode needs a belief snapshot per view: run it with keep_beliefs=True")
    bs = [b for b in beliefs if b is not None]
    moved = [s.travel_rad for s in res.steps[1:]]
    d = bs[0].space.dims
    return TrainingEpisode(
        int(res.class_index), np.stack([b.classes for b in bs]).astype(np.int16),
        np.stack([b.poses for b in bs]).astype(np.float32), np.stack([b.weights for b in bs]).astype(np.float32),
        np.array([np.asarray(s.action, dtype=np.float64) for s in res.steps[1:]]).reshape(-1, d),
        np.asarray(res.rewards, dtype=np.float64).reshape(-1),
        np.array([termination.check(b, s.t).reason == "certainty" for b, s in zip(bs, res.steps)]),
        None if not moved or any(v is None for v in moved) else np.array(moved, dtype=np.float64))


def experience_from_training(episodes: Sequence[TrainingEpisode], class_names: Sequence[str], space: PoseSpace,
                             gamma: float, config: Mapping[str, Any] | None = None,
                             returns: str = "t_max", goal_reward: float | None = None) -> ExperienceBase:
    """The experience base of finished training episodes (in their order; ``returns``: where an episode ends, the
    module doc; ``goal_reward``: ``experience_from_sequences``). The moves' travel is stored when every episode has
    it."""
    rule = _check_returns(returns)
    if rule != "t_max":
        config = {**(config or {}), "train_returns": rule}
    travel = [e.travel for e in episodes]
    return experience_from_sequences(
        ((ep, e.beliefs(class_names, space)[:-1], list(e.moves), e.rewards) for ep, e in enumerate(episodes)),
        gamma, config, [list(e.terminal) for e in episodes] if ends_at_terminal(rule) else None,
        [list(t) for t in travel if t is not None] if all(t is not None for t in travel) else None, goal_reward)


def train_experience(env: SeededEnvironment, observation_model: ObservationModel, filter: SeededFilter,
                     reward: RewardFunction, termination: TerminationRule,
                     n_episodes_per_class: int, gamma: float, rng: int | np.random.Generator,
                     config: Mapping[str, Any] | None = None, run_to_t_max: bool = True,
                     progress: bool = True, returns: str = "t_max", reseed: tuple[Seeded, ...] = ()) -> ExperienceBase:
    """Run the training episodes in this process and return the experience base (``config`` is stored with it;
    ``returns``: where an episode ends, see the module doc). ``rng``: the training seed (a Generator gives one
    draw of it); each episode's randomness is ``training_seed(seed, class, episode)``."""
    if int(n_episodes_per_class) < 1:
        raise ValueError(f"n_train_episodes (N_R) must be >= 1, got {n_episodes_per_class}")
    if not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
    if termination.t_max < 2:
        raise ValueError(f"t_max must be >= 2 for training (at least one move per episode), got {termination.t_max}")
    _check_returns(returns)
    seed = int(rng.integers(2**63 - 1)) if isinstance(rng, np.random.Generator) else int(rng)
    parts = TrainingParts(env, observation_model, filter, reward, termination, tuple(reseed))
    jobs = [(c, e) for c in range(len(env.class_names)) for e in range(int(n_episodes_per_class))]
    episodes = [run_training_episode(parts, c, training_seed(seed, c, e), run_to_t_max)
                for c, e in progress_bar(jobs, enabled=progress, desc="training episodes", unit="episode")]
    base = experience_from_training(episodes, env.class_names, env.space, gamma, config, returns,
                                    float(getattr(reward, "goal", 0.0)))
    log.info("trained experience base: %d episodes, %d triples, Q in [%.3g, %.3g]", len(episodes), base.size,
             float(base.q.min()), float(base.q.max()))
    return base


Episode = tuple[int, Sequence[Belief | None], Sequence[np.ndarray | None], Sequence[float] | np.ndarray]


def _check_returns(returns: object) -> str:
    if returns not in TRAIN_RETURNS:
        raise ValueError(f"train_returns must be one of {', '.join(TRAIN_RETURNS)}, got {returns!r}")
    return str(returns)


def first_terminal_view(terminal: Sequence[bool]) -> int | None:
    """Index of the first terminal view of an episode (``terminal[j]``: view j + 1 reached the class certainty),
    None when there is none: with ``train_returns: terminal`` the episode keeps its moves 0 .. j - 1."""
    for j, flag in enumerate(terminal):
        if flag:
            return j
    return None


def experience_from_sequences(episodes: Iterable[Episode],
                              gamma: float, config: Mapping[str, Any] | None = None,
                              terminal: Iterable[Sequence[bool]] | None = None,
                              travel: Iterable[Sequence[float]] | None = None,
                              goal_reward: float | None = None) -> ExperienceBase:
    """The (s_t, a_t, R_t) triples of episodes given as ``(episode_id, beliefs, moves, rewards)``.

    ``beliefs[t]`` is the belief after view t + 1 (s_t), ``moves[t]`` the move made from it (a_t), ``rewards[t]``
    the reward r_{t+1} of that move; Eq. 19 within each episode: ``R_t = sum_n gamma^n r_{t+n+1}``. The one
    place both the core's training and the nodes' training mode (``planner --mode train``) build their bases.

    The rule is ``config["train_returns"]`` (missing: ``t_max``, module doc). With ``terminal``, ``terminal``
    gives per episode one flag per view (len(moves) + 1; view j terminal: the class certainty reached): each
    episode ends at its first terminal view (``first_terminal_view``) before Eq. 19 is summed, each of its remaining
    steps up to T_max earning ``goal_reward`` (``core.rewards.Reward.goal``: 1 for the certainty rewards, whose
    positive rewards would otherwise make an early end look worse than a late one; 0: nothing). ``travel`` (optional)
    gives per episode each move's joint-space travel (rad, one per move): stored with the pairs
    (``ExperienceBase.travel``), for a policy that prices its own move (``policy.kernel_q``).
    ``goal_reward`` None: the config's ``terminal_goal_reward`` (missing: 0); a value is recorded in the config
    (when not 0) and must agree with a value the config already states. ``terminal_shortfall``: each reward up to
    the terminal view counts as ``r - goal_reward``, each step after it 0 (module doc).
    """
    if not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
    rule = _check_returns((config or {}).get("train_returns", "t_max"))
    if ends_at_terminal(rule) and terminal is None:
        raise ValueError(f"train_returns is {rule!r} but the episodes come without their terminal flags (one per "
                         "view): pass terminal=..., or train with train_returns: t_max")
    stated = (config or {}).get("terminal_goal_reward")
    goal = float(goal_reward) if goal_reward is not None else float(stated or 0.0)
    if stated is not None and goal_reward is not None and float(stated) != float(goal_reward):
        raise ValueError(f"goal_reward {goal_reward} disagrees with the config's terminal_goal_reward {stated}: the "
                         "base would say another rule than it was built with")
    if goal and ends_at_terminal(rule):
        config = {**(config or {}), "terminal_goal_reward": goal}
    shortfall = rule == "terminal_shortfall"
    flags = iter(terminal) if ends_at_terminal(rule) and terminal is not None else None
    travels = None if travel is None else iter(travel)
    pair_travel: list[float] = []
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
        end = None
        if flags is not None:
            views = list(next(flags, ()))
            if len(views) != r.size + 1:
                raise ValueError(f"episode {ep}: {len(views)} terminal flags for {r.size + 1} views (one per view)")
            end = first_terminal_view(views)
            if shortfall:  # what each reward falls short of the goal; nothing is missing after the goal
                r = r - goal if end is None else np.concatenate([r[:end] - goal, np.zeros(r.size - end)])
            elif end is not None:
                r = np.concatenate([r[:end], np.full(r.size - end, goal)])
        if travels is not None:
            moved = np.asarray(list(next(travels, ())), dtype=np.float64).reshape(-1)
            if moved.size != len(moves):
                raise ValueError(f"episode {ep}: {moved.size} travel values for {len(moves)} moves (one per move)")
            pair_travel.extend(float(v) for v in moved[:r.size if end is None else end])
        big_r = discounted_returns(r, float(gamma))
        for t in range(r.size if end is None else end):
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
                                      np.array(steps), config, None if travels is None else np.array(pair_travel))


def experience_from_episodes(results: list[EpisodeResult], gamma: float,
                             config: Mapping[str, Any] | None = None,
                             termination: TerminationRule | None = None) -> ExperienceBase:
    """The (s_t, a_t, R_t) triples of finished core episodes (run with ``keep_beliefs=True`` and a reward).

    s_t is the belief before move a_t (see ``experience_from_sequences``). ``termination``: each episode ends at
    its first view this rule calls the class certainty (``train_returns: terminal``; ``config`` records it).
    """
    if termination is not None:
        config = {**(config or {}), "train_returns": "terminal"}
    terminal = None if termination is None else [
        [s.belief is not None and termination.check(s.belief, s.t).reason == "certainty" for s in res.steps]
        for res in results]
    # each move's travel, when the environment reported it for every move (an arm scenario)
    reported = all(s.travel_rad is not None for res in results for s in res.steps[1:])
    travel = [[float(s.travel_rad or 0.0) for s in res.steps[1:]] for res in results] if reported else None
    return experience_from_sequences(
        ((ep, [s.belief for s in res.steps[:-1]], [s.action for s in res.steps[1:]], res.rewards)
         for ep, res in enumerate(results)), gamma, config, terminal, travel)
