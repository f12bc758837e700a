"""core.view_sets.views: model views on the grid, test views between them, the nearest recorded view, and the
episode environment over recorded views (motion noise as everywhere, the image's pose as the reached pose)."""
from __future__ import annotations

import numpy as np
import pytest
from view_set_support import drawn_view, write_coil_folder

from avr_nodes.core.model_build import GridCoverageError
from avr_nodes.core.types import PoseSpace
from avr_nodes.core.view_sets import ImageRule, ViewSetEnvironment, ViewSetError, read_view_set, split_views

RULE = ImageRule(24, 24, 30.0)
SPACE = PoseSpace(1)


def test_coil_views_split_into_model_views_on_the_grid_and_test_views_between(tmp_path):
    vs = read_view_set(write_coil_folder(tmp_path / "c", n_classes=2, step=5.0), RULE)
    model, test = split_views(vs, SPACE, np.arange(0.0, 360.0, 10.0), None)
    assert test is not None
    assert model.size == test.size == 72  # 36 + 36 per class
    assert model.poses("obj1")[:, 0].tolist() == list(np.arange(0.0, 360.0, 10.0))
    assert set(test.poses("obj2")[:, 0].tolist()) == set(np.arange(5.0, 360.0, 10.0).tolist())
    # a model view at a grid pose is the recorded image of that pose; the test views never show a model pose
    assert np.array_equal(model.render("obj2", np.array([30.0])), drawn_view(1, 30.0))
    assert np.array_equal(test.render("obj2", np.array([31.0])), drawn_view(1, 35.0))
    assert test.nearest("obj1", np.array([359.0]))[1].tolist() == [355.0]
    assert test.nearest("obj1", np.array([1.0]))[1:] == (pytest.approx([5.0]), pytest.approx(4.0))


def test_every_view_on_the_grid_leaves_no_test_views(tmp_path):
    vs = read_view_set(write_coil_folder(tmp_path / "c", n_classes=1, step=10.0), RULE)
    model, test = split_views(vs, SPACE, np.arange(0.0, 360.0, 10.0), None)
    assert test is None and model.size == 36


def test_a_grid_without_recorded_views_names_the_gaps_and_a_step_that_fits(tmp_path):
    vs = read_view_set(write_coil_folder(tmp_path / "c", n_classes=1, step=5.0), RULE)
    with pytest.raises(GridCoverageError) as exc:
        split_views(vs, SPACE, np.arange(0.0, 360.0, 3.0), None)
    text = str(exc.value)
    assert "\n" not in text and "class obj1:" in text and "at 3, 6," in text
    assert "multiple of the views' spacing (5 deg), e.g. 10" in text


def test_a_class_with_every_view_on_the_grid_has_no_test_views(tmp_path):
    folder = write_coil_folder(tmp_path / "c", n_classes=2, step=5.0)
    for az in np.arange(5.0, 360.0, 10.0):
        (folder / f"obj2__{az:g}.png").unlink()
    with pytest.raises(ViewSetError) as exc:
        split_views(read_view_set(folder, RULE), SPACE, np.arange(0.0, 360.0, 10.0), None)
    assert "class obj2 has no view off the model grid" in str(exc.value)


def test_environment_shows_the_nearest_recorded_view_and_reports_its_pose(tmp_path):
    vs = read_view_set(write_coil_folder(tmp_path / "c", n_classes=2, step=5.0), RULE)
    _, test = split_views(vs, SPACE, np.arange(0.0, 360.0, 10.0), None)
    assert test is not None
    env = ViewSetEnvironment(test, SPACE, motion_sigma=1.0, rng=3)
    image = env.reset(1, np.array([12.0]))
    assert env.true_pose.tolist() == [15.0] and env.executed_pose.tolist() == [12.0]
    assert env.pose_error_deg == pytest.approx(3.0)
    assert np.array_equal(image, drawn_view(1, 15.0))
    errors, shown = [], []
    for _ in range(40):
        image = env.move(np.array([7.0]))
        shown.append(env.true_pose[0])
        errors.append(env.pose_error_deg)
        assert np.array_equal(image, drawn_view(1, env.true_pose[0]))
    # the moves carry on from the executed pose (7 degrees plus noise each), not from the shown views
    assert env.executed_pose[0] == pytest.approx((12.0 + 40 * 7.0) % 360.0, abs=25.0)
    assert max(errors) <= 5.0 + 1e-9 and min(errors) < 2.0
    assert all(s % 10.0 == 5.0 for s in shown)
    again = ViewSetEnvironment(test, SPACE, motion_sigma=1.0, rng=3)
    again.reset(1, np.array([12.0]))
    assert [again.move(np.array([7.0])) is not None and float(again.true_pose[0]) for _ in range(40)] == shown
