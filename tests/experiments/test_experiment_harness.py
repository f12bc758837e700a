"""The experiment harness (avr_nodes.experiments) on constructed episodes and a small fake source.

Statistics are checked against analytic expectations; the parallel runner against the serial one.
The fake source (``FakeSource``) is module level so spawned workers can import it by name.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from avr_nodes import experiments as ex
from avr_nodes.experiments import EpisodeRecord, Setting, SourceSpec
from avr_nodes.experiments.records import without_volatile

FAKE = "test_experiment_harness:FakeSource"


class FakeSource:
    """A toy recognition problem whose evidence per view depends on the policy and on the seed only.

    Each view adds log-evidence ``strength * onehot(true class) + noise``; rl sees stronger evidence
    than random, so its rates are higher. Kernel width D scales the strength a little, so rows differ.
    """

    def __init__(self, n_classes: int = 3, t_max: int = 4, threshold: float = 0.9, scenario: str = "fake",
                 class_names: tuple[str, ...] | None = None, object_set: str | None = None) -> None:
        self.class_names = tuple(class_names or (f"c{i}" for i in range(n_classes)))
        self.object_set = object_set
        self.t_max = t_max
        self.threshold = threshold
        self.pose_dims = 2
        self.prepared: list[str] = []

    def config(self) -> dict:
        out = {"fake": True, "t_max": self.t_max}
        return out if self.object_set is None else {**out, "parameters": {"object_set": self.object_set}}

    def prepare(self, setting: Setting) -> None:
        self.prepared.append(setting.name)

    def run(self, setting: Setting, class_index: int, episode: int, seed: np.random.SeedSequence) -> EpisodeRecord:
        rng = np.random.default_rng(seed)
        k = len(self.class_names)
        strength = {"rl": 1.2, "info_gain": 1.0, "random": 0.6}[setting.policy]
        if setting.kernel_width is not None:
            strength *= 1.0 + 0.01 * setting.kernel_width
        logp = np.zeros(k)
        probs = np.empty((self.t_max, k))
        err = np.empty((self.t_max, 2))
        for t in range(self.t_max):
            logp += rng.normal(0.0, 1.0, k)
            logp[class_index] += strength
            p = np.exp(logp - logp.max())
            probs[t] = p / p.sum()
            err[t] = np.abs(rng.normal(0.0, 20.0 / (t + 1), 2))
        return EpisodeRecord(class_index, episode, probs, pose_error=err)


def _probs(*rows):
    return np.array(rows, dtype=np.float64)


# -- statistics on constructed episodes ------------------------------------------------------------
def test_rate_at_t_counts_argmax_hits_per_step():
    # 4 episodes, T=3, K=2. Correct after t views: ep0 all; ep1 from t=2; ep2 only t=3; ep3 never.
    y = np.array([0, 1, 0, 1])
    p = np.stack([
        _probs([0.6, 0.4], [0.8, 0.2], [0.95, 0.05]),
        _probs([0.7, 0.3], [0.4, 0.6], [0.05, 0.95]),
        _probs([0.3, 0.7], [0.45, 0.55], [0.6, 0.4]),
        _probs([0.9, 0.1], [0.9, 0.1], [0.9, 0.1]),
    ])
    np.testing.assert_allclose(ex.rate_at_t(y, p), [1 / 4, 2 / 4, 3 / 4])


def test_views_to_decision_first_step_at_threshold_and_zero_when_undecided():
    p = np.stack([
        _probs([0.95, 0.05], [0.5, 0.5], [0.99, 0.01]),   # decided at t=1 (later dips do not matter)
        _probs([0.5, 0.5], [0.1, 0.9], [0.0, 1.0]),        # exactly 0.9 counts: t=2
        _probs([0.6, 0.4], [0.7, 0.3], [0.89, 0.11]),     # never
    ])
    np.testing.assert_array_equal(ex.views_to_decision(p, 0.9), [1, 2, 0])


def test_mean_ci95_matches_student_t():
    m, ci = ex.mean_ci95([1.0, 2.0, 3.0, 4.0])
    assert m == pytest.approx(2.5)
    # s = sqrt(5/3), t_{0.975, 3} = 3.182446305 (table value)
    half = 3.182446305 * math.sqrt(5.0 / 3.0) / 2.0
    assert ci == pytest.approx((2.5 - half, 2.5 + half), rel=1e-7)
    m1, ci1 = ex.mean_ci95([3.0])
    assert m1 == 3.0 and ci1 is None
    m0, ci0 = ex.mean_ci95([])
    assert math.isnan(m0) and ci0 is None
    # constant values: zero-width interval
    assert ex.mean_ci95([2.0, 2.0, 2.0])[1] == pytest.approx((2.0, 2.0))
    # two episodes of 1 and 5 views: the t interval (-22.4, 28.4) clipped to what a mean of views can be
    assert ex.mean_ci95([1.0, 5.0])[1][0] < 0
    assert ex.mean_ci95([1.0, 5.0], bounds=(1.0, 8.0)) == (3.0, (1.0, 8.0))


def test_summarize_schema_and_values():
    recs = [
        EpisodeRecord(0, 0, _probs([0.95, 0.05], [0.97, 0.03])),  # views 1, correct
        EpisodeRecord(0, 1, _probs([0.45, 0.55], [0.92, 0.08])),  # views 2, correct
        EpisodeRecord(1, 0, _probs([0.6, 0.4], [0.91, 0.09])),    # views 2, wrong decision
        EpisodeRecord(1, 1, _probs([0.4, 0.6], [0.2, 0.8])),      # undecided, correct at t=1,2
    ]
    s = ex.summarize(recs, threshold=0.9, n_classes=2)
    for key in ("rate_at_t", "mean_views", "mean_views_ci95", "undecided", "episodes"):
        assert key in s
    assert s["episodes"] == 4 and s["undecided"] == 1
    assert s["episodes_per_class"] == [2, 2]
    assert s["rate_at_t"] == pytest.approx([2 / 4, 3 / 4])
    assert s["mean_views"] == pytest.approx(5 / 3)
    lo, hi = s["mean_views_ci95"]
    assert lo < 5 / 3 < hi
    assert s["views_histogram"] == [1, 2]
    assert s["mean_views_undecided_as_t_max"] == pytest.approx((1 + 2 + 2 + 2) / 4)
    assert s["rate_at_decision"] == pytest.approx(2 / 3)
    assert s["rate_at_t_per_class"][1] == pytest.approx([0.5, 0.5])
    assert s["max_views"] == 2
    json.dumps(s, allow_nan=False)


def test_summarize_pose_error_means_per_axis():
    e0 = np.array([[10.0, 2.0], [4.0, 0.0]])
    e1 = np.array([[20.0, 4.0], [0.0, 2.0]])
    recs = [EpisodeRecord(0, 0, _probs([1, 0], [1, 0]), e0), EpisodeRecord(0, 1, _probs([1, 0], [1, 0]), e1)]
    recs[0].moves = np.array([[-170.0]])
    recs[1].moves = np.array([[2.0]])
    s = ex.summarize(recs, 0.9, 2)
    assert s["abs_move_before_t"]["azimuth"] == pytest.approx([86.0])
    assert s["small_move_share"] == pytest.approx(0.5)
    assert s["pose_error_at_t"]["azimuth"] == pytest.approx([15.0, 2.0])
    assert s["pose_error_at_t"]["elevation"] == pytest.approx([3.0, 1.0])


def test_summarize_rejects_mixed_lengths_and_wrong_class_count():
    a = EpisodeRecord(0, 0, _probs([1, 0], [1, 0]))
    b = EpisodeRecord(0, 1, _probs([1, 0]))
    with pytest.raises(ValueError, match="T_max"):
        ex.summarize([a, b], 0.9, 2)
    with pytest.raises(ValueError, match="classes"):
        ex.summarize([a], 0.9, 3)
    with pytest.raises(ValueError, match="at least one"):
        ex.summarize([], 0.9, 2)


# -- settings ---------------------------------------------------------------------------------------
def test_cups_settings_default_and_full_grid():
    quick = ex.default_settings("cups")
    assert [s.name for s in quick] == ["rl", "random", "info_gain"]
    full = ex.default_settings("cups", full=True)
    rl = [s for s in full if s.policy == "rl"]
    assert len(rl) == 3 * 5 + 4  # Table 1 grid + Table 2 extremes
    assert len({s.identity for s in full}) == len(full)
    g0d10 = [s for s in rl if s.gamma == 0.0 and s.kernel_width == 10.0]
    assert len(g0d10) == 1 and g0d10[0].groups == ("table1",)
    fig5 = ex.default_settings("cups", policies=["rl"], gammas=[0.0], kernel_widths=[5.0, 10.0], n_train=[2, 10])
    assert {(s.kernel_width, s.n_train) for s in fig5 if "fig5" in s.groups} == {(5.0, 2), (5.0, 10), (10.0, 2),
                                                                                 (10.0, 10)}


def test_figures_and_clutter_settings():
    full = ex.default_settings("figures", full=True)
    t3 = [s for s in full if "table3" in s.groups and s.policy == "rl"]
    assert len(t3) == 2 * 15 and all(s.reward == "class_certainty" for s in t3)
    t4 = [s for s in full if "table4" in s.groups and s.policy == "rl"]
    assert {(s.n_components, s.kernel_width) for s in t4} == {(5, 10.0), (5, 20.0), (20, 10.0), (20, 20.0)}
    assert {s.n_components for s in full if s.policy == "random"} == {5, 20}
    # the N_c = 5 rows of --full use three between-class components, and say so in every row's name
    assert {(s.n_components, s.between_class) for s in full} == {(5, 3), (20, None)}
    assert all(("B=3" in s.name) == (s.n_components == 5) for s in full)
    # explicit eigenspaces: N plain, N:B between-class (the --n-components parser gives (N, B) pairs)
    plain = ex.default_settings("figures", full=True, n_components=[5, 20])
    assert {(s.n_components, s.between_class) for s in plain} == {(5, None), (20, None)}
    parse = ex.build_parser().parse_args
    assert parse(["--n-components", "5:3,20"]).n_components == [(5, 3), (20, None)]
    only5 = ex.default_settings("figures", full=True, n_components=parse(["--n-components", "5:3"]).n_components)
    assert {(s.n_components, s.between_class) for s in only5} == {(5, 3)} and len(only5) == 15 + 2 + 2
    for bad in ("5:5", "0", "5:x", ","):
        with pytest.raises(SystemExit):
            parse(["--n-components", bad])
    # --set reward=entropy: the swept rows take it (Table 4 at every gamma and D), they do not override it
    t4_grid = ex.default_settings("figures", policies=["rl"], gammas=[0.0, 1.0], kernel_widths=[2.0, 50.0],
                                  reward="entropy")
    assert len(t4_grid) == 4 and all(s.reward == "entropy" and s.groups == ("table4",) for s in t4_grid)
    clutter = ex.default_settings("clutter", policies=["rl", "random"])
    assert {(s.policy, s.background) for s in clutter} == {(p, b) for p in ("rl", "random") for b in ex.BACKGROUNDS}


def test_setting_validation_names_the_parameter():
    with pytest.raises(ValueError, match="policy"):
        Setting("greedy")
    with pytest.raises(ValueError, match="gamma"):
        Setting("rl", gamma=1.5)
    with pytest.raises(ValueError, match="kernel width"):
        Setting("rl", kernel_width=0.0)
    with pytest.raises(ValueError, match="N_R"):
        Setting("rl", n_train=0)
    with pytest.raises(ValueError, match="scenario"):
        ex.default_settings("mugs")
    # baselines ignore rl-only parameters: one run serves every gamma/D row
    assert Setting("random", gamma=0.5).identity == Setting("random").identity
    assert Setting("rl", gamma=0.0, kernel_width=10.0).name == "rl(gamma=0,D=10)"


def test_episode_seeds_do_not_depend_on_setting_or_order():
    a = ex.episode_seed(7, 1, 3).generate_state(4)
    b = ex.episode_seed(7, 1, 3).generate_state(4)
    c = ex.episode_seed(7, 3, 1).generate_state(4)
    d = ex.episode_seed(8, 1, 3).generate_state(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c) and not np.array_equal(a, d)


# -- runs on the fake source ------------------------------------------------------------------------
SETTINGS = [Setting("rl", gamma=0.0, kernel_width=2.0).with_groups("table1"),
            Setting("rl", gamma=0.0, kernel_width=50.0).with_groups("table1"),
            Setting("random").with_groups("table1"), Setting("info_gain").with_groups("table1")]


def test_same_seed_same_summary_and_other_seed_differs():
    spec = SourceSpec(FAKE)
    a = ex.run_experiment(spec, SETTINGS, 6, seed=3, workers=0, progress=False, scenario="fake")
    b = ex.run_experiment(spec, SETTINGS, 6, seed=3, workers=1, progress=False, scenario="fake")
    c = ex.run_experiment(spec, SETTINGS, 6, seed=4, workers=0, progress=False, scenario="fake")
    assert without_volatile(a) == without_volatile(b)
    assert without_volatile(a)["policies"] != without_volatile(c)["policies"]
    assert a["policies"]["random"]["episodes"] == 18
    # the fake's rl has stronger evidence: the harness must show it
    assert a["policies"]["rl(gamma=0,D=50)"]["rate_at_t"][1] > a["policies"]["random"]["rate_at_t"][1]


def test_one_and_two_workers_give_the_same_summary():
    spec = SourceSpec(FAKE, {"n_classes": 3, "t_max": 4})
    one = ex.run_experiment(spec, SETTINGS, 5, seed=11, workers=1, progress=False, scenario="fake")
    zero = ex.run_experiment(spec, SETTINGS, 5, seed=11, workers=0, progress=False, scenario="fake")
    two = ex.run_experiment(spec, SETTINGS, 5, seed=11, workers=2, progress=False, scenario="fake")
    assert without_volatile(one) == without_volatile(two) == without_volatile(zero)
    assert two["workers"] == 2


class CanonicalFakeSource(FakeSource):
    """A fake whose scenario default N_R is 10: an explicit N_R=10 is the same run as no N_R."""

    calls: list[str] = []  # every run, in this process (workers=0)

    def canonical(self, setting: Setting) -> tuple:
        return (setting.policy, setting.gamma, setting.kernel_width, setting.n_train or 10)

    def run(self, setting, class_index, episode, seed):
        CanonicalFakeSource.calls.append(setting.name)
        return super().run(setting, class_index, episode, seed)


def test_settings_that_resolve_to_the_same_run_are_run_once():
    settings = [Setting("rl", gamma=0.0, kernel_width=2.0).with_groups("table1"),
                Setting("rl", gamma=0.0, kernel_width=2.0, n_train=10).with_groups("fig5"),
                Setting("rl", gamma=0.0, kernel_width=2.0, n_train=20).with_groups("fig5")]
    spec = SourceSpec("test_experiment_harness:CanonicalFakeSource")
    CanonicalFakeSource.calls.clear()
    s = ex.run_experiment(spec, settings, 2, seed=0, workers=0, progress=False, scenario="fake")
    assert sorted(set(CanonicalFakeSource.calls)) == ["rl(gamma=0,D=2)", "rl(gamma=0,D=2,N_R=20)"]
    assert len(CanonicalFakeSource.calls) == 2 * 3 * 2
    a, b = s["policies"]["rl(gamma=0,D=2)"], s["policies"]["rl(gamma=0,D=2,N_R=10)"]
    assert without_volatile(a)["rate_at_t"] == without_volatile(b)["rate_at_t"]
    assert b["groups"] == ["fig5"] and a["groups"] == ["table1"]
    assert len(s["policies"]) == 3


def test_clutter_like_backgrounds_are_pooled_under_the_bare_name():
    settings = [Setting(p, background=b).with_groups("fig11") for b in ("uniform", "heavy") for p in ("rl", "random")]
    s = ex.run_experiment(SourceSpec(FAKE), settings, 3, seed=0, workers=0, progress=False, scenario="clutter")
    assert s["policies"]["rl"]["episodes"] == 2 * 3 * 3
    assert s["policies"]["rl"]["setting"]["background"] == "pooled"
    assert "rl(bg=uniform)" in s["policies"] and "pose_error_at_t" in s["policies"]["random(bg=heavy)"]


def test_write_outputs_json_tables_and_plots(tmp_path):
    settings = SETTINGS + [Setting("rl", gamma=0.0, kernel_width=2.0, n_train=n).with_groups("fig5") for n in (1, 3)]
    s = ex.run_experiment(SourceSpec(FAKE), settings, 4, seed=1, workers=0, progress=False, scenario="cups")
    paths = ex.write_outputs(s, tmp_path)
    names = {p.name for p in paths}
    assert {"summary.json", "tables.md", "cups_table1_rate.png", "cups_fig5_views_vs_nr.png"} <= names
    back = json.loads((tmp_path / "summary.json").read_text())
    # the theoretical minimum (13/6 views) belongs to the paper's cups A1..B2, not to these fake classes c0..
    assert back["format_version"] == ex.FORMAT_VERSION and "theoretical_min_views" not in back
    assert set(back["policies"]) >= {"random", "info_gain", "rl(gamma=0,D=2)"}
    for p in paths:
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (tmp_path / "tables.md").read_text()
    assert "Unplanned (random)" in md and "Table 1" in md and "t=4" in md
    series = ex.fig5_series(s, [n for n, e in s["policies"].items() if "fig5" in e["groups"]])
    assert [nr for nr, _ in series[0.0]] == [1, 3]


def test_the_theoretical_minimum_is_reported_for_the_papers_cups_only():
    settings = [Setting("random")]
    cups = ex.run_experiment(SourceSpec(FAKE, {"class_names": ["A1", "A2", "B1", "B2"]}), settings, 2, seed=0,
                             workers=0, progress=False, scenario="cups")
    assert cups["theoretical_min_views"] == pytest.approx(13 / 6)
    other = ex.run_experiment(SourceSpec(FAKE, {"n_classes": 4}), settings, 2, seed=0, workers=0, progress=False,
                              scenario="cups")
    assert "theoretical_min_views" not in other


def test_the_summary_and_tables_name_the_object_set_and_an_own_set_has_no_cups_minimum():
    from avr_nodes.core.labels import run_label

    settings = [Setting("random")]
    cups = {"class_names": ["A1", "A2", "B1", "B2"]}
    own = ex.run_experiment(SourceSpec(FAKE, {**cups, "object_set": "/x/my_sets/blocks.yaml"}), settings, 2, seed=0,
                            workers=0, progress=False, scenario="cups")
    assert own["object_set"] == "/x/my_sets/blocks.yaml" and "theoretical_min_views" not in own
    md = ex.markdown_tables(own)
    assert md.splitlines()[0] == "# Results: scenario `cups`, object set `blocks`" and "Theoretical minimum" not in md
    paper = ex.run_experiment(SourceSpec(FAKE, {**cups, "object_set": "cups"}), settings, 2, seed=0, workers=0,
                              progress=False, scenario="cups")
    assert paper["theoretical_min_views"] == pytest.approx(13 / 6)
    assert ex.markdown_tables(paper).splitlines()[0] == "# Results: scenario `cups`, object set `cups`"
    # the planner's summary label is the same helper's
    assert run_label("cups", "/x/my_sets/blocks.yaml") == "scenario cups, object set blocks"
    assert run_label("", "figures") == "object set figures" and run_label("cups", "") == "scenario cups"


def test_cli_end_to_end_on_fake_source(tmp_path, capsys):
    out = tmp_path / "run"
    rc = ex.main(["--scenario", "cups", "--seed", "2", "--episodes-per-class", "3", "--out", str(out),
                  "--policies", "rl,random", "--gammas", "0,1", "--kernel-widths", "5", "--workers", "0",
                  "--no-progress", "--source", FAKE])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert set(s["policies"]) == {"rl(gamma=0,D=5)", "rl(gamma=1,D=5)", "random"}
    assert all(len(e["rate_at_t"]) == s["t_max"] for e in s["policies"].values())
    assert "--gammas 0,1" in s["command"]
    assert "wrote" in capsys.readouterr().out


def test_cli_rewrites_tables_from_a_summary(tmp_path):
    s = ex.run_experiment(SourceSpec(FAKE), SETTINGS, 2, seed=1, workers=0, progress=False, scenario="cups")
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "summary.json").write_text(json.dumps(s))
    assert ex.main(["--from-summary", str(tmp_path / "a" / "summary.json"), "--out", str(tmp_path / "b")]) == 0
    assert (tmp_path / "b" / "tables.md").read_text() == ex.markdown_tables(s)
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(SystemExit, match="format_version"):
        ex.main(["--from-summary", str(tmp_path / "bad.json"), "--out", str(tmp_path / "c")])


def test_cli_rejects_bad_arguments(tmp_path):
    with pytest.raises(SystemExit):
        ex.main(["--scenario", "cups", "--out", str(tmp_path), "--policies", "greedy"])
    with pytest.raises(SystemExit, match="episodes-per-class"):
        ex.main(["--scenario", "cups", "--out", str(tmp_path), "--episodes-per-class", "0", "--source", FAKE])
    with pytest.raises(SystemExit, match="workers"):
        ex.main(["--scenario", "cups", "--out", str(tmp_path), "--workers", "-1", "--source", FAKE])


class _CountingRenderer:
    """A deterministic renderer that counts its calls (``max_shift``/``image_noise_sigma`` as ModelViewRenderer)."""

    def __init__(self, max_shift: float = 0.0, image_noise_sigma: float = 0.0) -> None:
        self.max_shift = max_shift
        self.image_noise_sigma = image_noise_sigma
        self.calls = 0

    def render(self, class_name: str, pose: np.ndarray) -> np.ndarray:
        self.calls += 1
        v = int(np.asarray(pose, dtype=np.float64).reshape(-1)[0] * 10) % 256
        return np.full((4, 4), v + (1 if class_name == "b" else 0), dtype=np.uint8)


def test_memo_render_draws_each_exact_pose_once_and_returns_the_renderers_bytes():
    r = _CountingRenderer()
    assert ex.MemoRender.applies(r)
    assert not ex.MemoRender.applies(_CountingRenderer(max_shift=1.0))
    assert not ex.MemoRender.applies(_CountingRenderer(image_noise_sigma=2.0))
    memo = ex.MemoRender(r.render, size=2)
    first = memo("a", np.array([12.3]))
    again = memo("a", np.array([12.3]))
    np.testing.assert_array_equal(first, r.render("a", np.array([12.3])))
    np.testing.assert_array_equal(first, again)
    assert r.calls == 2 and memo.hits == 1  # the second call came from the memo (the third is the check)
    again[0, 0] = 99  # the caller's copy: the memo keeps the renderer's bytes
    np.testing.assert_array_equal(memo("a", np.array([12.3])), first)
    memo("a", np.array([12.3 + 1e-12]))  # not the exact pose: rendered
    memo("b", np.array([12.3]))  # another class: rendered
    assert memo.misses == 3
    memo("a", np.array([12.3]))  # evicted (size 2): rendered again
    assert memo.misses == 4


def test_tasks_run_in_class_and_episode_blocks_with_records_back_per_setting():
    seen: list[tuple[str, int, int]] = []

    class Recording(FakeSource):
        def run(self, setting, class_index, episode, seed):
            seen.append((setting.name, class_index, episode))
            return super().run(setting, class_index, episode, seed)

    src = Recording()
    settings = [Setting("rl"), Setting("random")]
    out = ex.run_episodes(SourceSpec(FAKE, {}), src, settings, 2, seed=0, workers=0, progress=False)
    assert seen[:4] == [("rl", 0, 0), ("rl", 0, 1), ("random", 0, 0), ("random", 0, 1)]  # a block: both settings
    for s in settings:
        assert [(r.class_index, r.episode) for r in out[s]] == [(c, e) for c in range(3) for e in range(2)]


def test_rate_plots_end_at_100_percent(tmp_path, monkeypatch):
    """A rate of 100 % is drawn at the top of the axis, not under matplotlib's margin up to 104 %."""
    from avr_nodes.experiments import plots

    figures = []

    def keep(plt, fig, path, title=None):
        figures.append(fig)
        return path

    monkeypatch.setattr(plots, "_save", keep)
    s = ex.run_experiment(SourceSpec(FAKE, {"t_max": 8}), SETTINGS, 6, seed=1, workers=0, progress=False,
                          scenario="cups")
    assert max(max(e["rate_at_t"]) for e in s["policies"].values()) == 1.0  # some setting reaches 100 %
    plots.write_plots(s, tmp_path)
    rate_axes = [ax for fig in figures for ax in fig.axes if "rate [%]" in ax.get_ylabel()]
    assert rate_axes and all(ax.get_ylim()[1] == 100.0 and ax.get_ylim()[0] >= 0.0 for ax in rate_axes)
