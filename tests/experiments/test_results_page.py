"""docs/results/RESULTS.md's generated tables (tools/results_page.py, issue 27 item 7): the page
agrees with the stored runs, and the check fails when a table, a summary or a record is changed."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("results_page", ROOT / "tools" / "results_page.py")
assert _spec is not None and _spec.loader is not None
results_page = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(results_page)

PAGE = "# page\n\ntext kept\n\n" + "".join(
    f"<!-- generated: {n} -->\nstale\n<!-- end -->\n\n" for n in results_page.BLOCKS
)


def test_the_results_page_agrees_with_the_stored_runs():
    """Fails when RESULTS.md's generated tables are not what the stored runs give: rebuild them with
    `python tools/results_page.py` (and never edit them by hand)."""
    page = results_page.PAGE.read_text(encoding="utf-8")
    assert {m.group("name") for m in results_page.BLOCK.finditer(page)} == set(results_page.BLOCKS)
    _, changed = results_page.build(page, results_page.find_runs())
    assert changed == [], (
        f"RESULTS.md blocks {changed} differ from the stored runs: python tools/results_page.py"
    )


@pytest.fixture()
def results(tmp_path: Path) -> Path:
    """A results folder with one run that keeps its records (views_sectors/cups_360) and one that
    does not."""
    out = tmp_path / "results"
    shutil.copytree(results_page.RESULTS / "views_sectors" / "cups_360", out / "with_records")
    (out / "summary_only").mkdir()
    shutil.copy(
        results_page.RESULTS / "views_sectors" / "cups_360" / "summary.json", out / "summary_only"
    )
    (out / "RESULTS.md").write_text(PAGE, encoding="utf-8")
    return out


def _main(results: Path, *extra: str) -> int:
    return results_page.main(
        ["--page", str(results / "RESULTS.md"), "--results", str(results), *extra]
    )


def test_the_page_is_built_from_the_records_and_the_check_fails_when_they_disagree(
    results: Path, capsys
):
    assert _main(results, "--check") == 1  # the stale blocks
    assert _main(results) == 0 and _main(results, "--check") == 0
    text = (results / "RESULTS.md").read_text()
    assert text.startswith("# page\n\ntext kept\n") and "stale" not in text
    assert "| `summary_only/` | cups | 1 |" in text and results_page.NOT_REGENERABLE in text
    assert (
        "| `with_records/` | rl(gamma=0,D=3) | 400 | 47.5 [42.7, 52.4] | 96.2 [93.9, 97.7] |"
        in text
    )
    assert "| info_gain | 400 |" in text and "**rl worse: info_gain better**" in text
    # a hand edit of a generated table is found
    (results / "RESULTS.md").write_text(text.replace("96.2 [93.9, 97.7]", "97.0 [93.9, 97.7]"))
    assert _main(results, "--check") == 1
    assert "block(s) rates, status differ from the stored runs" in capsys.readouterr().err  # both show it
    # a record that no longer gives its summary's numbers is refused (exit 2, naming the run)
    lines = (results / "with_records" / "episodes.jsonl").read_text().splitlines()
    first = json.loads(lines[1])
    first["probs"] = [list(reversed(p)) for p in first["probs"]]
    (results / "with_records" / "episodes.jsonl").write_text(
        "\n".join([lines[0], json.dumps(first), *lines[2:]])
    )
    assert _main(results, "--check") == 2
    assert "with_records: the summary's" in capsys.readouterr().err


def test_an_unknown_block_is_refused(results: Path):
    (results / "RESULTS.md").write_text("<!-- generated: tabel -->\n<!-- end -->\n")
    with pytest.raises(ValueError, match="generated block 'tabel' is none of runs, rates"):
        results_page.build((results / "RESULTS.md").read_text(), results_page.find_runs(results))


def test_the_status_block_tells_shipped_defaults_from_other_settings(results: Path):
    """A run of older settings (the stored cups_360: D in nats, t_max returns) is listed under "other
    settings" with the keys that differ from today's cups.yaml; the same records stated as a held-out
    run of today's file are listed as the shipped defaults, with the departures they make."""
    runs = results_page.find_runs(results)
    rows = results_page.block_status(runs)
    table1 = next(r for r in rows if r.startswith("| Table 1"))
    cells = table1.split(" | ")
    assert cells[2] == "not run yet" and "`with_records/`" in cells[3]
    assert "train_returns=t_max" in cells[3] and "ekl_distance_scale=1.0" in cells[3]
    assert "1 older run folder(s) without records" in cells[3]
    summary_path = results / "with_records" / "summary.json"
    summary = json.loads(summary_path.read_text())
    summary["config"]["parameters"] = {
        **results_page.Scenario.load("cups").to_params(), "seed": summary["seed"]}
    summary["config"]["overrides"] = {}
    summary["seed_role"] = "held-out"
    summary_path.write_text(json.dumps(summary))
    table1 = next(r for r in results_page.block_status(results_page.find_runs(results))
                  if r.startswith("| Table 1"))
    cells = table1.split(" | ")
    assert cells[2].startswith("`with_records/` (held-out seed 1, 100 per class, 1 base): 96.2 [93.9, 97.7] %")
    assert "random 75.0 [70.5, 79.0]" in cells[2] and cells[3] == "1 older run folder(s) without records (`runs` above)"
    # like for like? names the shipped scenario's departures and the short run
    assert "D in tenths of a nat" in cells[4] and "100 episodes per class, not 250" in cells[4]
