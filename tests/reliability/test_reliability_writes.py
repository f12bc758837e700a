"""Writes checked before the work starts (issue 20, case 6): ``--out`` / ``--runs-dir`` under a file, read-only or
full fail at start-up naming the path (not after episode 1); ``core.files`` names the problem and what to do."""
from __future__ import annotations

import errno
import shutil
from collections import namedtuple

import pytest

from avr_nodes.core import files
from avr_nodes.core.files import FileWriteError, check_writable_dir


def test_check_writable_dir_creates_a_writable_place(tmp_path):
    out = check_writable_dir(tmp_path / "a" / "b", "--out")
    assert out.is_dir() and list(out.iterdir()) == []


@pytest.mark.parametrize("sub", ["", "below"])
def test_a_place_under_a_file_is_named(tmp_path, sub):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    place = blocker / sub if sub else blocker
    with pytest.raises(FileWriteError, match=f"--runs-dir {place}.*is a file, not a directory"):
        check_writable_dir(place, "--runs-dir")


def test_a_full_place_is_named(tmp_path, monkeypatch):
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**9, 10**9 - 4096, 4096))
    with pytest.raises(FileWriteError, match=r"--out .* has only 4 KiB free.*free some space") as err:
        check_writable_dir(tmp_path / "o", "--out")
    assert err.value.errno == errno.ENOSPC


def test_a_read_only_place_is_named(tmp_path, monkeypatch):
    def refuse(*a, **k):
        raise OSError(errno.EROFS, "Read-only file system")
    monkeypatch.setattr(files.tempfile, "mkstemp", refuse)
    with pytest.raises(FileWriteError, match="--out .* cannot be written \\(Read-only file system\\): it is not writable"):
        check_writable_dir(tmp_path / "o", "--out")


def test_the_experiment_command_refuses_an_out_under_a_file_at_start(tmp_path, monkeypatch):
    from avr_nodes.experiments import cli, parallel

    monkeypatch.setattr(cli, "run_experiment", lambda *a, **k: pytest.fail("ran episodes before checking --out"))
    monkeypatch.setattr(parallel, "run_experiment", cli.run_experiment)
    (tmp_path / "file").write_text("x")
    with pytest.raises(SystemExit, match="experiment: --out .*file/out cannot be created: .* is a file"):
        cli.main(["--scenario", "cups", "--out", str(tmp_path / "file" / "out"), "--no-progress"])


@pytest.mark.parametrize("option", ["--out", "--runs-dir"])
def test_the_planner_refuses_an_unwritable_place_before_loading_anything(tmp_path, monkeypatch, capsys, option):
    from avr_nodes.nodes import components
    from avr_nodes.nodes.planner import cli

    monkeypatch.setattr(components, "load", lambda *a, **k: pytest.fail("loaded the scenario before checking"))
    (tmp_path / "file").write_text("x")
    other = "--runs-dir" if option == "--out" else "--out"
    code = cli.main(["--scenario", "cups", option, str(tmp_path / "file" / "x"), other, str(tmp_path / "ok")])
    assert code == 2
    err = capsys.readouterr().err
    assert f"planner: {option} {tmp_path / 'file' / 'x'} cannot be created" in err


def test_write_npz_with_a_named_temporary_file_leaves_nothing_on_a_full_disk(tmp_path, monkeypatch):
    """The form the experience base's writer can use (its own temporary name, compressed)."""
    import numpy as np

    def full(path, **arrays):
        with open(path, "wb") as fh:
            fh.write(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    target = tmp_path / "exp.npz"
    files.write_npz(target, {"q": np.arange(3.0)}, what="experience base", compressed=True,
                    tmp_name=lambda p: p.with_name(f".{p.name}.1.tmp.npz"))
    before = target.read_bytes()
    monkeypatch.setattr(np, "savez_compressed", full)
    with pytest.raises(FileWriteError, match=f"cannot write the experience base {target} .*disk is full"):
        files.write_npz(target, {"q": np.zeros(3)}, what="experience base", compressed=True,
                        tmp_name=lambda p: p.with_name(f".{p.name}.1.tmp.npz"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exp.npz"] and target.read_bytes() == before


def test_a_full_cache_is_named_before_the_model_is_built_or_the_base_trained(tmp_path, monkeypatch):
    from avr_nodes import assembly
    from avr_nodes.core import model_build, training
    from avr_nodes.core.scenario import Scenario

    pipe = assembly.Pipeline(Scenario.load("cups"), cache_dir=tmp_path / "cache", progress=False)

    def never(*args, **kwargs):
        raise AssertionError("the work started although its output cannot be written")

    usage = namedtuple("usage", "total used free")
    real = shutil.disk_usage
    monkeypatch.setattr(shutil, "disk_usage",
                        lambda p: usage(10**9, 10**9 - 4096, 4096) if "cache" in str(p) else real(p))
    monkeypatch.setattr(model_build, "build_model", never)
    monkeypatch.setattr(training, "train_experience", never)
    try:
        with pytest.raises(FileWriteError, match="the model cache .* has only 4 KiB free"):
            pipe.model()
        monkeypatch.setattr(pipe, "experience_config", lambda: {})
        monkeypatch.setattr(pipe, "experience_path", lambda: tmp_path / "cache" / "experience" / "base.npz")
        with pytest.raises(FileWriteError, match="the experience cache .* has only 4 KiB free"):
            pipe.experience()
    finally:
        pipe.close()
