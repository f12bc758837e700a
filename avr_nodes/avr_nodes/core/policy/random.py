"""The uniform random policy: the training policy (paper 5.1) and the unplanned baseline."""
from __future__ import annotations

import numpy as np

from ..types import Belief
from .base import uniform_moves, wrap_move

__all__ = ["RandomPolicy"]


class RandomPolicy:
    """Uniform random move within the action bounds."""

    name = "random"

    def select(self, belief: Belief, rng: np.random.Generator) -> np.ndarray:
        return wrap_move(uniform_moves(belief, rng, 1)[0])
