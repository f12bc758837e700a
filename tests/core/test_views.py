"""Reachable views (core.views): ViewLimits, MoveSet and CellViews, with properties checked by hypothesis."""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from avr_nodes.core.angles import wrap_azimuth, wrap_signed
from avr_nodes.core.types import PoseSpace
from avr_nodes.core.views import CellViews, MoveSet, ViewLimits

PROPS = settings(max_examples=150, derandomize=True, database=None, deadline=None,
                 suppress_health_check=list(HealthCheck))
S1 = PoseSpace(1)
S2 = PoseSpace(2, (10.0, 80.0))


@st.composite
def sectors(draw: st.DrawFn) -> tuple[tuple[float, float], ...]:
    """One to three azimuth sectors, some wrapping past 360 or starting below 0."""
    out = []
    for _ in range(draw(st.integers(1, 3))):
        lo = draw(st.floats(-360.0, 360.0, allow_nan=False))
        width = draw(st.floats(0.5, 360.0, allow_nan=False))
        out.append((lo, lo + width))
    return tuple(out)


@st.composite
def limits_2d(draw: st.DrawFn) -> ViewLimits:
    lo = draw(st.floats(10.0, 70.0, allow_nan=False))
    hi = draw(st.floats(lo + 1.0, 80.0, allow_nan=False))
    return ViewLimits(draw(sectors()), draw(st.one_of(st.none(), st.just((lo, hi)))))


views_1d = st.floats(0.0, 359.999, allow_nan=False).map(lambda a: np.array([a]))
views_2d = st.tuples(st.floats(0.0, 359.999, allow_nan=False), st.floats(10.0, 80.0, allow_nan=False)).map(np.array)


def circ(a: float, b: float) -> float:
    return float(abs(wrap_signed(a - b)))


# -------------------------------------------------------------------------------------------- ViewLimits

def test_limits_validate_and_name_the_defect():
    assert ViewLimits().unrestricted and ViewLimits(((0.0, 360.0),)).unrestricted
    assert not ViewLimits(((0.0, 90.0),)).unrestricted and not ViewLimits((), (20.0, 50.0)).unrestricted
    for bad, text in ((((90.0, 0.0),), "lo < hi"), (((0.0, 400.0),), "hi - lo <= 360"),
                      (((0.0, float("nan")),), "finite"), (((1.0,),), r"\[lo, hi\] pairs")):
        with pytest.raises(ValueError, match=text):
            ViewLimits(bad)
    with pytest.raises(ValueError, match="elevation_deg"):
        ViewLimits((), (50.0, 20.0))
    with pytest.raises(ValueError, match="view_azimuth_sectors"):
        ViewLimits.from_settings([[0, 90, 180]], [])
    with pytest.raises(ValueError, match="view_azimuth_sectors: .*lo < hi"):
        ViewLimits.from_settings([[90, 0]], [])
    with pytest.raises(ValueError, match="view_elevation_band"):
        ViewLimits.from_settings([], [30])
    with pytest.raises(ValueError, match="does not overlap"):
        ViewLimits((), (81.0, 89.0)).band(S2)
    assert ViewLimits.from_settings([[0, 90]], []) == ViewLimits(((0.0, 90.0),))
    assert ViewLimits.from_settings(None, [20, 40]).band(S2) == (20.0, 40.0)


def test_a_wrapping_sector_is_one_arc_and_overlaps_merge():
    np.testing.assert_allclose(ViewLimits(((300.0, 420.0),)).arcs, [[300.0, 120.0]])
    np.testing.assert_allclose(ViewLimits(((-60.0, 60.0),)).arcs, [[300.0, 120.0]])
    np.testing.assert_allclose(ViewLimits(((0.0, 90.0), (80.0, 100.0), (200.0, 210.0))).arcs,
                               [[0.0, 100.0], [200.0, 10.0]])
    assert ViewLimits(((0.0, 200.0), (190.0, 370.0))).unrestricted
    inside = ViewLimits(((300.0, 420.0),)).contains(np.array([[310.0], [10.0], [60.0], [100.0], [299.0]]))
    assert inside.tolist() == [True, True, True, False, False]


def test_nearest_and_moves_from_known_values():
    lim = ViewLimits(((300.0, 420.0),))
    np.testing.assert_allclose(lim.nearest(np.array([100.0])), [60.0])
    np.testing.assert_allclose(lim.nearest(np.array([[250.0], [330.0]])), [[300.0], [330.0]])
    assert lim.moves_from(np.array([0.0]), S1) == MoveSet(((-60.0, 60.0),))
    assert lim.moves_from(np.array([200.0]), S1) == MoveSet(((-180.0, -140.0), (100.0, 180.0)))
    two = ViewLimits(((0.0, 90.0),), (20.0, 50.0)).moves_from(np.array([45.0, 30.0]), S2)
    assert two == MoveSet(((-45.0, 45.0),), (-10.0, 20.0))
    assert ViewLimits().moves_from(np.array([3.0, 40.0]), S2) == MoveSet(((-180.0, 180.0),), (-30.0, 40.0))


