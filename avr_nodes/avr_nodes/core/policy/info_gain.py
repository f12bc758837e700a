"""The information-gain baseline: a one-step look-ahead minimising the expected entropy of the next belief."""
from __future__ import annotations

import numpy as np

from ..protocols import BatchedLikelihood, PredictiveObservationModel
from ..types import Belief
from .base import MoveSet, check_allowed, first_best, move_bounds, wrap_move

__all__ = ["InformationGainPolicy"]


class InformationGainPolicy:
    """One-step look-ahead: minimise the expected entropy of the next belief (classic baseline).

    For each candidate move, ``n_hypotheses`` (class, pose) hypotheses drawn from the current belief
    predict the next observation (``observation_model.expected_features`` at the moved pose); the
    posterior of a resampled support of ``n_support`` particles given that observation
    (``observation_model.log_likelihood``) gives an entropy; its mean over the hypotheses is the
    expected entropy. ``target="class"``: entropy of the class probabilities (Eq. 16); ``"belief"``:
    entropy of the particle weights. Ties and near-ties (within 1e-9) go to the first candidate.
    Candidates (:meth:`candidates`): ``n_azimuth`` azimuth moves evenly around the circle (times ``n_elevation``
    elevation moves across the action bounds in 2-D); with a move set ``allowed`` (``core.views.MoveSet``) the
    ``n_azimuth`` azimuth moves are spread evenly over the set's azimuths, both ends included (the circle's grid
    when the set has every azimuth), and the elevation moves across the set's elevation interval: every candidate
    is an allowed move.
    ``batched`` (default): the hypotheses of a candidate in one ``log_likelihood_many`` call when the
    observation model has it (the core likelihoods do), the same entropies to rounding (1e-9 tested);
    otherwise, or with ``batched=False``, one ``log_likelihood`` call per hypothesis.
    """

    name = "info_gain"

    def __init__(self, observation_model: PredictiveObservationModel, n_azimuth: int = 12, n_elevation: int = 3,
                 n_hypotheses: int = 16, n_support: int = 256, target: str = "class", batched: bool = True) -> None:
        if target not in ("class", "belief"):
            raise ValueError(f"target must be 'class' or 'belief', got {target!r}")
        for nm, v in (("n_azimuth", n_azimuth), ("n_elevation", n_elevation), ("n_hypotheses", n_hypotheses),
                      ("n_support", n_support)):
            if int(v) < 1:
                raise ValueError(f"{nm} must be >= 1, got {v}")
        self.model = observation_model
        self.n_azimuth = int(n_azimuth)
        self.n_elevation = int(n_elevation)
        self.n_hypotheses = int(n_hypotheses)
        self.n_support = int(n_support)
        self.target = target
        self.batched = bool(batched)

    def candidates(self, belief: Belief, allowed: MoveSet | None = None) -> np.ndarray:
        """The candidate moves (C, D) (class docstring)."""
        allowed = check_allowed(belief, allowed)
        if allowed is None or allowed.full_azimuth:
            az = -180.0 + 360.0 * (np.arange(self.n_azimuth) + 1) / self.n_azimuth
        else:
            az = allowed.azimuth_grid(self.n_azimuth)
        if belief.space.dims == 1:
            return az[:, None]
        lo, hi = move_bounds(belief, allowed)
        if self.n_elevation > 1:
            el = np.linspace(lo[1], hi[1], self.n_elevation)
        else:
            el = np.array([0.0]) if allowed is None else np.clip(np.array([0.0]), lo[1], hi[1])
        aa, ee = np.meshgrid(az, el, indexing="ij")
        return np.column_stack([aa.ravel(), ee.ravel()])

    def expected_entropies(self, belief: Belief, rng: np.random.Generator,
                           allowed: MoveSet | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The candidates (C, D) (within ``allowed`` when given) and the expected entropy after each (C,)."""
        belief.validate()
        space = belief.space
        w = belief.weights / belief.weights.sum()
        sup = rng.choice(belief.size, size=self.n_support, p=w)
        hyp = rng.choice(belief.size, size=self.n_hypotheses, p=w)
        cands = self.candidates(belief, allowed)
        if self.batched and isinstance(self.model, BatchedLikelihood):
            return cands, self._expected_entropies_batched(belief, self.model, sup, hyp, cands)
        k = belief.n_classes
        out = np.empty(len(cands))
        for c, a in enumerate(cands):
            sup_poses = space.wrap(belief.poses[sup] + a)
            hyp_poses = space.wrap(belief.poses[hyp] + a)
            feats = np.asarray(self.model.expected_features(belief.classes[hyp], hyp_poses))
            ent = 0.0
            for h in range(self.n_hypotheses):
                ll = np.asarray(self.model.log_likelihood(feats[h], belief.classes[sup], sup_poses), dtype=np.float64)
                p = np.exp(ll - ll.max())
                p /= p.sum()
                if self.target == "class":
                    p = np.bincount(belief.classes[sup], weights=p, minlength=k)
                nz = p[p > 0]
                ent += float(-(nz * np.log(nz)).sum())
            out[c] = ent / self.n_hypotheses
        return cands, out

    def _expected_entropies_batched(self, belief: Belief, model: BatchedLikelihood, sup: np.ndarray,
                                    hyp: np.ndarray, cands: np.ndarray) -> np.ndarray:
        """The same expected entropies with the observations batched: the C x H predicted observations in
        one ``expected_features`` call, per candidate one ``log_likelihood_many`` call for its H observations
        at the moved support (the Gaussian evaluates Eq. 6 only at the model views the support needs), the
        entropies vectorised."""
        space = belief.space
        n_c, n_h = len(cands), self.n_hypotheses
        hyp_cls = belief.classes[hyp]
        sup_cls = belief.classes[sup]
        hyp_poses = space.wrap((belief.poses[hyp][None, :, :] + cands[:, None, :]).reshape(-1, space.dims))
        feats = np.asarray(self.model.expected_features(np.tile(hyp_cls, n_c), hyp_poses))
        ll = np.empty((n_c, n_h, sup.size))
        for c, a in enumerate(cands):
            ll[c] = model.log_likelihood_many(feats[c * n_h:(c + 1) * n_h], sup_cls, space.wrap(belief.poses[sup] + a))
        with np.errstate(invalid="ignore"):
            p = np.exp(ll - ll.max(axis=-1, keepdims=True))
        p /= p.sum(axis=-1, keepdims=True)
        if self.target == "class":
            onehot = (sup_cls[:, None] == np.arange(belief.n_classes)[None, :]).astype(np.float64)
            p = p @ onehot  # (C, H, K)
        with np.errstate(divide="ignore", invalid="ignore"):
            terms = np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0)
        return -terms.sum(axis=-1).mean(axis=-1)

    def select(self, belief: Belief, rng: np.random.Generator, allowed: MoveSet | None = None) -> np.ndarray:
        cands, ent = self.expected_entropies(belief, rng, allowed)
        return wrap_move(cands[first_best(ent, maximise=False)])
