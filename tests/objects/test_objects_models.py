"""Models from recorded views (issue 16): ``views_on_grid`` + ``build_model`` (the statistics of a rendered
model), the gaps named, a scenario's ``model_file`` loaded instead of rendering and checked against the scenario,
and ``teach`` -> bag -> ``build_model --from-bag`` through the executables (resumed after an interruption)."""
from __future__ import annotations

import subprocess

import numpy as np
import pytest

from avr_nodes.core.model_build import GridCoverageError, build_model, views_on_grid
from support.nodes_harness import CLASSES, SPACE, render
from support.ros import installed

GRID = np.arange(0.0, 360.0, 30.0)


def _recorded(jitter: float, rng: np.random.Generator, skip: set[tuple[str, float]] = frozenset()) -> list:
    """Recorded views: each grid pose reached with a small error (the image is the grid pose's, as the
    pose error of a reached view is what the binning must tolerate)."""
    out = []
    for c in CLASSES:
        for a in GRID:
            if (c, a) not in skip:
                reached = np.array([(a + rng.uniform(-jitter, jitter)) % 360.0])
                out.append((c, reached, render(c, np.array([a]))))
    return out


def test_a_model_of_recorded_views_equals_the_rendered_model():
    views = _recorded(10.0, np.random.default_rng(0))
    lookup = views_on_grid(views, CLASSES, SPACE, GRID, None)
    kw = dict(extractor="pca", n_components=6, n_noisy=4, progress=False, rng=3)
    taught = build_model(lookup, CLASSES, SPACE, GRID, **kw)
    rendered = build_model(render, CLASSES, SPACE, GRID, **kw)
    np.testing.assert_array_equal(taught.features, rendered.features)
    np.testing.assert_array_equal(taught.stat_mean, rendered.stat_mean)
    np.testing.assert_array_equal(taught.stat_cov, rendered.stat_cov)
    assert taught.checksum == rendered.checksum  # the same inputs: the same model


def test_views_that_leave_grid_points_uncovered_are_refused_naming_the_gaps():
    views = _recorded(2.0, np.random.default_rng(1), skip={("stripes_b", 60.0), ("stripes_b", 90.0)})
    with pytest.raises(GridCoverageError, match=r"class stripes_b: 2 of 12 grid views missing at azimuth 60, 90"):
        views_on_grid(views, CLASSES, SPACE, GRID, None)
    far = [(c, p + 20.0, im) if (c, float(p[0])) == ("stripes_a", 0.0) else (c, p, im)
           for c, p, im in _recorded(0.0, np.random.default_rng(2))]  # 20 degrees off: beyond half a step
    with pytest.raises(GridCoverageError, match=r"class stripes_a: 1 of 12 grid views missing at azimuth 0\b"):
        views_on_grid(far, CLASSES, SPACE, GRID, None)
    with pytest.raises(GridCoverageError, match=r"class\(es\) teapot that the scenario does not have"):
        views_on_grid([*views, ("teapot", np.array([0.0]), views[0][2])], CLASSES, SPACE, GRID, None)


@pytest.fixture(scope="module")
def small_cups(tmp_path_factory):
    pytest.importorskip("pybullet")
    from avr_nodes.core.scenario import Scenario

    root = tmp_path_factory.mktemp("taught")
    scenario = Scenario.load("cups").replace(model_azimuth_step_deg=30.0, n_train_episodes=1, n_noisy=4)
    return root, scenario, scenario.save(root / "cups.yaml")