def test_flat_settings_round_trip_and_defaults():
    lim = ViewLimits(((0.0, 90.0), (180.0, 200.0)), (20.0, 50.0))
    flat = lim.flat_settings()
    assert flat == {"view_azimuth_sectors": [0.0, 90.0, 180.0, 200.0], "view_elevation_band": [20.0, 50.0]}
    assert ViewLimits.from_flat(flat["view_azimuth_sectors"], flat["view_elevation_band"]) == lim
    every = ViewLimits().flat_settings()
    assert ViewLimits.from_flat(every["view_azimuth_sectors"], every["view_elevation_band"]).unrestricted
    with pytest.raises(ValueError, match="even count"):
        ViewLimits.from_flat([0.0, 90.0, 120.0], [0.0, 90.0])


@PROPS
@given(sectors(), st.integers(0, 2**31 - 1))
def test_samples_lie_in_the_limits_and_cover_them_uniformly(az, seed):
    lim = ViewLimits(az)
    v = lim.sample(np.random.default_rng(seed), 400, S1)
    assert v.shape == (400, 1) and lim.contains(v).all()
    # uniform over the allowed azimuths: the share in each arc follows its length
    arcs = lim.arcs
    if arcs.shape[0] > 1:
        share = [np.mean(ViewLimits(((s, s + n),)).contains(v)) for s, n in arcs]
        np.testing.assert_allclose(share, arcs[:, 1] / arcs[:, 1].sum(), atol=0.12)


@PROPS
@given(limits_2d(), st.integers(0, 2**31 - 1))
def test_2d_samples_lie_in_the_limits_and_the_band(lim, seed):
    v = lim.sample(np.random.default_rng(seed), 50, S2)
    lo, hi = lim.band(S2)
    assert lim.contains(v).all() and np.all((v[:, 1] >= lo) & (v[:, 1] <= hi))


@PROPS
@given(sectors(), views_1d)
def test_nearest_is_allowed_and_no_allowed_view_is_nearer(az, view):
    lim = ViewLimits(az)
    near = lim.nearest(view)
    assert lim.contains(near).all()
    if lim.contains(view).all():
        np.testing.assert_allclose(near, view)
    else:  # no allowed view on a fine grid is nearer
        grid = lim.sample(np.random.default_rng(0), 2000, S1)
        best = min(circ(float(g), float(view[0])) for g in grid[:, 0])
        assert circ(float(near[0]), float(view[0])) <= best + 1e-6


@PROPS
@given(sectors(), views_1d, st.floats(-180.0, 180.0, allow_nan=False))
def test_a_move_is_allowed_exactly_when_its_target_is(az, view, move):
    lim = ViewLimits(az)
    moves = lim.moves_from(view, S1)
    target = wrap_azimuth(view + move)
    assert bool(moves.contains(np.array([move]))[0]) == bool(lim.contains(target)[0]) or \
        min(circ(float(target[0]), e) for s, n in lim.arcs for e in (s, s + n)) < 1e-6  # at an edge: either


@PROPS
@given(limits_2d(), views_2d, st.integers(0, 2**31 - 1))
def test_every_sampled_move_leads_into_the_limits(lim, view, seed):
    moves = lim.moves_from(view, S2)
    m = moves.sample(np.random.default_rng(seed), 64)
    assert moves.contains(m).all()
    targets = S2.wrap(view[None, :] + m)
    assert lim.contains(targets).all()


@PROPS
@given(sectors(), views_1d, st.lists(st.floats(-400.0, 400.0, allow_nan=False), min_size=1, max_size=8))
def test_project_returns_contained_moves_and_keeps_allowed_ones(az, view, raw):
    moves = ViewLimits(az).moves_from(view, S1)
    m = np.array(raw)[:, None]
    p = moves.project(m)
    assert p.shape == m.shape and moves.contains(p).all() and np.all(np.abs(p) <= 180.0)
    kept = moves.contains(m)
    np.testing.assert_allclose(wrap_signed(p[kept] - m[kept]), 0.0, atol=1e-9)  # the same move (modulo 360)


