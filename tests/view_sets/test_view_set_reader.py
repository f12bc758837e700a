"""core.view_sets.reader: the COIL layout and the manifests, the model's image rule, one-line errors naming the
file and the fix."""
from __future__ import annotations

import numpy as np
import pytest
import yaml
from PIL import Image
from view_set_support import drawn_view, write_coil_folder

from avr_nodes.core.view_sets import ImageRule, ViewSetError, read_view_set

RULE = ImageRule(16, 16, 30.0)


def _one_line(exc: pytest.ExceptionInfo[ViewSetError]) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


def test_coil_folder_gives_classes_poses_and_model_sized_grey_images(tmp_path):
    folder = write_coil_folder(tmp_path / "coil", n_classes=3, step=30.0, size=24)
    (folder / "notes.txt").write_text("ignored")
    vs = read_view_set(folder, RULE)
    assert vs.layout == "coil"
    assert vs.class_names == ("obj1", "obj2", "obj3")
    assert vs.images.shape == (36, 16, 16) and vs.images.dtype == np.uint8
    assert sorted(vs.poses[vs.of_class(1), 0].tolist()) == list(np.arange(0.0, 360.0, 30.0))
    # obj10 sorts after obj2 (by object number), and a second read of the same files gives the same digest
    Image.fromarray(drawn_view(0, 0.0)).save(folder / "obj10__0.png")
    Image.fromarray(drawn_view(0, 30.0)).save(folder / "obj10__30.png")
    again = read_view_set(folder, RULE)
    assert again.class_names == ("obj1", "obj2", "obj3", "obj10")
    assert read_view_set(folder, RULE).digest == again.digest != vs.digest


def test_colour_and_other_sizes_become_the_scenarios_grey_input(tmp_path):
    folder = tmp_path / "colour"
    folder.mkdir()
    for az in (0, 90):
        wide = np.zeros((20, 40, 3), dtype=np.uint8)
        wide[:, 10:30] = drawn_view(0, az, size=20, colour=True)  # the centred square of a wide photograph
        Image.fromarray(wide).save(folder / f"obj1__{az}.png")
    vs = read_view_set(folder, ImageRule(20, 20, 30.0))
    expected = np.asarray(Image.fromarray(drawn_view(0, 0, size=20, colour=True)).convert("L"), dtype=np.int16)
    assert vs.images.shape == (2, 20, 20)
    assert np.abs(vs.images[0].astype(np.int16) - expected).max() <= 1  # the centre crop, luminance weights


def test_csv_manifest_with_elevations_and_intrinsics(tmp_path):
    for i, az in enumerate((0, 120, 240)):
        Image.fromarray(drawn_view(0, az, size=32)).save(tmp_path / f"a{i}.png")
        Image.fromarray(drawn_view(1, az, size=32)).save(tmp_path / f"b{i}.png")
    rows = ["file,class,azimuth,elevation,fx,fy,cx,cy"]
    rows += [f"a{i}.png,mug,{az},30,20,20,15.5,15.5" for i, az in enumerate((0, 120, 240))]
    rows += [f"b{i}.png,can,{az},40,,,," for i, az in enumerate((0, 120, 240))]
    (tmp_path / "views.csv").write_text("\n".join(rows) + "\n")
    vs = read_view_set(tmp_path / "views.csv", ImageRule(16, 16, 30.0, dims=2))
    assert vs.layout == "manifest" and vs.class_names == ("mug", "can")
    assert vs.poses.tolist()[:2] == [[0.0, 30.0], [120.0, 30.0]]
    assert vs.images.shape == (6, 16, 16)
    # the intrinsics crop a window of tan(15 deg) * 20 px half-size around the centre; without, the whole image
    crop = np.asarray(Image.fromarray(drawn_view(0, 0, size=32)).crop((10, 10, 21, 21)).resize((16, 16)))
    assert np.abs(vs.images[0].astype(int) - crop.astype(int)).mean() < 40
    whole = np.asarray(Image.fromarray(drawn_view(1, 0, size=32)).resize((16, 16), Image.BOX))
    assert np.abs(vs.images[3].astype(int) - whole.astype(int)).mean() < 10