@pytest.mark.ros
@pytest.mark.sim
def test_teach_resumes_and_build_model_from_its_bags_is_used_through_model_file(small_cups):
    from avr_nodes.assembly import Pipeline
    from avr_nodes.core.model import ModelMismatchError

    root, scenario, path = small_cups
    env, teach = installed("avr_nodes", "teach", AVR_CACHE_DIR=str(root / "cache"))
    _, build = installed("avr_nodes", "build_model")
    common = ["--scenario", str(path), "--out", str(root / "bag"), "--no-progress"]
    first = subprocess.run([str(teach), *common, "--class", "A1", "--max-views", "5"], env=env, capture_output=True,
                           text=True, timeout=180)  # stops after 5 views, as an interruption would
    assert first.returncode == 0, first.stderr
    out = root / "model.npz"
    gaps = subprocess.run([str(build), "--from-bag", str(root / "bag"), "--scenario", str(path), "--out", str(out),
                           "--no-progress"], env=env, capture_output=True, text=True, timeout=180)
    assert gaps.returncode == 1 and "class A1: 7 of 12 grid views missing at azimuth 150, 180" in gaps.stderr
    assert "class B2: 12 of 12" in gaps.stderr and not out.exists()
    rest = subprocess.run([str(teach), *common], env=env, capture_output=True, text=True, timeout=300)
    assert rest.returncode == 0, rest.stderr
    assert f"43 views to record into {root / 'bag' / 'part-001'}" in rest.stdout  # only what was missing
    again = subprocess.run([str(teach), *common], env=env, capture_output=True, text=True, timeout=120)
    assert "already holds every grid view" in again.stdout
    built = subprocess.run([str(build), "--from-bag", str(root / "bag"), "--scenario", str(path), "--out", str(out),
                            "--no-progress"], env=env, capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stderr
    assert "4 classes x 12 grid views from 48 captures" in built.stdout

    pipe = Pipeline(scenario.replace(model_file=str(out)), cache_dir=root / "cache", progress=False)
    rendered = Pipeline(scenario, cache_dir=root / "cache", progress=False)
    try:
        taught = pipe.model()
        assert taught.inputs["settings"]["render"]["source"] == "recorded views"
        model = rendered.model()
        assert taught.class_names == model.class_names and np.array_equal(taught.azimuths, model.azimuths)
        assert taught.checksum != model.checksum  # views of another source (the eigenspace is fitted to them)
        other = Pipeline(scenario.replace(model_file=str(out), n_components=5), cache_dir=root / "cache",
                         progress=False)
        with pytest.raises(ModelMismatchError, match=r"other settings than scenario cups \(.*n_components"):
            other.model()
        split = Pipeline(scenario.replace(model_file=str(out), between_class_components=2), cache_dir=root / "cache",
                         progress=False)
        with pytest.raises(ModelMismatchError, match=r"between_class_components: file has null, scenario 2"):
            split.model()
        missing = Pipeline(scenario.replace(model_file=str(root / "none.npz")), cache_dir=root / "cache",
                           progress=False)
        with pytest.raises(FileNotFoundError, match=r"none\.npz .*does not exist; build it with `build_model "
                                                    r"--from-bag"):
            missing.model()
    finally:
        pipe.close()
        rendered.close()


def _recognised(pipe, episodes: int = 160, t: int = 2) -> list[bool]:
    """Per episode (fixed seeds, start poses and world): whether the top class after ``t`` views (or at an earlier
    decision) is the true one; random moves, so that no experience base enters the comparison."""
    from avr_nodes.core.episode import run_episode

    env = pipe.make_environment("views", seed=7)
    lik, term, policy = pipe.observation_model(), pipe.termination(), pipe.make_policy("random")
    starts = np.random.default_rng(8).uniform(0.0, 360.0, episodes)
    hits = []
    for i in range(episodes):
        cls = i % len(pipe.class_names)
        res = run_episode(env, lik, pipe.make_filter(100 + i), policy, term, cls, np.array([starts[i]]),
                          np.random.default_rng(200 + i))
        hits.append(res.steps[min(t, res.n_views) - 1].top_class == cls)
    return hits


@pytest.mark.sim
def test_a_model_of_the_simulators_captures_recognises_like_the_rendered_model(tmp_path):
    """What teach records (the simulator's images, through the arm, at the poses it reached) built into a model
    (views_on_grid + build_model, as build_model --from-bag does) recognises the cups like the rendered model:
    the same episodes, the rate after two views within 5 points (measured: 109 and 110 of 160). The full-size
    figure (100 episodes per class, the learned policy: 97.5 against 97.2 %) is in docs/your-objects.md."""
    pytest.importorskip("pybullet")
    from avr_nodes.assembly import Pipeline
    from avr_nodes.core.scenario import Scenario

    scenario = Scenario.load("cups").replace(model_azimuth_step_deg=5.0, n_noisy=30)
    rendered = Pipeline(scenario, cache_dir=tmp_path / "cache", progress=False)
    sim = rendered.make_environment("sim", seed=0)
    try:
        views = []
        for name in rendered.class_names:
            for a in scenario.model_azimuths():
                image = sim.reset(name, [float(a)])
                views.append((name, sim.true_pose, image))  # the reached pose, not the commanded one
    finally:
        sim.close()
    assert max(abs((p[0] - a + 180.0) % 360.0 - 180.0) for (_, p, _), a in
               zip(views, np.tile(scenario.model_azimuths(), 4))) > 0.0  # the arm reaches near, not on, the grid
    lookup = views_on_grid(views, rendered.class_names, scenario.space, scenario.model_azimuths(), None)
    model = build_model(lookup, rendered.class_names, scenario.space, scenario.model_azimuths(), None,
                        settings=rendered.model_build_settings(render={"source": "recorded views"}), rng=scenario.seed,
                        progress=False)
    path = model.save(tmp_path / "taught.npz")
    taught = Pipeline(scenario.replace(model_file=str(path)), cache_dir=tmp_path / "cache", progress=False)
    try:
        with_taught, with_rendered = _recognised(taught), _recognised(rendered)
    finally:
        taught.close()
        rendered.close()
    n = len(with_rendered)
    print(f"after two views: taught {sum(with_taught)}, rendered {sum(with_rendered)} of {n}, "
          f"alike {sum(a == b for a, b in zip(with_taught, with_rendered))}")
    assert sum(with_rendered) >= 0.6 * n  # a comparison of models that recognise something
    assert abs(sum(with_taught) - sum(with_rendered)) <= 0.05 * n
    # one differing likelihood value sends a particle filter elsewhere, so single episodes part ways; two
    # independent recognisers at this rate would agree in ~57 % of the episodes
    assert sum(a == b for a, b in zip(with_taught, with_rendered)) >= 0.65 * n
