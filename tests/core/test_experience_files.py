"""Experience bases checked on load for finite, sane content (issue 20, case 6).

A valid archive with damaged numbers (NaN poses or actions, negative weights, class indices out of range,
shapes that disagree with each other or with the recorded ``n_particles``) is refused with a ValueError
naming the file, the array and what to do (delete it to retrain), never used.
"""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.experience import ExperienceBase
from avr_nodes.core.types import Belief, PoseSpace

M = 30


@pytest.fixture(scope="module")
def base_file(tmp_path_factory):
    rng = np.random.default_rng(0)
    space = PoseSpace(2, (15.0, 75.0))
    beliefs = []
    for _ in range(6):
        poses = np.column_stack([rng.uniform(0, 360, M), rng.uniform(15, 75, M)])
        w = rng.random(M)
        beliefs.append(Belief(("x", "y", "z"), rng.integers(0, 3, M), poses, w / w.sum(), space))
    base = ExperienceBase.from_triples(beliefs, rng.uniform(-90, 90, (6, 2)), rng.normal(size=6),
                                       config={"model_checksum": "abc", "n_particles": M})
    return base.save(tmp_path_factory.mktemp("exp") / "exp.npz")


def _tampered(src, dst, **changes):
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: np.array(z[k]) for k in z.files}
    for key, change in changes.items():
        if change is None:
            del arrays[key]
        else:
            arrays[key] = change(arrays[key])
    np.savez(dst, **arrays)
    return dst


def _set(index, value):
    def change(a):
        a = a.copy()
        a[index] = value
        return a
    return change


def test_a_good_base_loads(base_file):
    assert ExperienceBase.load(base_file).n_particles == M


@pytest.mark.parametrize("changes, words", [
    ({"poses": _set((1, 2, 0), np.nan)}, "array 'poses' holds a non-finite value at index (1, 2, 0)"),
    ({"actions": _set((0, 1), np.inf)}, "array 'actions' holds a non-finite value"),
    ({"weights": _set((2, 0), np.nan)}, "array 'weights' holds a non-finite value"),
    ({"weights": _set((2, 0), -1.0)}, "array 'weights' holds negative weights"),
    ({"weights": lambda a: np.zeros_like(a)}, "sum to 0"),
    ({"classes": _set((0, 0), 7)}, "array 'classes' holds indices in [0, 7], expected [0, 3)"),
    ({"poses": lambda a: a[:, :, :1]}, "array 'poses' has shape (6, 30, 1), expected (6, 30, 2)"),
    ({"actions": lambda a: a[:-1]}, "array 'actions' has shape (5, 2), expected (6, 2)"),
    ({"classes": lambda a: a[:, :-1], "poses": lambda a: a[:, :-1], "weights": lambda a: a[:, :-1]},
     "has 29 particles per state, the recorded settings (config) have 30"),
    ({"dims": lambda a: np.array(3)}, "array 'dims' must be 1 or 2"),
    ({"q": None}, "lacks the array(s) ['q']"),
])
def test_a_base_of_damaged_numbers_is_refused_naming_file_and_array(base_file, tmp_path, changes, words):
    bad = _tampered(base_file, tmp_path / "bad.npz", **changes)
    with pytest.raises(ValueError) as err:
        ExperienceBase.load(bad)
    text = str(err.value)
    assert words in text and str(bad) in text and "delete it to retrain" in text
