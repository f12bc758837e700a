"""What a planner run returns: its completed episodes and the ones that failed (a timeout, a node's error).

A failed episode does not end the run: the planner reports it with its reason and the steps it had, and
goes on with the next episode; the summary counts the failures and the command exits non-zero.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from .records import GraphEpisode, GraphStep


@dataclass(frozen=True)
class FailedEpisode:
    """An episode that stopped with a StepError: its reason and the steps recorded before it."""

    episode: int
    seed: int
    reason: str
    steps: tuple[GraphStep, ...] = ()


class EpisodeList(list[GraphEpisode]):
    """The completed episodes of a run, in order (a list, as before); ``failures``: the failed ones, and
    ``not_run``: how many planned episodes were not started (the graph was gone after a failure)."""

    def __init__(self, episodes: Iterable[GraphEpisode] = ()) -> None:
        super().__init__(episodes)
        self.failures: list[FailedEpisode] = []
        self.not_run = 0

    @property
    def ok(self) -> bool:
        """Every planned episode ran to its decision."""
        return not self.failures and not self.not_run
