"""Several experience bases per planned row (issue 27, item 4): ``--train-seeds`` runs every rl row
once per training seed, records the seed in every episode record and the summary, and reports the
mean and spread over the bases beside the pooled interval; the rule that a run under docs/results
says whether its seeds tuned settings or were held out."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_experiment_harness import FakeSource

from avr_nodes import experiments as ex
from avr_nodes.core.scenario import Scenario
from avr_nodes.experiments import EpisodeRecord, Setting
from avr_nodes.experiments.intervals import compare_settings
from avr_nodes.experiments.provenance import (
    EPISODES_FILE,
    REPO_ROOT,
    SeedRoleError,
    check_seed_role,
    read_episodes,
)

BASES = "test_training_bases:BasesFakeSource"


class BasesFakeSource(FakeSource):
    """The harness's fake source whose rl evidence depends on the training seed, as a base would."""

    def run(
        self, setting: Setting, class_index: int, episode: int, seed: np.random.SeedSequence
    ) -> EpisodeRecord:
        if setting.policy == "rl" and setting.train_seed is not None:
            setting = Setting(
                "rl", kernel_width=10.0 * (1 + setting.train_seed)
            )  # a stronger policy per seed
        return super().run(setting, class_index, episode, seed)


def test_train_seeds_repeat_the_rl_rows_and_not_the_baselines():
    rows = ex.default_settings("cups", gammas=[0.0], kernel_widths=[5.0], train_seeds=[0, 1, 2])
    names = [s.name for s in rows]
    assert names == [
        "rl(gamma=0,D=5,base=0)",
        "rl(gamma=0,D=5,base=1)",
        "rl(gamma=0,D=5,base=2)",
        "random",
        "info_gain",
    ]
    assert rows[1].params()["train_seed"] == 1 and "train_seed" not in rows[3].params()
    for bad in ([0, 0], [-1], []):
        with pytest.raises(ValueError, match="--train-seeds must be distinct integers >= 0"):
            ex.default_settings("cups", train_seeds=bad)
    with pytest.raises(ValueError, match="training seed must be >= 0"):
        Setting("rl", train_seed=-2)


def test_the_training_seed_is_a_scenario_key_that_keys_the_cached_base_only_when_it_differs():
    base = Scenario.load("cups")
    assert base.train_seed == -1 and base.training_seed == base.seed == 0
    assert (
        "train_seed" not in base.to_params()
    )  # today's scenarios: the same parameters and cache keys
    same = base.replace(train_seed=0)
    assert same.training_seed == 0 and same.experience_config("m") == base.experience_config("m")
    other = base.replace(train_seed=2)
    assert other.training_seed == 2 and other.experience_config("m")["train_seed"] == 2
    assert {
        k: v for k, v in other.experience_config("m").items() if k != "train_seed"
    } == base.experience_config("m")
    with pytest.raises(ValueError, match="train_seed"):
        base.replace(train_seed=-3)


def _run(out: Path, *extra: str) -> dict:
    assert (
        ex.main(
            [
                "--scenario",
                "cups",
                "--seed",
                "3",
                "--episodes-per-class",
                "30",
                "--out",
                str(out),
                "--policies",
                "rl,random",
                "--gammas",
                "0",
                "--kernel-widths",
                "5",
                "--workers",
                "0",
                "--no-progress",
                "--no-plots",
                "--source",
                BASES,
                *extra,
            ]
        )
        == 0
    )
    return json.loads((out / "summary.json").read_text())