def test_yaml_manifest_in_a_folder_with_default_intrinsics(tmp_path):
    for az in (0, 180):
        Image.fromarray(drawn_view(2, az, size=32)).save(tmp_path / f"v{az}.png")
    (tmp_path / "manifest.yaml").write_text(yaml.safe_dump({
        "intrinsics": {"fx": 30, "fy": 30, "cx": 15.5, "cy": 15.5},
        "views": [{"file": f"v{az}.png", "class": "box", "azimuth": az} for az in (0, 180)]}))
    vs = read_view_set(tmp_path, RULE)
    assert vs.layout == "manifest" and vs.class_names == ("box",) and vs.poses[:, 0].tolist() == [0.0, 180.0]


def test_missing_path_and_empty_folder_name_the_layouts(tmp_path):
    with pytest.raises(ViewSetError) as exc:
        read_view_set(tmp_path / "nowhere", RULE)
    assert "nowhere does not exist" in _one_line(exc) and "obj<N>__<angle>.png" in str(exc.value)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ViewSetError) as exc:
        read_view_set(tmp_path / "empty", RULE)
    assert "holds no obj<N>__<angle>.png image" in _one_line(exc) and "manifest" in str(exc.value)


def test_missing_image_of_a_manifest_names_the_line_and_the_fix(tmp_path):
    Image.fromarray(drawn_view(0, 0)).save(tmp_path / "a.png")
    (tmp_path / "m.csv").write_text("file,class,azimuth\na.png,x,0\ngone.png,x,90\n")
    with pytest.raises(ViewSetError) as exc:
        read_view_set(tmp_path / "m.csv", RULE)
    text = _one_line(exc)
    assert "line 3" in text and "gone.png does not exist" in text and "fix the path" in text


def test_a_manifest_without_a_column_says_which(tmp_path):
    (tmp_path / "m.csv").write_text("file,class\na.png,x\n")
    with pytest.raises(ViewSetError) as exc:
        read_view_set(tmp_path / "m.csv", RULE)
    assert "no column 'azimuth'" in _one_line(exc)


def test_unreadable_image_is_named(tmp_path):
    folder = write_coil_folder(tmp_path / "c", n_classes=1, step=90.0)
    (folder / "obj1__45.png").write_bytes(b"not a png at all")
    with pytest.raises(ViewSetError) as exc:
        read_view_set(folder, RULE)
    text = _one_line(exc)
    assert "obj1__45.png cannot be read" in text and "replace it" in text


@pytest.mark.parametrize("row, words", [
    ("a.png,x,400", "azimuth 400 lies outside the pose space [0, 360)"),
    ("a.png,x,-5", "azimuth -5 lies outside"),
    ("a.png,x,north", "azimuth 'north' is not a number"),
    ("a.png,x,10,60", "elevation 60 lies outside the 1-D pose space"),
])
def test_pose_outside_the_space_names_the_line(tmp_path, row, words):
    Image.fromarray(drawn_view(0, 0)).save(tmp_path / "a.png")
    (tmp_path / "m.csv").write_text(f"file,class,azimuth,elevation\n{row}\n")
    with pytest.raises(ViewSetError) as exc:
        read_view_set(tmp_path / "m.csv", RULE)
    assert words in _one_line(exc) and "line 2" in str(exc.value)


def test_2d_needs_elevations_in_the_band_and_refuses_the_coil_layout(tmp_path):
    rule = ImageRule(16, 16, 30.0, dims=2, elevation_range=(10.0, 80.0))
    Image.fromarray(drawn_view(0, 0)).save(tmp_path / "a.png")
    (tmp_path / "m.csv").write_text("file,class,azimuth,elevation\na.png,x,0,85\n")
    with pytest.raises(ViewSetError) as exc:
        read_view_set(tmp_path / "m.csv", rule)
    assert "elevation 85 lies outside the scenario's band [10, 80]" in _one_line(exc)
    (tmp_path / "m.csv").write_text("file,class,azimuth\na.png,x,0\n")
    with pytest.raises(ViewSetError) as exc:
        read_view_set(tmp_path / "m.csv", rule)
    assert "no elevation, but the scenario has dims 2" in _one_line(exc)
    folder = write_coil_folder(tmp_path / "c", n_classes=1, step=90.0)
    with pytest.raises(ViewSetError) as exc:
        read_view_set(folder, rule)
    assert "COIL layout (azimuth only) but the scenario has dims 2" in _one_line(exc)


