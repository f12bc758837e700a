"""The random streams of one recognition episode, split from its seed: one definition for every runner.

The experiment's core episode source, the node graph's planner and the tests that compare the two use the
same split, so an episode with a given seed draws the same start pose, motion and image noise, particle
filter noise and policy choices wherever it runs. ROS-free.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["EpisodeSeeds", "episode_seeds"]


@dataclass(frozen=True)
class EpisodeSeeds:
    """The streams of one episode: start pose, environment (motion and image noise), particle filter, policy,
    and ``extra`` further streams in order (e.g. for a renderer that draws its own noise)."""

    start: np.random.SeedSequence
    environment: np.random.SeedSequence
    filter: np.random.SeedSequence
    policy: np.random.SeedSequence
    extra: tuple[np.random.SeedSequence, ...] = ()

    def environment_seed(self) -> int:
        """The environment's stream as one int (it travels in the simulator's reset request)."""
        return int(self.environment.generate_state(1, np.uint32)[0])


def episode_seeds(seed: int | np.random.SeedSequence, n_extra: int = 0) -> EpisodeSeeds:
    """Split an episode's seed (an int, or the episode's ``SeedSequence``) into its streams: the first four
    children are start, environment, filter, policy (whatever ``n_extra`` is), then ``n_extra`` more."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))
    start, environment, filter_, policy, *extra = ss.spawn(4 + int(n_extra))
    return EpisodeSeeds(start, environment, filter_, policy, tuple(extra))
