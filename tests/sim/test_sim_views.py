"""Model views and object sets: determinism, the cache, validation, the cups' imprint windows."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pybullet")

from avr_sim.objects import (  # noqa: E402
    CUP_VISIBLE_FRACTION,
    CUP_WINDOW_DEG,
    FIGURES,
    FIGURES_GEOMETRY_VERSION,
    OBJECT_SETS,
    object_set,
)
from avr_sim.views import ModelViewRenderer  # noqa: E402

pytestmark = pytest.mark.sim


@pytest.fixture
def cache(tmp_path):
    return tmp_path / "cache"


def test_registry_names():
    assert set(OBJECT_SETS) == {"cups", "figures", "objects10"}
    assert object_set("cups").class_names == ("A1", "A2", "B1", "B2")
    assert object_set("figures").class_names == ("bare", "quiver", "lamp", "quiver_lamp")
    assert len(set(object_set("objects10").class_names)) == 10
    with pytest.raises(ValueError, match="unknown object set 'nope'"):
        object_set("nope")


@pytest.mark.parametrize("name", sorted(OBJECT_SETS))
def test_every_object_renders_something_distinct(name, cache):
    # the figures' items show from opposite sides only: compare a front and a back view side by side
    poses = [[30.0, 30.0], [200.0, 30.0]] if name == "figures" else [[30.0, 30.0]]
    with ModelViewRenderer(name, cache_dir=cache, encoding="rgb8") as r:
        imgs = {c: np.concatenate([r.render(c, q) for q in poses], axis=1) for c in r.class_names}
        empty = np.concatenate([r.render(r.class_names[0], q) for q in poses], axis=1)  # same views again
    for c, img in imgs.items():
        assert img.shape == (64, 64 * len(poses), 3) and img.dtype == np.uint8
        assert img.std() > 5, f"{name}/{c} looks empty"
    assert np.array_equal(empty, imgs[r.class_names[0]])
    if name != "cups":  # the cups are identical away from their imprints
        names = list(imgs)
        for i in range(len(names)):
            for j in range(i + 1, len(names)):
                assert np.any(imgs[names[i]] != imgs[names[j]]), (names[i], names[j])


def test_same_seed_same_bytes_with_noise_and_shift(cache):
    kw = dict(image_noise_sigma=5.0, object_shift_px=16.0, background="heavy", cache_dir=cache)
    poses = [[10.0, 20.0], [123.4, 55.5], [300.0, 80.0]]
    with ModelViewRenderer("objects10", seed=3, **kw) as a, ModelViewRenderer("objects10", seed=3, **kw) as b:
        ia = [a.render("duck", q).tobytes() for q in poses]
        ib = [b.render("duck", q).tobytes() for q in poses]
    assert ia == ib
    with ModelViewRenderer("objects10", seed=4, **kw) as c:
        ic = [c.render("duck", q).tobytes() for q in poses]
        # reseeding through the public rng (e.g. per episode) replays seed 3's bytes
        c.rng = np.random.default_rng(3)
        assert [c.render("duck", q).tobytes() for q in poses] == ia
        with pytest.raises(TypeError, match="Generator"):
            c.rng = 3  # type: ignore[assignment]
    assert ic != ia


def test_shift_moves_the_object(cache):
    with ModelViewRenderer("cups", width=128, height=128, cache_dir=cache) as r:
        base = r.render("A1", [90.0, 10.0])
        shifted_r = r.stage.render_rgb(r.stage.world_viewpoint(90.0, 10.0, r.radius), r.stage.centre, (0, 0, 1),
                                       128, 128, r.fov_deg, shift_px=(8.0, 0.0))[0]
    import cv2

    shifted = cv2.cvtColor(shifted_r, cv2.COLOR_RGB2GRAY)
    dark_a = np.nonzero((base < 60).any(axis=0))[0]  # columns holding the letter's ink
    dark_b = np.nonzero((shifted < 60).any(axis=0))[0]
    assert abs((dark_b.mean() - dark_a.mean()) - 8.0) < 1.5


def test_bad_requests_raise_clear_errors(cache):
    with ModelViewRenderer("cups", cache_dir=cache) as r:
        with pytest.raises(ValueError, match="outside the allowed band"):
            r.render("A1", [0.0, 85.0])
        with pytest.raises(ValueError, match="finite"):
            r.render("A1", [np.nan, 30.0])
        with pytest.raises(ValueError, match="azimuth"):
            r.render("A1", [1.0, 2.0, 3.0])
        with pytest.raises(ValueError, match="not in object set 'cups'"):
            r.render("C3", [0.0])
        assert r.render("A1", [0.0]).shape == (64, 64)  # still usable
    with pytest.raises(RuntimeError, match="closed"):
        r.render("A1", [0.0])
    with pytest.raises(ValueError, match="encoding"):
        ModelViewRenderer("cups", encoding="bgr8", cache_dir=cache)
    with pytest.raises(ValueError, match="background"):
        ModelViewRenderer("cups", background="wild", cache_dir=cache)


def test_render_grid_is_cached_and_matches_render(cache):
    poses = np.array([[0.0, 30.0], [45.5, 12.0], [200.0, 70.0]])
    with ModelViewRenderer("figures", cache_dir=cache) as r:
        grid = r.render_grid("lamp", poses)
        path, _ = r.cache_path("lamp", poses)
        assert path.exists()
        single = np.stack([r.render("lamp", q) for q in poses])
        np.testing.assert_array_equal(grid, single)
        with np.load(path, allow_pickle=False) as data:
            assert int(data["format_version"]) == 1
        again = r.render_grid("lamp", poses)
        np.testing.assert_array_equal(again, grid)
        path.write_bytes(b"garbage")  # a damaged cache is re-rendered, not trusted
        np.testing.assert_array_equal(r.render_grid("lamp", poses), grid)
    with ModelViewRenderer("figures", cache_dir=cache, width=32, height=32) as r2:
        assert r2.cache_path("lamp", poses)[0] != path
        assert r2.render_grid("lamp", poses).shape == (3, 32, 32)


def test_geometry_version_enters_the_cache_key_of_its_set_only(cache):
    poses = np.array([[0.0, 30.0]])
    with ModelViewRenderer("cups", cache_dir=cache) as cups:
        assert "geometry_version" not in cups.settings()  # unversioned sets keep their keys (committed bags)
    with ModelViewRenderer("figures", cache_dir=cache) as fig:
        assert fig.settings()["geometry_version"] == FIGURES_GEOMETRY_VERSION >= 2
        path, key = fig.cache_path("bare", poses)
    bumped = dataclasses.replace(FIGURES, geometry_version=FIGURES_GEOMETRY_VERSION + 1)
    with ModelViewRenderer(bumped, cache_dir=cache) as fig2:
        path2, key2 = fig2.cache_path("bare", poses)
    assert key2 != key and path2 != path


def test_figure_items_show_from_their_own_side_only(cache):
    """Geometry 3: quiver pixels only from the back (|az - 180| < 90), lamp pixels only from the front (|az| < 90);
    from the left and right (az 90, 270), edge-on, every variant gives the same image."""
    az = np.arange(0.0, 360.0, 10.0)
    poses = np.column_stack([az, np.full_like(az, 20.0)])
    with ModelViewRenderer("figures", cache_dir=cache) as r:
        bare, quiver, lamp, both = (r.render_grid(c, poses) for c in r.class_names)
    for imgs, centre in ((quiver, 180.0), (lamp, 0.0)):
        counts = np.array([_ink(i, b) for i, b in zip(imgs, bare, strict=True)])
        off = np.abs((az - centre + 180.0) % 360.0 - 180.0)
        assert counts[off == 0].min() >= 40  # clearly visible from its own side
        assert np.all(counts[off >= 90] == 0), counts
        assert counts[off == 80].min() >= 1  # still (a little) from 80 degrees off
        assert 150.0 <= 10.0 * np.count_nonzero(counts) <= 180.0, counts  # its azimuth window, degrees
    sides = np.isin(az, [90.0, 270.0])
    for imgs in (quiver, lamp, both):
        np.testing.assert_array_equal(imgs[sides], bare[sides])


def test_one_figure_view_shows_one_item_at_most_and_mostly_one(cache):
    """Geometry 3 over the whole band: no pose shows both items (what makes a second view worth planning),
    and few show neither (what lets one view be right about half the time, the paper's 44-46 %)."""
    az = np.arange(0.0, 360.0, 10.0)
    poses = np.array([[a, e] for e in (10.0, 45.0, 80.0) for a in az])
    with ModelViewRenderer("figures", cache_dir=cache) as r:
        bare, quiver, lamp = (r.render_grid(c, poses) for c in ("bare", "quiver", "lamp"))
    q = np.array([_ink(i, b) for i, b in zip(quiver, bare, strict=True)]) > 0
    lo = np.array([_ink(i, b) for i, b in zip(lamp, bare, strict=True)]) > 0
    assert not np.any(q & lo), poses[q & lo]
    assert np.mean(~q & ~lo) < 0.2, np.mean(~q & ~lo)
    for e in (10.0, 45.0, 80.0):  # every elevation of the band shows each item from its side
        on = poses[:, 1] == e
        assert q[on].any() and lo[on].any()


def _ink(img: np.ndarray, blank: np.ndarray) -> int:
    return int(np.count_nonzero(np.abs(img.astype(int) - blank.astype(int)) > 40))


def test_cup_imprint_windows(cache):
    """Letter pixels show over ~150 deg centred at 90, digit pixels over ~150 deg centred at 270."""
    az = np.arange(0.0, 360.0, 2.5)
    with ModelViewRenderer("cups", width=64, height=64, cache_dir=cache, fixed_elevation=20.0) as r:
        blank = r.render_grid("blank", az[:, None])
        letter = np.array([_ink(i, b) for i, b in zip(r.render_grid("only_A", az[:, None]), blank)])
        digit = np.array([_ink(i, b) for i, b in zip(r.render_grid("only_1", az[:, None]), blank)])
        a1 = r.render_grid("A1", az[:, None])
    for counts, centre in ((letter, 90.0), (digit, 270.0)):
        visible = counts >= CUP_VISIBLE_FRACTION * counts.max()
        width = visible.sum() * 2.5
        assert abs(width - CUP_WINDOW_DEG) <= 15.0, width
        d = (az[visible] - centre + 180.0) % 360.0 - 180.0
        assert abs(d.mean()) < 5.0 and abs(d).max() <= CUP_WINDOW_DEG / 2 + 10
        assert counts[az == (centre + 180.0) % 360.0][0] == 0  # seen from the far side: nothing
    # a random view shows an imprint with probability ~5/6
    either = (letter >= CUP_VISIBLE_FRACTION * letter.max()) | (digit >= CUP_VISIBLE_FRACTION * digit.max())
    assert abs(either.mean() - 5 / 6) < 0.05
    # A1 differs from the blank cup exactly where some imprint shows
    diff = np.array([_ink(i, b) for i, b in zip(a1, blank)])
    assert np.all((diff > 0) == ((letter > 0) | (digit > 0)))


def test_backgrounds_add_clutter_in_order(cache):
    """Mild and heavy clutter change the pixels around the object; heavy more than mild."""
    pose = [30.0, 25.0]
    imgs = {}
    for bg in ("uniform", "mild", "heavy"):
        with ModelViewRenderer("objects10", background=bg, encoding="rgb8", cache_dir=cache) as r:
            imgs[bg] = r.render("mug", pose).astype(float)
    border = np.ones((64, 64), bool)
    border[16:48, 16:48] = False  # around the object
    spread = {bg: float(img[border].std(axis=0).mean()) for bg, img in imgs.items()}
    assert spread["uniform"] < spread["mild"] < spread["heavy"], spread
    with ModelViewRenderer("objects10", background="heavy", background_seed=1, encoding="rgb8", cache_dir=cache) as r:
        other = r.render("mug", pose).astype(float)
    assert np.mean(np.abs(other - imgs["heavy"])) > 5  # the layout depends on the background seed


def test_random_object_shift_scales_with_resolution(cache):
    """object_shift_px is given at 256x256: at 64x64 the object moves by at most a quarter of it, per axis."""
    def cup_centre(img):
        ys, xs = np.nonzero(img > 185)  # the white cup on the grey table (the table fills the view at el 30)
        return np.array([xs.mean(), ys.mean()])

    with ModelViewRenderer("cups", cache_dir=cache) as plain:
        ref = cup_centre(plain.render("A1", [90.0, 30.0]))
    with ModelViewRenderer("cups", object_shift_px=16.0, seed=5, cache_dir=cache) as r:
        assert r.max_shift == 4.0
        moves = np.array([cup_centre(r.render("A1", [90.0, 30.0])) - ref for _ in range(12)])
    assert np.all(np.abs(moves) <= 4.0 + 0.75), moves
    assert np.all(moves.std(axis=0) > 0.5), moves