def test_duplicate_poses_name_both_files(tmp_path):
    Image.fromarray(drawn_view(0, 0)).save(tmp_path / "a.png")
    Image.fromarray(drawn_view(0, 5)).save(tmp_path / "b.png")
    (tmp_path / "m.csv").write_text("file,class,azimuth\na.png,x,10\nb.png,x,10.0\na.png,y,10\nb.png,y,20\n")
    with pytest.raises(ViewSetError) as exc:
        read_view_set(tmp_path / "m.csv", RULE)
    text = _one_line(exc)
    assert "class x has two views at the same pose 10" in text and "a.png" in text and "b.png" in text
    assert "remove one" in text


def test_a_class_with_too_few_views(tmp_path):
    folder = write_coil_folder(tmp_path / "c", n_classes=2, step=90.0)
    for az in (90, 180, 270):
        (folder / f"obj2__{az}.png").unlink()
    with pytest.raises(ViewSetError) as exc:
        read_view_set(folder, RULE)
    assert "class obj2 has 1 view(s)" in _one_line(exc) and "at least 2" in str(exc.value)


def test_intrinsics_that_see_less_than_the_model_are_refused(tmp_path):
    Image.fromarray(drawn_view(0, 0, size=32)).save(tmp_path / "a.png")
    (tmp_path / "m.csv").write_text("file,class,azimuth,fx,fy,cx,cy\na.png,x,0,200,200,15.5,15.5\n"
                                    "a.png,x,90,200,200,15.5,15.5\n")
    with pytest.raises(ViewSetError) as exc:
        read_view_set(tmp_path / "m.csv", RULE)
    assert "a.png" in _one_line(exc) and "sees less than the model's field of view" in str(exc.value)
    (tmp_path / "m.csv").write_text("file,class,azimuth,fx,fy\na.png,x,0,20,20\n")
    with pytest.raises(ViewSetError) as exc:
        read_view_set(tmp_path / "m.csv", RULE)
    assert "intrinsics fx, fy without cx, cy" in _one_line(exc)


def test_16_bit_grey_is_scaled_to_8_bit(tmp_path):
    folder = tmp_path / "deep"
    folder.mkdir()
    for az in (0, 180):
        Image.fromarray(drawn_view(0, az, size=16).astype(np.uint16) * 257).save(folder / f"obj1__{az}.png")
    vs = read_view_set(folder, RULE)
    assert np.array_equal(vs.images[0], drawn_view(0, 0, size=16))


def test_the_model_images_intrinsics_follow_a_point_through_the_crop_and_resize(tmp_path):
    """A bright dot seen by a camera of given intrinsics lands, in the model-sized image, where the intrinsics of
    ViewSet.intrinsics project its ray; a view without intrinsics has none (NaN: the scenario's fov is assumed)."""
    fx, fy, cx, cy = 50.0, 56.0, 30.5, 33.5
    image = np.zeros((64, 64), dtype=np.uint8)
    image[40:42, 22:24] = 255  # a 2x2 dot centred on pixel (22.5, 40.5)
    Image.fromarray(image).save(tmp_path / "dot.png")
    Image.fromarray(image).save(tmp_path / "dot2.png")
    (tmp_path / "m.csv").write_text(f"file,class,azimuth,fx,fy,cx,cy\ndot.png,x,0,{fx},{fy},{cx},{cy}\n"
                                    "dot2.png,x,90,,,,\n")
    vs = read_view_set(tmp_path / "m.csv", RULE)
    k = vs.intrinsics[0]
    ray = ((22.5 - cx) / fx, (40.5 - cy) / fy)
    expected = (k[2] + k[0] * ray[0], k[3] + k[1] * ray[1])
    weights = vs.images[0].astype(np.float64)
    ys, xs = np.mgrid[0:16, 0:16]
    centroid = ((weights * xs).sum() / weights.sum(), (weights * ys).sum() / weights.sum())
    assert centroid == pytest.approx(expected, abs=0.05)
    assert k[0] != pytest.approx(8.0 / np.tan(np.radians(15.0)), abs=0.05)  # not the scenario's: whole-pixel crop
    assert np.isnan(vs.intrinsics[1]).all()
