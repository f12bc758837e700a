"""The reach tool: the reachability map of the view hemisphere (core.reach), the placement search and the
suggested reach block (core.reach_placement), the cache keyed by the configuration's content, the command."""
from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest

from avr_nodes import reach_cli
from avr_nodes.core import reach
from avr_nodes.core.arm_config import arm_config_file, load_arm_config
from avr_nodes.core.reach import IK_FAILS, IN_COLLISION, REACHABLE, ReachMap, ReachSettings
from avr_nodes.core.reach_placement import PlacementSettings, cached_search, suggest_reach

COARSE = ReachSettings(step_deg=45.0, radii=2, restarts=1, max_iterations=100)  # azimuths 0, 45, ...; el 22.5, 67.5


@pytest.fixture(scope="module")
def panda():
    return load_arm_config()


@pytest.fixture(scope="module")
def panda_map(panda):
    kin, contacts = reach.build_arm(panda, COARSE)
    return reach.compute_map(kin, COARSE, contacts)


def _cell(m: ReachMap, az: float, el: float) -> int:
    return int(m.cells[int(np.argmin(np.abs(m.elevation_deg - el))), int(np.argmin(np.abs(m.azimuth_deg - az)))])


def test_the_map_of_the_panda_has_a_fraction_reachable_and_unreachable_views(panda_map):
    m = panda_map
    assert m.status.shape == (2, 8, 2) and m.collision_checked
    assert 0.0 < m.fraction < 1.0
    assert abs(m.share(REACHABLE) + m.share(IK_FAILS) + m.share(IN_COLLISION) - 1.0) < 1e-9
    assert abs(m.weights.sum() - 1.0) < 1e-9
    assert _cell(m, 135.0, 22.5) == REACHABLE  # the arm's own sector, beside the base
    assert _cell(m, 0.0, 22.5) == IK_FAILS  # the far side of the object, seen from the base (at -0.6 m)
    assert m.turntable_sector_deg == (115.0, 155.0)
    assert m.turntable_fraction is not None and m.turntable_fraction >= m.fraction


def test_the_turntable_fraction_counts_the_elevations_at_which_the_sector_is_reachable(panda_map):
    m = dataclasses.replace(panda_map, status=panda_map.status.copy())
    m.status[0, :, :] = IK_FAILS  # the low row: nothing reachable
    assert not m.turntable_rows()[0] and m.turntable_rows()[1]
    assert abs(m.turntable_fraction - m.weights[1].sum()) < 1e-12
    assert dataclasses.replace(m, turntable_sector_deg=None).turntable_fraction is None


def test_a_view_in_collision_is_told_apart_and_named(panda):
    kin, _ = reach.build_arm_ik_only(panda, COARSE)
    everything_collides = reach.compute_map(kin, COARSE, contacts=lambda q: ["panda_link5 - table"])
    assert everything_collides.fraction == 0.0
    assert everything_collides.share(IN_COLLISION) > 0.0
    assert everything_collides.contact_counts()[0][0] == "panda_link5 - table"


def test_the_map_file_round_trips_and_refuses_another_version(panda_map, tmp_path):
    path = panda_map.save(tmp_path / "m.npz")
    back = ReachMap.load(path)
    assert np.array_equal(back.status, panda_map.status) and back.fraction == panda_map.fraction
    assert back.turntable_sector_deg == panda_map.turntable_sector_deg and back.name == panda_map.name
    with np.load(path, allow_pickle=False) as z:
        arrays = dict(z)
    arrays["format_version"] = np.array(reach.REACH_FORMAT_VERSION + 1)
    np.savez(tmp_path / "old.npz", **arrays)
    with pytest.raises(ValueError, match="format"):
        ReachMap.load(tmp_path / "old.npz")


def test_moving_the_object_moves_the_base_the_other_way(panda):
    moved = reach.placed(panda, (0.1, -0.2, 0.0))
    assert moved.base_xyz == pytest.approx((-0.7, 0.2, 0.0))
    assert panda.base_xyz == (-0.6, 0.0, 0.0)  # the original is untouched


