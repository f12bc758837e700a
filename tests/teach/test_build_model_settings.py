"""``build_model --from-bag`` refuses bags recorded with other view or render settings than the scenario's (the
captures' elevation, radius and image size, the bags' metadata), naming both values; its hint to use the model
carries the whole command; its ``--help`` description is a whole sentence.

The bags are written directly (reset, image, camera pose per view: what ``teach`` records), 30-degree grid."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from rclpy.serialization import serialize_message  # noqa: E402

from avr_interfaces import conversions as cv  # noqa: E402
from avr_interfaces import topics  # noqa: E402
from avr_nodes.assembly import object_set_class_names  # noqa: E402
from avr_nodes.bags import BagWriter, TopicSpec  # noqa: E402
from avr_nodes.core.scenario import Scenario  # noqa: E402
from avr_nodes.teach import build_model as bm  # noqa: E402
from avr_nodes.teach.captures import read_all  # noqa: E402

pytestmark = pytest.mark.ros

SETS = ["model_azimuth_step_deg=30", "n_noisy=2", "n_components=4"]


def _write_bag(path: Path, elevation_deg: float, radius: float = 0.40, size: int = 64,
               custom_data: dict[str, str] | None = None) -> Path:
    """One capture per class and 30-degree azimuth at ``elevation_deg`` and ``radius``, random ``size`` images."""
    rng = np.random.default_rng(5)
    specs = [TopicSpec("/" + topics.SIM_RESET.name, "std_msgs/msg/String"),
             TopicSpec("/" + topics.IMAGE.name, "sensor_msgs/msg/Image"),
             TopicSpec("/" + topics.CAMERA_POSE.name, "geometry_msgs/msg/PoseStamped")]
    stamp = 1_000_000_000
    with BagWriter(path, specs, custom_data={"scenario": "cups", "mode": "teach", **(custom_data or {})}) as w:
        for name in object_set_class_names("cups"):
            for az in range(0, 360, 30):
                stamp += 1000
                reset = cv.ResetRequest(name, np.array([float(az)]), header=cv.make_header(stamp))
                w.put(specs[0].name, stamp, serialize_message(reset.to_msg()))
                image = rng.integers(0, 256, (size, size), dtype=np.uint8)
                w.put(specs[1].name, stamp, serialize_message(cv.image_to_msg(image, stamp)))
                pose = cv.viewpoint_to_pose_msg([float(az), elevation_deg], stamp, radius=radius)
                w.put(specs[2].name, stamp, serialize_message(pose))
    return path


def _build(bag: Path, out: Path, capsys: pytest.CaptureFixture[str], *sets: str) -> tuple[int, str, str]:
    args = ["--from-bag", str(bag), "--scenario", "cups", "--out", str(out), "--no-progress",
            "--cache-dir", str(out.parent / "cache")]
    for item in sets:
        args += ["--set", item]
    rc = bm.main(args)
    got = capsys.readouterr()
    return rc, got.out, got.err


def test_a_bag_taught_at_another_elevation_is_refused_naming_both(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    bag = _write_bag(tmp_path / "bag35", 35.0)
    rc, _, err = _build(bag, tmp_path / "model.npz", capsys, *SETS)
    assert rc == 1 and not (tmp_path / "model.npz").exists()
    assert "fixed_elevation_deg: bag 35.0" in err and "scenario 20" in err
    assert len(err.strip().splitlines()) == 1
    # the bag's own elevation builds
    rc, out, err = _build(bag, tmp_path / "model.npz", capsys, *SETS, "fixed_elevation_deg=35")
    assert rc == 0, err
    assert (tmp_path / "model.npz").exists()


def test_the_use_hint_carries_the_whole_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = _write_bag(tmp_path / "bag", 20.0)
    out = tmp_path / "model.npz"
    rc, printed, err = _build(bag, out, capsys, *SETS)
    assert rc == 0, err
    hint = next(line for line in printed.splitlines() if line.startswith("use it: "))
    expected = "experiment --scenario cups " + " ".join(f"--set {s}" for s in SETS) + f" --set model_file={out}"
    assert hint.startswith("use it: " + expected + " ")


def test_radius_image_size_and_metadata_settings_are_compared(tmp_path: Path) -> None:
    scenario = Scenario.load("cups")
    far = read_all([_write_bag(tmp_path / "far", 20.0, radius=0.50)], 2)
    assert any(m.startswith("radius: bag 0.500 m") and "scenario 0.4 m" in m
               for m in bm.view_mismatches(scenario, far))
    small = read_all([_write_bag(tmp_path / "small", 20.0, size=48)], 2)
    assert bm.view_mismatches(scenario, small) == ["image size: bag 48x48, scenario 64x64 (image_width x "
                                                   "image_height)"]
    meta_bag = _write_bag(tmp_path / "meta", 20.0, custom_data={"background": "clutter", "fov_deg": "45.0",
                                                                "radius": "0.4"})
    found = bm.view_mismatches(scenario, read_all([meta_bag], 2), bm.bag_metadata([meta_bag]))
    assert found == ["fov_deg: bag 45.0, scenario 30.0", "background: bag clutter, scenario uniform"]
    same = read_all([_write_bag(tmp_path / "same", 20.0)], 2)
    assert bm.view_mismatches(scenario, same) == []


def test_help_describes_the_command_in_whole_sentences(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        bm.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "the object model of a scenario from recorded views (paper 2.2), with the statistics of a rendered " \
           "model." in text
