"""Termination of a recognition episode (paper 2.1): class certainty >= threshold or t >= T_max."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .types import Belief

__all__ = ["Termination", "TerminationDecision"]


@dataclass(frozen=True)
class TerminationDecision:
    done: bool
    reason: str  # "certainty", "t_max" or "" (go on)
    top_class: int  # index of the most probable class (Eq. 16)
    certainty: float  # its probability (Eq. 37), in [1/k, 1]


class Termination:
    """Stop when the most probable class reaches ``threshold`` (default 0.9) or after ``t_max`` views.

    ``threshold`` must lie in (1/k, 1] for k classes (a threshold <= 1/k would stop at once): it is
    checked here when ``n_classes`` is given, otherwise at the first ``check``. ``t`` in ``check`` is
    the number of views fused so far (1 after the first image); ``t >= t_max`` ends the episode.
    When both hold the reason is "certainty".
    """

    def __init__(self, threshold: float = 0.9, t_max: int = 8, n_classes: int | None = None) -> None:
        if not (np.isfinite(threshold) and 0.0 < float(threshold) <= 1.0):
            raise ValueError(f"termination threshold must be in (1/k, 1] for k classes, got {threshold}")
        if int(t_max) != t_max or int(t_max) < 1:
            raise ValueError(f"t_max must be an integer >= 1 (views per episode), got {t_max}")
        self.threshold = float(threshold)
        self.t_max = int(t_max)
        if n_classes is not None:
            self._check_k(int(n_classes))

    def _check_k(self, k: int) -> None:
        if k < 1:
            raise ValueError(f"the number of classes must be >= 1, got {k}")
        if k > 1 and not self.threshold > 1.0 / k:
            raise ValueError(f"termination threshold must be in (1/k, 1] = ({1.0 / k:.4g}, 1] for k={k} classes, "
                             f"got {self.threshold}")

    def check(self, belief: Belief, t: int) -> TerminationDecision:
        probs = belief.class_probabilities()
        self._check_k(belief.n_classes)
        top = int(np.argmax(probs))
        certainty = float(probs[top] / probs.sum())
        if certainty >= self.threshold:
            return TerminationDecision(True, "certainty", top, certainty)
        if int(t) >= self.t_max:
            return TerminationDecision(True, "t_max", top, certainty)
        return TerminationDecision(False, "", top, certainty)

    def config(self) -> dict[str, float | int]:
        return {"threshold": self.threshold, "t_max": self.t_max}