# ---------------------------------------------------------------------- cache
def _copy_config(tmp_path: Path) -> Path:
    """The shipped Panda configuration with its URDF copied beside it (IK only: no meshes needed)."""
    urdf = load_arm_config().urdf
    shutil.copy(urdf, tmp_path / "panda.urdf")
    text = arm_config_file("panda_turntable").read_text().replace("pybullet_data://franka_panda/panda.urdf",
                                                                   "panda.urdf")
    path = tmp_path / "arm.yaml"
    path.write_text(text)
    return path


def test_the_cache_is_hit_again_and_missed_after_the_configuration_or_the_urdf_changes(tmp_path):
    path = _copy_config(tmp_path)
    cache = tmp_path / "cache"
    calls = []

    def build(config, settings):
        calls.append(config.source)
        return reach.build_arm_ik_only(config, settings)

    def get():
        return reach.cached_map(load_arm_config(path), COARSE, cache, build, collision=False)

    first, hit = get()
    assert not hit and len(calls) == 1
    again, hit = get()
    assert hit and len(calls) == 1 and np.array_equal(again.status, first.status)
    path.write_text(path.read_text() + "\n# a comment changes nothing the map depends on\n")
    assert get()[1]
    path.write_text(path.read_text().replace("centre_height: 0.05", "centre_height: 0.07"))
    assert not get()[1] and len(calls) == 2
    assert get()[1]
    (tmp_path / "panda.urdf").write_text((tmp_path / "panda.urdf").read_text() + "\n<!-- edited -->\n")
    assert not get()[1] and len(calls) == 3
    other_grid = reach.cached_map(load_arm_config(path), dataclasses.replace(COARSE, radii=3), cache, build,
                                  collision=False)
    assert not other_grid[1]


# ---------------------------------------------------------------------- placement search, reach block
@pytest.mark.slow
@pytest.mark.parametrize("objective", ["fraction", "block"])
def test_the_placement_search_improves_on_a_bad_placement(panda, objective, tmp_path):
    bad = dataclasses.replace(panda, base_xyz=(-0.95, 0.0, 0.0))  # the object nearly out of reach
    search = PlacementSettings(budget=9, objective=objective, directions=4, distances=2, distance_m=(0.3, 0.7),
                               map=ReachSettings(step_deg=45.0, radii=2, restarts=0, max_iterations=100))
    result, hit = cached_search(bad, search, tmp_path, reach.build_arm, collision=True)
    assert not hit and 8 <= len(result.values) <= 9 and result.objective == objective
    assert result.best_value > result.start_value + 0.1
    assert 0.3 - 1e-9 <= float(np.hypot(*result.best_base_xyz[:2])) <= 0.7 + 1e-9
    again, hit = cached_search(bad, search, tmp_path, reach.build_arm, collision=True)
    assert hit and again.best_base_xyz == result.best_base_xyz


def _synthetic(ok: np.ndarray, sector: tuple[float, float] | None = None) -> ReachMap:
    n_el, n_az = ok.shape
    status = np.repeat(np.where(ok, REACHABLE, IK_FAILS)[:, :, None], 3, axis=2).astype(np.int8)
    return ReachMap(azimuth_deg=np.arange(n_az) * 360.0 / n_az, elevation_deg=5.0 + 10.0 * np.arange(n_el),
                    radius=np.array([0.3, 0.4, 0.5]), status=status, contact=np.full(ok.shape, ""), name="toy",
                    base_xyz=(-0.5, 0.0, 0.0), base_yaw_deg=0.0, collision_checked=False, turntable_sector_deg=sector)


def test_the_suggested_reach_block_covers_only_reachable_views():
    ok = np.zeros((9, 36), bool)
    ok[1:7, 9:19] = True  # azimuths 90-180, elevations 15-65
    ok[8, :] = True  # a row alone is no band together with the others
    block = suggest_reach(_synthetic(ok))
    assert block is not None
    assert block.azimuth_deg == ((90.0, 180.0),) and block.elevation_deg == (15.0, 65.0)
    assert block.radius == (0.3, 0.5)
    assert block.home_azimuth_deg in (130.0, 140.0)
    assert block.yaml() == ("reach: {elevation_deg: [15, 65], radius: [0.300, 0.500], azimuth_deg: [[90, 180]], "
                            f"home_azimuth_deg: {block.home_azimuth_deg:g}}}")


