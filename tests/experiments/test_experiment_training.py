"""Training episodes as tasks (issue 19): each draws from (seed, class, episode) alone, so the experiment runs them on
its backend's workers, in any order, and stores the same experience base the pipeline trains by itself."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from avr_nodes import experiments as ex
from avr_nodes.assembly import Pipeline
from avr_nodes.core.episode import RenderEnvironment
from avr_nodes.core.experience import ExperienceBase
from avr_nodes.core.fusion import ParticleFilter
from avr_nodes.core.rewards import make_reward
from avr_nodes.core.scenario import Scenario
from avr_nodes.core.termination import Termination
from avr_nodes.core.training import (
    TrainingParts,
    experience_from_training,
    run_training_episode,
    train_experience,
    training_seed,
)
from avr_nodes.core.types import PoseSpace
from avr_nodes.experiments.provenance import read_episodes
from support.synthetic_views import MarkToy

NAMES = ("A", "B")
SPACE = PoseSpace(1)
WORLD = MarkToy(sigma=0.25, mark_width=15.0)
CUPS = {"model_azimuth_step_deg": 10.0, "n_particles": 144, "n_train_episodes": 3, "t_max": 3, "n_noisy": 4}


def toy_parts(seed: int = 0) -> TrainingParts:
    return TrainingParts(RenderEnvironment(WORLD.render, NAMES, SPACE, motion_sigma=1.0, rng=seed), WORLD,
                         ParticleFilter(NAMES, SPACE, 90, motion_sigma=1.0, rng=seed + 1),
                         make_reward("class_certainty"), Termination(0.9, 4))


def same_base(a: ExperienceBase, b: ExperienceBase) -> None:
    for key in ("classes", "poses", "weights", "actions", "q", "episode", "step"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


def test_a_training_episode_depends_on_its_seed_alone():
    """Run in reverse order on parts that ran other episodes before (other generator states): the same episodes."""
    jobs = [(c, e) for c in range(2) for e in range(4)]
    forward = [run_training_episode(toy_parts(0), c, training_seed(7, c, e)) for c, e in jobs]
    parts = toy_parts(5)
    backward = {(c, e): run_training_episode(parts, c, training_seed(7, c, e)) for c, e in reversed(jobs)}
    for (c, e), ep in zip(jobs, forward):
        other = backward[(c, e)]
        np.testing.assert_array_equal(ep.poses, other.poses)
        np.testing.assert_array_equal(ep.moves, other.moves)
        np.testing.assert_array_equal(ep.rewards, other.rewards)
    # and train_experience is exactly these episodes, in (class, episode) order
    base = train_experience(*(lambda p: (p.env, p.observation_model, p.filter, p.reward, p.termination))(toy_parts(9)),
                            4, 0.5, 7, progress=False)
    same_base(base, experience_from_training(forward, NAMES, SPACE, 0.5))
    # another seed, other episodes
    assert not np.array_equal(run_training_episode(toy_parts(0), 0, training_seed(8, 0, 0)).moves, forward[0].moves)


@pytest.mark.sim
def test_the_experiment_trains_on_its_workers_the_base_the_pipeline_trains_alone(tmp_path: Path, monkeypatch):
    pytest.importorskip("pybullet")
    spread = tmp_path / "spread"
    monkeypatch.setenv("AVR_CACHE_DIR", str(spread))
    sets = [a for k, v in CUPS.items() for a in ("--set", f"{k}={v}")]
    from avr_nodes.experiments import backends

    works: list[tuple[str, int]] = []
    run = backends.PoolBackend.run

    def recorded(self, spec, source, tasks, work="evaluate"):
        works.append((work, len(tasks)))
        return run(self, spec, source, tasks, work)

    monkeypatch.setattr(backends.PoolBackend, "run", recorded)
    rc = ex.main(["--scenario", "cups", "--seed", "0", "--episodes-per-class", "1", "--out", str(tmp_path / "out"),
                  "--no-progress", "--no-plots", "--workers", "2", "--policies", "rl", "--gammas", "0,1", *sets])
    assert rc == 0
    # the two bases' training episodes (N_R x 4 classes each, once per gamma whatever the kernel widths) ran on the
    # pool, before the evaluation episodes
    assert [w for w, _ in works] == ["train", "evaluate"] and works[0][1] == 2 * 4 * CUPS["n_train_episodes"]
    scenario = Scenario.load("cups").replace(**CUPS)
    gammas = [Pipeline(scenario.replace(gamma=g), cache_dir=spread, progress=False) for g in (0.0, 1.0)]
    for pipe in gammas:
        assert pipe.experience_path().is_file()  # trained by the experiment's workers, one base per gamma
    alone = Pipeline(scenario.replace(gamma=1.0), cache_dir=tmp_path / "alone", progress=False)
    alone_base = alone.experience()  # trained in this process, episode after episode
    spread_base = gammas[1].experience()
    # the scenario's training episodes end at the class certainty: at most T_max - 1 pairs an episode
    assert 0 < spread_base.size == alone_base.size <= 4 * CUPS["n_train_episodes"] * (CUPS["t_max"] - 1)
    same_base(spread_base, alone_base)
    for p in [*gammas, alone]:
        p.close()


@pytest.mark.sim
def test_train_seeds_train_one_cached_base_per_seed_on_one_model(tmp_path: Path, monkeypatch):
    """``--train-seeds 0,1`` (issue 27): two bases, cached under their training seed (seed 0:
    today's cache key), on the one model; every rl record names its base."""
    pytest.importorskip("pybullet")
    cache = tmp_path / "cache"
    monkeypatch.setenv("AVR_CACHE_DIR", str(cache))
    sets = [a for k, v in CUPS.items() for a in ("--set", f"{k}={v}")]
    out = tmp_path / "out"
    assert ex.main(["--scenario", "cups", "--seed", "0", "--episodes-per-class", "1",
                    "--out", str(out), "--no-progress", "--no-plots", "--workers", "0",
                    "--policies", "rl,random", "--gammas", "0", "--kernel-widths", "5",
                    "--train-seeds", "0,1", *sets]) == 0
    scenario = Scenario.load("cups").replace(**CUPS, gamma=0.0, kernel_width_d=5.0)
    pipes = [Pipeline(scenario.replace(train_seed=t), cache_dir=cache, progress=False)
             for t in (0, 1)]
    try:
        paths = [p.experience_path() for p in pipes]
        default = Pipeline(scenario, cache_dir=cache, progress=False).experience_path()
        assert paths[0] == default != paths[1]
        assert all(p.is_file() for p in paths) and len(list((cache / "models").glob("*.npz"))) == 1
        a, b = (p.experience() for p in pipes)
        assert b.config["train_seed"] == 1 and "train_seed" not in a.config
        n = min(a.size, b.size)
        assert n > 0 and not np.array_equal(a.actions[:n], b.actions[:n])
    finally:
        for p in pipes:
            p.close()
    head, back = read_episodes(out / "episodes.jsonl")
    assert {r.train_seed for r in back["rl(gamma=0,D=5,base=1)"]} == {1}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["train_seeds"] == [0, 1]
    assert "over_bases" in summary["policies"]["rl(gamma=0,D=5)"]
