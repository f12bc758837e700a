"""The cost-aware greedy baseline: expected information gain minus lambda x expected arm travel."""
from __future__ import annotations

import numpy as np

from ..protocols import PredictiveObservationModel
from ..types import Belief
from .base import MoveSet, TravelEstimate, expected_travel, first_best, wrap_move
from .info_gain import InformationGainPolicy

__all__ = ["InformationGainCostPolicy", "TravelEstimate"]


class InformationGainCostPolicy(InformationGainPolicy):
    """One-step look-ahead with the price of motion: the candidate move (``InformationGainPolicy.candidates``)
    maximising ``G(a) - lambda * T(a)``.

    ``G(a) = H(now) - E[H(next) | a]`` is the expected information gain (nats) of the information-gain baseline
    (its ``target``: the class distribution by default, Eq. 16), ``T(a)`` the expected joint-space travel of the
    move (rad, ``travel``: e.g. ``core.travel.ExpectedTravel`` from the belief's pose estimate of the most probable
    class) and ``lambda`` = ``travel_cost_per_rad`` (nats per radian; the scenario's reward term of the same
    name). ``lambda = 0`` chooses as ``info_gain`` does (``H(now)`` is the same for every candidate). Ties and
    near-ties (1e-9) go to the first candidate. With a move set ``allowed`` only its moves are candidates
    (``InformationGainPolicy.candidates``).
    """

    name = "info_gain_cost"

    def __init__(self, observation_model: PredictiveObservationModel, travel: TravelEstimate,
                 travel_cost_per_rad: float, **knobs: object) -> None:
        super().__init__(observation_model, **knobs)  # type: ignore[arg-type]
        if not (np.isfinite(travel_cost_per_rad) and travel_cost_per_rad >= 0):
            raise ValueError(f"travel_cost_per_rad must be >= 0 (nats per radian of travel), got {travel_cost_per_rad}")
        self.travel = travel
        self.travel_cost_per_rad = float(travel_cost_per_rad)

    def scores(self, belief: Belief, rng: np.random.Generator,
               allowed: MoveSet | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Candidates (C, D) (within ``allowed`` when given), expected information gain (C,) and expected travel
        (C,) of each."""
        cands, ent = self.expected_entropies(belief, rng, allowed)
        if self.target == "class":
            p = belief.class_probabilities() / belief.weights.sum()
        else:
            p = belief.weights / belief.weights.sum()
        nz = p[p > 0]
        gain = float(-(nz * np.log(nz)).sum()) - ent
        return cands, gain, expected_travel(self.travel, belief, cands)

    def select(self, belief: Belief, rng: np.random.Generator, allowed: MoveSet | None = None) -> np.ndarray:
        cands, gain, travel = self.scores(belief, rng, allowed)
        return wrap_move(cands[first_best(gain - self.travel_cost_per_rad * travel, maximise=True)])