def test_train_seeds_give_distinct_bases_pooled_with_their_spread(tmp_path):
    s = _run(tmp_path / "run", "--train-seeds", "0,1,2")
    pols = s["policies"]
    names = [f"rl(gamma=0,D=5,base={t})" for t in range(3)]
    assert s["train_seeds"] == [0, 1, 2]
    assert [pols[n]["train_seed"] for n in names] == [0, 1, 2] and "train_seed" not in pols[
        "random"
    ]
    rates = np.array([pols[n]["rate_at_t"] for n in names])
    assert len({tuple(r) for r in rates}) == 3  # distinct bases give distinct rows
    pooled = pols["rl(gamma=0,D=5)"]
    assert all(pols[n]["base_of"] == "rl(gamma=0,D=5)" for n in names)
    assert pooled["episodes"] == 3 * 90 and pooled["groups"] == ["table1"]
    np.testing.assert_allclose(
        pooled["rate_at_t"], rates.mean(axis=0)
    )  # equal bases: pooled = mean of bases
    ob = pooled["over_bases"]
    assert ob["train_seeds"] == [0, 1, 2] and ob["bases"] == 3
    np.testing.assert_allclose(ob["rate_at_t_mean"], rates.mean(axis=0))
    np.testing.assert_allclose(ob["rate_at_t_sd"], rates.std(axis=0, ddof=1))
    np.testing.assert_allclose(ob["rate_at_t_min"], rates.min(axis=0))
    # the pooled row against random: one pair per evaluation episode, the bases' mean against
    # random's record
    comp = s["comparisons"]["rl(gamma=0,D=5)"]["random"]
    assert comp["pairs"] == 90 and comp["bases"] == 3
    d = [
        pols["rl(gamma=0,D=5)"]["rate_at_t"][t] - pols["random"]["rate_at_t"][t]
        for t in range(s["t_max"])
    ]
    np.testing.assert_allclose([c["difference"] for c in comp["rate_at_t"]], d)
    assert comp["rate_at_t"][0]["p_value_mcnemar"] is None
    # every episode record names its base; the baseline's none
    head, back = read_episodes(tmp_path / "run" / EPISODES_FILE)
    assert head["format_version"] == 2
    assert {r.train_seed for r in back["rl(gamma=0,D=5,base=1)"]} == {1}
    assert {r.train_seed for r in back["random"]} == {None}
    text = (tmp_path / "run" / "tables.md").read_text()
    assert (
        "## Training variance: several experience bases" in text
        and "| planned (rl) γ=0, D=5 | 0, 1, 2 |" in text
    )
    table1 = text.split("## Table 1")[1].split("##")[0]
    assert (
        "base=" not in table1 and "planned (rl) γ=0, D=5 |" in table1
    )  # the pooled row stands for its bases


def test_without_train_seeds_the_scenarios_seed_is_recorded(tmp_path):
    s = _run(tmp_path / "run")
    assert s["train_seeds"] == [] and "over_bases" not in json.dumps(
        s
    )  # the fake source resolves no seed
    one = _run(tmp_path / "one", "--train-seeds", "4")
    assert (
        one["train_seeds"] == [4] and one["policies"]["rl(gamma=0,D=5,base=4)"]["train_seed"] == 4
    )
    assert (
        "base_of" not in one["policies"]["rl(gamma=0,D=5,base=4)"]
    )  # one base: its own row, nothing pooled


def test_compare_settings_averages_the_bases_of_one_episode():
    right, wrong = np.tile([0.95, 0.05], (3, 1)), np.tile([0.05, 0.95], (3, 1))
    a = [EpisodeRecord(0, e, right if (e + t) % 3 else wrong) for t in range(3) for e in range(6)]
    b = [EpisodeRecord(0, e, wrong) for e in range(6)]
    comp = compare_settings(a, b, 0.9)
    assert comp["pairs"] == 6 and comp["bases"] == 3
    assert comp["rate_at_t"][0]["difference"] == pytest.approx(
        2 / 3
    )  # two of each episode's three bases right
    single = compare_settings(a[:6], b, 0.9)
    assert "bases" not in single and single["rate_at_t"][0]["p_value_mcnemar"] is not None
    # both sides of several bases (two runs of rl rows): each side's mean per episode, and b - a is -(a - b)
    b3 = [EpisodeRecord(0, e, right if (e + t) % 2 else wrong) for t in range(3) for e in range(6)]
    ab, ba = compare_settings(a, b3, 0.9), compare_settings(b3, a, 0.9)
    means_a = [np.mean([(e + t) % 3 != 0 for t in range(3)]) for e in range(6)]
    means_b = [np.mean([(e + t) % 2 != 0 for t in range(3)]) for e in range(6)]
    assert ab["pairs"] == 6 and ab["bases"] == 3
    assert ab["rate_at_t"][0]["difference"] == pytest.approx(np.mean(means_a) - np.mean(means_b))
    assert ba["rate_at_t"][0]["difference"] == pytest.approx(-ab["rate_at_t"][0]["difference"])


def test_a_run_under_docs_results_must_say_what_its_seeds_were_for(tmp_path):
    results = REPO_ROOT / "docs" / "results" / "some_run"
    with pytest.raises(SeedRoleError, match="--seed-role tuning .* or --seed-role held-out"):
        check_seed_role(results, None)
    check_seed_role(results, "held-out")
    check_seed_role(tmp_path, None)  # elsewhere: not required
    with pytest.raises(SeedRoleError, match="none of tuning, held-out"):
        check_seed_role(tmp_path, "tuned")
    s = _run(tmp_path / "run", "--seed-role", "held-out")
    assert s["seed_role"] == "held-out"
    assert "Seed role: **held-out**" in (tmp_path / "run" / "tables.md").read_text()
    assert read_episodes(tmp_path / "run" / EPISODES_FILE)[0]["seed_role"] == "held-out"


def test_train_seeds_with_a_given_experience_file_are_refused(tmp_path):
    with pytest.raises(SystemExit, match="--train-seeds trains one base per seed, but the scenario loads"):
        _run(tmp_path / "run", "--train-seeds", "0,1", "--set", f"experience_file={tmp_path / 'b.npz'}")