def test_a_sector_across_azimuth_zero_wraps_and_a_turntable_needs_no_sectors():
    ok = np.zeros((9, 36), bool)
    ok[2:5, [33, 34, 35, 0, 1, 2, 3]] = True  # 330 ... 30
    block = suggest_reach(_synthetic(ok))
    assert block is not None and block.azimuth_deg == ((330.0, 390.0),) and block.elevation_deg == (25.0, 45.0)
    assert block.home_azimuth_deg == 0.0
    with_turntable = suggest_reach(_synthetic(ok, sector=(340.0, 380.0)))
    assert with_turntable is not None and with_turntable.azimuth_deg == ()
    assert with_turntable.elevation_deg == (25.0, 45.0) and with_turntable.share == pytest.approx(
        np.sin(np.radians(45.0)) - np.sin(np.radians(25.0)))
    assert suggest_reach(_synthetic(np.zeros((9, 36), bool))) is None


# ---------------------------------------------------------------------- the command
def test_the_command_prints_the_figures_and_writes_the_plot(tmp_path, capsys):
    out = tmp_path / "plots" / "panda.png"
    code = reach_cli.main(["--arm-config", "panda_turntable", "--step-deg", "45", "--radii", "2", "--restarts", "1",
                           "--no-search", "--out", str(out), "--cache-dir", str(tmp_path / "cache"), "--no-progress"])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "reachable: " in text and "with the turntable: " in text and "suggested reach block" in text
    assert out.is_file() and out.stat().st_size > 10_000
    assert reach_cli.main(["--arm-config", "panda_turntable", "--step-deg", "45", "--radii", "2", "--restarts", "1",
                           "--no-search", "--out", str(out), "--cache-dir", str(tmp_path / "cache"),
                           "--no-progress"]) == 0
    assert "from the cache: " in capsys.readouterr().out


@pytest.mark.parametrize("args,message", [
    (["--arm-config", "/nonexistent/arm.yaml"], "cannot read the arm configuration /nonexistent/arm.yaml"),
    (["--arm-config", "panda_turntable", "--object-xyz", "0.1", "0", "x"], "--object-xyz takes three numbers"),
    (["--arm-config", "panda_turntable", "--object-xyz", "0.1", "nan", "0"], "--object-xyz must be finite"),
    (["--arm-config", "panda_turntable", "--object-xyz", "0.1", "0"], "--object-xyz: expected 3 arguments"),
    (["--arm-config", "panda_turntable", "--step-deg", "7"], "step_deg must divide 360"),
    ([], "the following arguments are required: --arm-config"),
    (["--arm-config", "panda_turntable", "--out", "/proc/reach/x.png"], "--out /proc/reach cannot be"),
])
def test_command_errors_are_one_line(args, message, capsys):
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(reach_cli.main(args))
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("reach: ") and message in err, err


@pytest.mark.slow
def test_the_command_searches_a_placement_and_prints_the_base_line(tmp_path, capsys):
    out = tmp_path / "panda.png"
    code = reach_cli.main(["--arm-config", "panda_turntable", "--object-xyz", "0.3", "0", "0", "--step-deg", "45",
                           "--radii", "2", "--restarts", "0", "--bearings", "2", "--distances", "1", "--budget", "3",
                           "--search-step-deg", "45", "--out", str(out), "--cache-dir", str(tmp_path), "--no-progress"])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "object at [0.3, 0, 0] m" in text and "base xyz [-0.900, 0.000, 0.000]" in text
    assert "placement search: 3 placements" in text and "maximising the reachable share" in text
    assert "  base: {xyz: [" in text
    assert out.is_file() and out.with_name("panda-best.png").is_file()
