"""Experience bases are never lost (issue 16): train mode writes a new versioned file, ``experience_file`` only
loads, the scenario names its base, train mode's summary says what it collected, writes are atomic."""
from __future__ import annotations

import hashlib
import re
import subprocess

import numpy as np
import pytest

from avr_nodes.core.experience import ExperienceBase, atomic_savez, next_version_path
from support.nodes_harness import quick_cups
from support.ros import installed, offset_domain


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def cups(tmp_path_factory):
    pytest.importorskip("pybullet")
    pipe = quick_cups(tmp_path_factory.mktemp("cache"))
    pipe.experience()  # the cached default base, trained once
    yield pipe
    pipe.close()


def test_store_experience_writes_a_new_versioned_file_and_keeps_the_default_base(cups):
    default = cups.default_experience_path()
    before = _digest(default)
    base = ExperienceBase.load(default)
    first = cups.store_experience(base)
    second = cups.store_experience(base)
    assert first.name.endswith(".train-001.npz") and second.name.endswith(".train-002.npz")
    assert first.parent == default.parent and _digest(default) == before
    assert ExperienceBase.load(first).size == base.size
    assert cups.experience_path() == default  # recognize runs still load the default base


def test_an_explicit_experience_file_is_only_loaded_and_a_missing_one_says_how_to_create_it(cups, tmp_path):
    from avr_nodes.assembly import Pipeline

    missing = tmp_path / "nope.npz"
    for pipe in (Pipeline(cups.scenario, cache_dir=cups.cache_dir, experience_file=missing, progress=False),
                 Pipeline(cups.scenario.replace(experience_file=str(missing)), cache_dir=cups.cache_dir,
                          progress=False)):  # the argument, or the scenario's key
        with pytest.raises(FileNotFoundError, match=re.escape(str(missing)) + ".*--mode train"):
            pipe.experience()
        assert not missing.exists()  # nothing trained, nothing written


def test_the_scenario_names_the_base_it_uses_relative_to_its_file(cups, tmp_path):
    from avr_nodes.assembly import Pipeline
    from avr_nodes.core.scenario import Scenario

    chosen = next_version_path(cups.default_experience_path())
    cups.store_experience(ExperienceBase.load(cups.default_experience_path()))
    (tmp_path / "bases").mkdir()
    chosen.rename(tmp_path / "bases" / "mine.npz")
    path = cups.scenario.replace(experience_file="bases/mine.npz").save(tmp_path / "cups.yaml")
    loaded = Scenario.load(path)
    assert loaded.experience_file == str(tmp_path / "bases" / "mine.npz")
    pipe = Pipeline(loaded.replace(name="cups"), cache_dir=cups.cache_dir, progress=False)
    assert pipe.experience_path() == tmp_path / "bases" / "mine.npz"
    assert pipe.experience().size == cups.experience().size
    assert "experience_file" not in cups.scenario.to_params()  # a default key leaves the parameters as they were


def test_store_with_overwrite_replaces_the_explicit_file(cups, tmp_path):
    from avr_nodes.assembly import Pipeline

    target = tmp_path / "explicit.npz"
    pipe = Pipeline(cups.scenario, cache_dir=cups.cache_dir, experience_file=target, progress=False)
    base = ExperienceBase.load(cups.default_experience_path())
    assert pipe.store_experience(base) == target  # a new explicit file is written where it was named
    assert pipe.store_experience(base).name == "explicit.train-001.npz"  # an existing one is kept
    assert pipe.store_experience(base, overwrite=True) == target


def test_atomic_savez_keeps_the_old_file_and_leaves_no_temporary_when_writing_fails(tmp_path, monkeypatch):
    path = tmp_path / "base.npz"
    atomic_savez(path, a=np.arange(3))
    before = _digest(path)

    def broken(file, **arrays):
        with open(file, "wb") as fh:
            fh.write(b"half a zip")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", broken)
    with pytest.raises(OSError, match="disk full"):
        atomic_savez(path, a=np.arange(4))
    assert _digest(path) == before and sorted(p.name for p in tmp_path.iterdir()) == ["base.npz"]


def _decisions(stdout: str) -> list[str]:
    return [line for line in stdout.splitlines() if line.startswith(("decision", "summary"))]


@pytest.mark.ros
def test_a_train_run_leaves_the_demo_result_unchanged(cups, tmp_path):
    """The demo path (planner recognize on cups, same seeds) gives the same decisions before and after a train run;
    train mode writes a versioned file, says what it collected and how to use it."""
    # a domain of its own: nodes of earlier tests whose DDS leases have not expired yet are not this graph's
    env, exe = installed("avr_nodes", "planner", domain_id=offset_domain(29))
    scenario = cups.scenario.save(tmp_path / "cups.yaml")
    common = ["--scenario", str(scenario), "--cache-dir", str(cups.cache_dir), "--no-plots", "--no-record"]
    default = cups.default_experience_path()
    digest = _digest(default)

    def recognize() -> list[str]:
        out = subprocess.run([str(exe), "--seed", "1", "--episodes", "2", *common], env=env, capture_output=True,
                             text=True, timeout=180)
        assert out.returncode == 0, out.stderr
        assert f"loading the experience base of scenario cups from {default}" in out.stderr
        return _decisions(out.stdout)

    before = recognize()
    train = subprocess.run([str(exe), "--mode", "train", "--episodes", "2", *common], env=env, capture_output=True,
                           text=True, timeout=180)
    assert train.returncode == 0, train.stderr
    written = re.search(r"experience base written: (\S+\.train-\d{3}\.npz)", train.stdout)
    assert written is not None, train.stdout
    summary = re.search(r"train summary: 2 episode\(s\) completed, (\d+) \(state, action, Q\) triples -> (\S+)",
                        train.stdout)
    assert summary is not None and summary.group(2) == written.group(1), train.stdout
    # each training episode ends at the class certainty (the scenario's train_returns): T_max - 1 moves at most
    assert 0 < int(summary.group(1)) <= 2 * (cups.scenario.t_max - 1)
    assert f"--experience-file {written.group(1)}" in train.stdout and "mean views" not in train.stdout
    assert _digest(default) == digest
    assert recognize() == before

    missing = tmp_path / "missing.npz"
    out = subprocess.run([str(exe), *common, "--experience-file", str(missing)], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and f"--experience-file {missing} does not exist" in out.stderr
    assert "--mode train" in out.stderr and not missing.exists()


def test_a_truncated_or_another_scenarios_experience_file_is_refused_clearly(cups, tmp_path):
    from avr_nodes.assembly import Pipeline

    raw = cups.default_experience_path().read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(raw[: len(raw) // 2])
    pipe = Pipeline(cups.scenario, cache_dir=cups.cache_dir, experience_file=truncated, progress=False)
    with pytest.raises(ValueError, match=re.escape(str(truncated)) + " is not a readable experience base"):
        pipe.experience()
    other = Pipeline(cups.scenario.replace(gamma=0.5), cache_dir=cups.cache_dir,
                     experience_file=cups.default_experience_path(), progress=False)
    with pytest.raises(ValueError, match=r"does not match the requested configuration \(gamma: file has 0.0, "
                                         r"expected 0.5\)"):
        other.experience()
