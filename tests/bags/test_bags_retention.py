"""Bag retention (docs/bags.md, Retention): the oldest run bags go beyond --keep-bags N / --keep-gb
G, never this run's bag nor anything that is no bag; a refused planner run leaves no bag."""
from __future__ import annotations

from pathlib import Path

import pytest

from avr_nodes.bags.retention import bags_in, prune


def _bag(runs: Path, stamp: str, size: int) -> Path:
    bag = runs / f"20261225T{stamp}_000000Z_cups"
    bag.mkdir(parents=True)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (bag / "part.mcap").write_bytes(b"x" * size)
    return bag


def test_the_oldest_bags_go_beyond_the_count_or_the_size_and_nothing_else(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    bags = [_bag(runs, f"10000{i}", 1000) for i in range(5)]
    (runs / "notes").mkdir()  # no bag: never removed
    (runs / "20261225T000000_000000Z_half").mkdir()  # no metadata.yaml: not a finished bag, kept
    assert bags_in(runs) == bags
    assert prune(runs, keep=3) == bags[:2] and bags_in(runs) == bags[2:]
    assert prune(runs, max_bytes=2500) == bags[2:3]
    assert prune(runs, max_bytes=500, protect=bags[3]) == bags[4:]  # the protected (oldest) one stays
    assert bags_in(runs) == [bags[3]] and (runs / "notes").is_dir()
    assert prune(runs, keep=5, max_bytes=10**6) == []
    with pytest.raises(ValueError, match="keep must be >= 1"):
        prune(runs, keep=0)


@pytest.mark.ros
def test_a_refused_planner_run_writes_no_bag(tmp_path: Path) -> None:
    import subprocess

    from support.ros import installed, offset_domain

    env, exe = installed("avr_nodes", "planner", domain_id=offset_domain(59))
    runs = tmp_path / "runs"
    out = subprocess.run([str(exe), "--runs-dir", str(runs), "--no-plots", "--cache-dir", str(tmp_path / "c"),
                          "--ros-args", "-p", "step_timout:=5.0", "-p", "model_azimuth_step_deg:=30"],
                         env=env, capture_output=True, text=True, timeout=240)
    assert out.returncode == 1 and "step_timout" in out.stderr, out.stderr[-2000:]
    assert bags_in(runs) == [] and "bag:" not in out.stdout