@PROPS
@given(views_2d, st.floats(-180.0, 180.0, allow_nan=False), st.floats(-90.0, 90.0, allow_nan=False))
def test_unrestricted_limits_allow_every_move_in_the_band(view, d_az, d_el):
    moves = ViewLimits().moves_from(view, S2)
    target = view[1] + d_el
    if min(abs(target - 10.0), abs(target - 80.0)) > 1e-6:  # at the band's edge the tolerance decides
        assert bool(moves.contains(np.array([d_az, d_el]))[0]) == (10.0 <= target <= 80.0)
    assert ViewLimits().moves_from(view[:1], S1).contains(np.array([[d_az]])).all()


# ---------------------------------------------------------------------------------------------- MoveSet

def test_move_set_validates_and_round_trips_json():
    m = MoveSet(((100.0, 180.0), (-180.0, -140.0)), (-10.0, 20.0))
    assert m.azimuth_deg == ((-180.0, -140.0), (100.0, 180.0)) and m.dims == 2  # sorted
    assert MoveSet.from_dict(json.loads(json.dumps(m.to_dict()))) == m
    assert m.contains(np.array([[180.0, 0.0], [-180.0, 0.0], [0.0, 0.0], [120.0, 25.0]])).tolist() == \
        [True, True, False, False]
    lo, hi = m.bounds()
    np.testing.assert_allclose(lo, [-180.0, -10.0])
    np.testing.assert_allclose(hi, [180.0, 20.0])
    for bad, text in (({"azimuth_deg": []}, "at least one"), ({"azimuth_deg": [[-200.0, 0.0]]}, "inside"),
                      ({"elevation_deg": [0.0, 1.0]}, "azimuth_deg"),
                      ({"azimuth_deg": [[0.0, 1.0]], "elevation_deg": [2.0, 1.0]}, "elevation_deg")):
        with pytest.raises(ValueError, match=text):
            MoveSet.from_dict(bad)
    with pytest.raises(ValueError, match="1-D move set"):
        MoveSet(((0.0, 1.0),)).contains(np.array([[0.0, 0.0]]))


def test_azimuth_grid_spreads_over_the_set_with_its_ends():
    grid = MoveSet(((-45.0, 45.0),)).azimuth_grid(4)
    np.testing.assert_allclose(grid, [-45.0, -15.0, 15.0, 45.0])
    split = MoveSet(((-180.0, -150.0), (150.0, 180.0))).azimuth_grid(3)
    np.testing.assert_allclose(split, [150.0, 180.0, -150.0])  # one arc through the back: 150..210
    two = MoveSet(((-90.0, -60.0), (60.0, 90.0))).azimuth_grid(3)
    np.testing.assert_allclose(two, [-90.0, 60.0, 90.0])  # end to end: -90..-60, then 60..90
    np.testing.assert_allclose(MoveSet(((10.0, 10.0),)).azimuth_grid(2), [10.0, 10.0])


@PROPS
@given(st.integers(0, 2**31 - 1))
def test_move_sample_is_uniform_over_the_intervals(seed):
    m = MoveSet(((-180.0, -170.0), (0.0, 30.0)))
    s = m.sample(np.random.default_rng(seed), 2000)[:, 0]
    assert m.contains(s[:, None]).all()
    assert 0.18 < float(np.mean(s < -100.0)) < 0.32  # 10 of 40 degrees


# -------------------------------------------------------------------------------------------- CellViews

def test_cell_views_start_in_the_limits_keep_the_relative_pose_and_project_targets():
    lim = ViewLimits(((0.0, 90.0),))
    views = CellViews(lim, S1)
    rel = views.start(np.array([200.0]), np.random.default_rng(3))
    np.testing.assert_allclose(rel, [200.0])  # the relative start pose is the one given
    cell = views.cell_view(rel)
    assert lim.contains(cell).all()
    np.testing.assert_allclose(views.commanded, cell)
    np.testing.assert_allclose(views.relative_pose(cell), rel)
    # an allowed move is executed as given; one whose target is outside goes to the nearest allowed view
    allowed = views.allowed_moves()
    inside = allowed.sample(np.random.default_rng(0), 1)[0]
    np.testing.assert_array_equal(views.command(inside), inside)
    far = views.command(np.array([180.0]))
    assert lim.contains(views.commanded).all() and float(far[0]) != 180.0
    # a noisy reached view outside the limits is moved to the nearest allowed one
    outside = views.relative_pose(np.array([120.0]))
    np.testing.assert_allclose(views.cell_view(views.settle(outside)), [90.0])


def test_cell_views_start_elevation_moves_into_the_band():
    views = CellViews(ViewLimits(((0.0, 90.0),), (20.0, 40.0)), S2)
    rel = views.start(np.array([10.0, 70.0]), np.random.default_rng(1))
    assert rel[1] == 40.0 and 0.0 <= views.cell_view(rel)[0] <= 90.0
    with pytest.raises(ValueError, match="does not overlap"):
        CellViews(ViewLimits((), (85.0, 89.0)), S2)
