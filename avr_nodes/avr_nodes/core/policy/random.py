"""The uniform random policy: the training policy (paper 5.1) and the unplanned baseline."""
from __future__ import annotations

import numpy as np

from ..types import Belief
from .base import MoveSet, uniform_moves, wrap_move

__all__ = ["RandomPolicy"]


class RandomPolicy:
    """Uniform random move within the action bounds, or from the allowed moves (``MoveSet.sample``)."""

    name = "random"

    def select(self, belief: Belief, rng: np.random.Generator, allowed: MoveSet | None = None) -> np.ndarray:
        return wrap_move(uniform_moves(belief, rng, 1, allowed)[0])
