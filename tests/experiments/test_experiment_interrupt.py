"""An interrupted ``experiment`` (Ctrl-C, SIGTERM) keeps its finished episodes, and ``--resume`` completes it.

The sources are module level (spawned workers import them by name): ``StoppingSource`` raises KeyboardInterrupt
after a number of episodes in this process (``--workers 0``); ``GatedSource`` blocks the episodes of its last class
while ``AVR_TEST_GATE_DIR`` is set, so a subprocess with worker processes can be interrupted by a real signal while
its workers are busy.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_experiment_harness import FakeSource

from avr_nodes import experiments as ex
from avr_nodes.experiments import EpisodeRecord, RunInterrupted, Setting, SourceSpec
from avr_nodes.experiments.provenance import read_episodes, write_episodes
from avr_nodes.experiments.records import without_volatile

REPO = Path(__file__).resolve().parents[2]
GATE_ENV = "AVR_TEST_GATE_DIR"
GATE_LIMIT_S = 120.0  # a blocked episode gives up after this long (a test that never signals must still end)


class StoppingSource(FakeSource):
    """A FakeSource that raises KeyboardInterrupt (as Ctrl-C does) when it starts episode ``stop_after`` + 1 of
    this process, or in ``prepare`` when ``stop_in_prepare``; class-level switches, set by the tests."""

    stop_after: int | None = None
    stop_in_prepare = False
    runs = 0

    def prepare(self, setting: Setting) -> None:
        if StoppingSource.stop_in_prepare:
            raise KeyboardInterrupt
        super().prepare(setting)

    def run(self, setting: Setting, class_index: int, episode: int, seed: np.random.SeedSequence) -> EpisodeRecord:
        if StoppingSource.stop_after is not None and StoppingSource.runs >= StoppingSource.stop_after:
            raise KeyboardInterrupt
        StoppingSource.runs += 1
        return super().run(setting, class_index, episode, seed)


class GatedSource(FakeSource):
    """A FakeSource whose last class's episodes wait (marking ``blocked-*`` in the gate folder) while ``GATE_ENV``
    names a folder: the workers are then busy until the run is stopped."""

    def run(self, setting: Setting, class_index: int, episode: int, seed: np.random.SeedSequence) -> EpisodeRecord:
        gate = os.environ.get(GATE_ENV)
        if gate and class_index == len(self.class_names) - 1:
            (Path(gate) / f"blocked-{os.getpid()}-{setting.name}-{episode}").touch()
            end = time.monotonic() + GATE_LIMIT_S
            while time.monotonic() < end:
                time.sleep(0.05)
        return super().run(setting, class_index, episode, seed)


STOPPING = "test_experiment_interrupt:StoppingSource"
GATED = "test_experiment_interrupt:GatedSource"
ARGS = ["--scenario", "cups", "--seed", "3", "--episodes-per-class", "2", "--policies", "rl,random",
        "--gammas", "0", "--kernel-widths", "5", "--no-progress"]
PLANNED = 2 * 3 * 2  # settings x classes x episodes


@pytest.fixture(autouse=True)
def _reset_stopping_source():
    StoppingSource.stop_after, StoppingSource.stop_in_prepare, StoppingSource.runs = None, False, 0
    yield
    StoppingSource.stop_after, StoppingSource.stop_in_prepare, StoppingSource.runs = None, False, 0


def _lines(out: Path) -> list[dict]:
    """The episode lines of a run folder without their wall time (which a re-run changes)."""
    lines = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()[1:]]
    return [{k: v for k, v in d.items() if k != "seconds"} for d in lines]


def _run_cli(out: Path, source: str, *extra: str) -> int:
    return ex.main([*ARGS, "--out", str(out), "--workers", "0", "--source", source, *extra])


def test_ctrl_c_keeps_the_finished_episodes_and_resume_gives_the_uninterrupted_records(tmp_path, capsys):
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert _run_cli(whole, STOPPING) == 0
    capsys.readouterr()
    StoppingSource.stop_after, StoppingSource.runs = 5, 0
    assert _run_cli(cut, STOPPING, "--no-plots") == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"experiment: interrupted after 5 of {PLANNED} episodes; the finished ones are in {cut}; resume "
                   f"with: experiment {' '.join(ARGS)} --out {cut} --workers 0 --source {STOPPING} --no-plots --resume"]
    head, records = read_episodes(cut / "episodes.jsonl")
    assert head["interrupted"] is True and sum(len(r) for r in records.values()) == 5
    summary = json.loads((cut / "summary.json").read_text())
    assert summary["interrupted"] is True
    assert (summary["episodes_finished"], summary["episodes_planned"]) == (5, PLANNED)
    assert sum(e["episodes"] for e in summary["policies"].values()) == 5
    assert "Interrupted" in (cut / "tables.md").read_text() and "5 of 12" in (cut / "tables.md").read_text()
    assert all(d in _lines(whole) for d in _lines(cut))  # the records of one uninterrupted run

    StoppingSource.stop_after, StoppingSource.runs = None, 0
    assert _run_cli(cut, STOPPING, "--no-plots", "--resume") == 0
    assert StoppingSource.runs == PLANNED - 5  # only the missing episodes ran
    assert _lines(cut) == _lines(whole)
    resumed, one = json.loads((cut / "summary.json").read_text()), json.loads((whole / "summary.json").read_text())
    assert "interrupted" not in resumed
    assert without_volatile(resumed) == without_volatile(one)  # the read-back records are exact
    assert all(e["episodes"] == 6 for e in resumed["policies"].values())


def test_episode_records_read_back_bit_for_bit(tmp_path):
    settings = [Setting("rl", gamma=0.0, kernel_width=5.0), Setting("random")]
    records: dict[str, list[EpisodeRecord]] = {}
    ex.run_experiment(SourceSpec(STOPPING), settings, 2, seed=5, workers=0, progress=False, records_out=records)
    write_episodes(tmp_path / "episodes.jsonl", records, 0.9, {})
    _, back = read_episodes(tmp_path / "episodes.jsonl")
    assert list(back) == list(records)
    for name, recs in records.items():
        for a, b in zip(recs, back[name], strict=True):
            assert np.array_equal(a.probs, b.probs) and np.array_equal(a.pose_error, b.pose_error)


def test_interrupt_twice_then_resume_and_interrupted_summaries_with_plots(tmp_path, capsys):
    out = tmp_path / "run"
    StoppingSource.stop_after = 3
    assert _run_cli(out, STOPPING) == 130
    assert (out / "summary.json").is_file() and list(out.glob("*.png"))  # the partial summary's plots
    StoppingSource.runs = 0  # a resumed run interrupted again keeps both parts; its hint has one --resume
    assert _run_cli(out, STOPPING, "--resume") == 130
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert line.startswith(f"experiment: interrupted after 6 of {PLANNED} episodes") and line.count("--resume") == 1
    StoppingSource.stop_after = None
    assert _run_cli(out, STOPPING, "--resume") == 0
    assert len({(d["setting"], d["class_index"], d["episode"]) for d in _lines(out)}) == len(_lines(out)) == PLANNED


def test_ctrl_c_while_preparing_writes_an_empty_partial_run(tmp_path, capsys):
    StoppingSource.stop_in_prepare = True
    out = tmp_path / "run"
    assert _run_cli(out, STOPPING) == 130
    assert f"interrupted after 0 of {PLANNED} episodes" in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["policies"] == {} and not list(out.glob("*.png"))
    StoppingSource.stop_in_prepare = False
    assert _run_cli(out, STOPPING, "--resume") == 0 and len(_lines(out)) == PLANNED


def test_run_experiment_raises_run_interrupted_with_the_records_by_setting_name():
    StoppingSource.stop_after = 4
    settings = [Setting("rl", gamma=0.0, kernel_width=5.0), Setting("random")]
    records: dict[str, list[EpisodeRecord]] = {}
    with pytest.raises(RunInterrupted) as info:
        ex.run_experiment(SourceSpec(STOPPING), settings, 2, seed=1, workers=0, progress=False, records_out=records)
    exc = info.value
    assert (exc.finished, exc.planned) == (4, PLANNED) and exc.summary is not None
    assert sum(len(v) for v in exc.records.values()) == 4 and records == exc.records
    assert isinstance(exc, KeyboardInterrupt)  # uncaught, it is a Ctrl-C as before


def test_resume_with_other_options_is_refused_naming_the_difference(tmp_path):
    out = tmp_path / "run"
    StoppingSource.stop_after = 2
    assert _run_cli(out, STOPPING) == 130
    StoppingSource.stop_after = None
    cases = [(["--seed", "4"], "seed: stored 3 / now 4"),
             (["--episodes-per-class", "3"], "episodes_per_class: stored 2 / now 3"),
             (["--policies", "rl"], "settings: stored random / now -"),
             (["--set", "n_particles=720"], "overrides")]
    for extra, what in cases:
        with pytest.raises(SystemExit) as info:
            _run_cli(out, STOPPING, *extra, "--resume")
        assert what in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(SystemExit, match="does not exist, there is no run to resume"):
        _run_cli(tmp_path / "empty", STOPPING, "--resume")


def test_missing_model_file_is_one_line_naming_the_file(tmp_path):
    missing = tmp_path / "nope.npz"
    with pytest.raises(SystemExit) as info:
        ex.main(["--scenario", "cups", "--set", f"model_file={missing}", "--episodes-per-class", "1",
                 "--policies", "random", "--workers", "0", "--no-progress", "--no-plots", "--out", str(tmp_path / "o")])
    text = str(info.value)
    assert text.startswith(f"experiment: model file {missing}") and "build_model --from-bag" in text
    assert "\n" not in text


def _subprocess_run(tmp_path: Path, workers: int, sig: signal.Signals, group: bool) -> tuple[Path, int, str]:
    """``experiment`` on the gated source in a subprocess of its own session, stopped by ``sig`` (to the whole
    process group, as a terminal's Ctrl-C, or to the main process only) once its workers are blocked."""
    gate, out = tmp_path / "gate", tmp_path / "run"
    gate.mkdir()
    env = {**os.environ, GATE_ENV: str(gate),
           "PYTHONPATH": os.pathsep.join(str(REPO / p) for p in ("tests/experiments", "tests", "avr_nodes",
                                                                 "avr_interfaces", "sim"))}
    cmd = [sys.executable, "-m", "avr_nodes.experiments", *ARGS, "--out", str(out), "--workers", str(workers),
           "--no-plots", "--source", GATED]
    proc = subprocess.Popen(cmd, env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 90.0
        while len(list(gate.iterdir())) < workers and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        assert len(list(gate.iterdir())) >= workers, "the workers never reached the gated episodes"
        # the episodes before the gate are finished, but their results may still be on their way to the main
        # process (its result thread): give it a moment, else a loaded machine signals a run that has collected
        # none of them yet (seen in a fresh-clone CI run: "interrupted after 0")
        time.sleep(1.0)
        if group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return out, proc.returncode, err


@pytest.mark.parametrize(("workers", "sig", "group"), [(2, signal.SIGINT, True), (1, signal.SIGTERM, False)])
def test_a_real_signal_stops_the_workers_without_tracebacks_and_resume_completes(tmp_path, capsys, workers, sig,
                                                                                  group):
    out, rc, err = _subprocess_run(tmp_path, workers, sig, group)
    assert rc == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("experiment: interrupted after ")
    finished = int(lines[0].split("interrupted after ")[1].split(" ")[0])
    assert 1 <= finished <= 8 and f"of {PLANNED} episodes" in lines[0] and lines[0].endswith("--resume")
    assert len(_lines(out)) == finished  # the gated (last) class never finished
    assert all(d["class_index"] < 2 for d in _lines(out))
    whole = tmp_path / "whole"
    assert _run_cli(whole, GATED) == 0  # no gate in this process: nothing blocks
    assert _run_cli(out, GATED, "--no-plots", "--resume") == 0
    assert _lines(out) == _lines(whole)
