"""Provenance of a run (commit, dirty flag, packages) and its per-episode records (episodes.jsonl)."""
from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from avr_nodes import experiments as ex
from avr_nodes.experiments import EpisodeRecord
from avr_nodes.experiments.provenance import (
    EPISODES_FILE,
    DirtyTreeError,
    check_results_tree,
    git_state,
    provenance,
    read_episodes,
    write_episodes,
)
from avr_nodes.experiments.statistics import summarize

FAKE = "test_experiment_harness:FakeSource"
needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")


def _repo(path):
    subprocess.run(["git", "init", "-q", str(path)], check=True)
    (path / "docs" / "results").mkdir(parents=True)
    (path / "a.txt").write_text("one\n")
    for args in (["add", "-A"], ["-c", "user.email=t@t", "-c", "user.name=t", "commit", "-q", "-m", "init"]):
        subprocess.run(["git", "-C", str(path), *args], check=True)
    return path


@needs_git
def test_git_state_names_the_commit_and_the_changes(tmp_path):
    root = _repo(tmp_path / "repo")
    clean = git_state(root)
    assert clean.commit is not None and len(clean.commit) == 40 and not clean.dirty
    (root / "a.txt").write_text("two\n")
    (root / "new.py").write_text("x = 1\n")
    dirty = git_state(root)
    assert dirty.dirty and set(dirty.changed) == {"a.txt", "new.py"}
    assert git_state(tmp_path / "not-a-repo").commit is None


@needs_git
def test_a_run_under_docs_results_needs_a_clean_tree(tmp_path):
    root = _repo(tmp_path / "repo")
    out = root / "docs" / "results" / "run1"
    check_results_tree(out, root)  # clean: fine
    out.mkdir()
    (out / "summary.json").write_text("{}")
    check_results_tree(out, root)  # the run's own folder does not count
    (root / "a.txt").write_text("changed\n")
    with pytest.raises(DirtyTreeError, match=r"1 uncommitted change\(s\) \(a\.txt\): commit them first"):
        check_results_tree(out, root)
    check_results_tree(tmp_path / "elsewhere", root)  # outside docs/results: no check


@needs_git
def test_provenance_records_commit_dirty_flag_and_packages(tmp_path):
    root = _repo(tmp_path / "repo")
    (root / "b.txt").write_text("new\n")
    p = provenance(out=None, argv=["experiment", "--seed", "3"], root=root)
    assert p["commit"] == git_state(root).commit and p["dirty"] is True and p["changed_paths"] == ["b.txt"]
    assert p["argv"] == ["experiment", "--seed", "3"] and p["cpu_count"] >= 1
    assert p["packages"]["numpy"] == np.__version__


def _records(rng, n, t_max=3, k=3, travel=False):
    out = []
    for i in range(n):
        probs = rng.dirichlet(np.ones(k), size=t_max)
        out.append(EpisodeRecord(i % k, i // k, probs, pose_error=rng.uniform(0, 90, (t_max, 1)),
                                 moves=rng.uniform(-180, 180, (t_max - 1, 1)), seconds=0.25,
                                 travel_rad=rng.uniform(0, 2, t_max - 1) if travel else None,
                                 duration_s=rng.uniform(0, 3, t_max - 1) if travel else None))
    return out


def test_episode_records_round_trip_to_the_same_summary(tmp_path):
    rng = np.random.default_rng(0)
    recs = {"rl": _records(rng, 12, travel=True), "random": _records(rng, 12)}
    recs["rl"][0].pose_error[0, 0] = np.nan  # a missing pose error is null in the file, NaN again when read
    path = write_episodes(tmp_path / EPISODES_FILE, recs, 0.9, {"scenario": "toy"})
    head, back = read_episodes(path)
    assert head["scenario"] == "toy" and head["format_version"] == 2
    assert set(back) == {"rl", "random"}
    assert np.isnan(back["rl"][0].pose_error[0, 0])
    for name in recs:
        a, b = summarize(recs[name], 0.9, 3), summarize(back[name], 0.9, 3)
        assert a["rate_at_t"] == b["rate_at_t"] and a["views_histogram"] == b["views_histogram"]
        assert a.get("mean_travel_rad") == pytest.approx(b.get("mean_travel_rad"), abs=1e-5)
    line = json.loads(path.read_text().splitlines()[1])
    assert set(line) >= {"setting", "class_index", "episode", "views_to_decision", "decision", "certainty_at_t",
                         "correct_at_t", "moves", "travel_rad", "duration_s"}


def test_read_episodes_names_the_bad_line(tmp_path):
    path = write_episodes(tmp_path / EPISODES_FILE, {"rl": _records(np.random.default_rng(1), 2)}, 0.9, {})
    path.write_text(path.read_text() + '{"setting": "rl"}\n')
    with pytest.raises(ValueError, match=r"episodes.jsonl:4: not an episode record"):
        read_episodes(path)
    (tmp_path / "old.jsonl").write_text('{"format_version": 0}\n')
    with pytest.raises(ValueError, match="format_version 0 is none of 1, 2"):
        read_episodes(tmp_path / "old.jsonl")


def test_cli_writes_provenance_and_the_records_the_tables_come_from(tmp_path):
    out = tmp_path / "run"
    assert ex.main(["--scenario", "cups", "--seed", "2", "--episodes-per-class", "3", "--out", str(out),
                    "--policies", "rl,random", "--gammas", "0", "--kernel-widths", "5", "--workers", "0",
                    "--no-progress", "--no-plots", "--source", FAKE]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert {"commit", "dirty", "packages", "argv", "cpu_count"} <= set(s["provenance"])
    head, back = read_episodes(out / EPISODES_FILE)
    assert head["seed"] == 2 and set(back) == set(s["policies"])
    for name, entry in s["policies"].items():
        again = summarize(back[name], s["certainty_threshold"], len(s["class_names"]))
        assert again["rate_at_t"] == pytest.approx(entry["rate_at_t"], abs=1e-12)
        assert again["undecided"] == entry["undecided"]
