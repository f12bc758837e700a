"""Experience base: returns (Eq. 19), versioned .npz round trip, refusal of a mismatched file."""
from __future__ import annotations

import json

import numpy as np
import pytest

from avr_nodes.core.experience import FORMAT_VERSION, ExperienceBase, discounted_returns
from avr_nodes.core.types import Belief, PoseSpace


def make_base(dims=2, n=5, m=40, seed=0):
    rng = np.random.default_rng(seed)
    space = PoseSpace(dims, (15.0, 75.0))
    beliefs = []
    for _ in range(n):
        poses = np.column_stack([rng.uniform(0, 360, m)] + ([rng.uniform(15, 75, m)] if dims == 2 else []))
        w = rng.random(m)
        beliefs.append(Belief(("x", "y", "z"), rng.integers(0, 3, m), poses, w / w.sum(), space))
    return ExperienceBase.from_triples(beliefs, rng.uniform(-180, 180, (n, dims)), rng.normal(size=n),
                                      np.arange(n) // 2, np.arange(n) % 2,
                                      {"model_checksum": "abc123", "reward": "entropy", "gamma": 0.5})


def test_discounted_returns():
    r = np.array([1.0, 2.0, 4.0])
    np.testing.assert_allclose(discounted_returns(r, 0.0), r)
    np.testing.assert_allclose(discounted_returns(r, 1.0), [7.0, 6.0, 4.0])
    np.testing.assert_allclose(discounted_returns(r, 0.5), [1 + 0.5 * 2 + 0.25 * 4, 2 + 0.5 * 4, 4.0])
    with pytest.raises(ValueError, match="gamma"):
        discounted_returns(r, 1.5)


@pytest.mark.parametrize("dims", [1, 2])
def test_round_trip(tmp_path, dims):
    base = make_base(dims)
    path = base.save(tmp_path / "sub" / "exp.npz")
    back = ExperienceBase.load(path, expected_config={"model_checksum": "abc123", "gamma": 0.5})
    assert back.class_names == base.class_names and back.space == base.space
    np.testing.assert_array_equal(back.classes, base.classes)
    np.testing.assert_allclose(back.poses, base.poses, atol=1e-4)
    np.testing.assert_allclose(back.weights, base.weights, rtol=1e-5)
    np.testing.assert_array_equal(back.actions, base.actions)
    np.testing.assert_array_equal(back.q, base.q)
    np.testing.assert_array_equal(back.episode, base.episode)
    assert back.config == base.config
    back.belief(3).validate()
    with np.load(path, allow_pickle=False) as z:  # readable without pickle
        assert int(z["format_version"]) == FORMAT_VERSION


def test_refuses_mismatched_config(tmp_path):
    path = make_base().save(tmp_path / "exp.npz")
    with pytest.raises(ValueError) as err:
        ExperienceBase.load(path, expected_config={"model_checksum": "zzz999", "gamma": 0.5})
    msg = str(err.value)
    assert str(path) in msg and "model_checksum" in msg and "abc123" in msg and "zzz999" in msg
    with pytest.raises(ValueError, match="kernel"):
        ExperienceBase.load(path, expected_config={"kernel": 3})


def test_refuses_other_version_and_missing_or_broken_file(tmp_path):
    path = make_base().save(tmp_path / "exp.npz")
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    data["format_version"] = np.array(FORMAT_VERSION + 1)
    np.savez(tmp_path / "v2.npz", **data)
    with pytest.raises(ValueError, match="format_version"):
        ExperienceBase.load(tmp_path / "v2.npz")
    with pytest.raises(FileNotFoundError, match="nope.npz"):
        ExperienceBase.load(tmp_path / "nope.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="junk.npz"):
        ExperienceBase.load(tmp_path / "junk.npz")
    assert json.loads(str(data["config"]))["reward"] == "entropy"


def test_rejects_inconsistent_triples():
    b1 = make_base(n=1, m=10).belief(0)
    b2 = make_base(n=1, m=12).belief(0)
    with pytest.raises(ValueError, match="same number of particles"):
        ExperienceBase.from_triples([b1, b2], np.zeros((2, 2)), np.zeros(2))
    with pytest.raises(ValueError, match="at least one"):
        ExperienceBase.from_triples([], np.zeros((0, 2)), np.zeros(0))
