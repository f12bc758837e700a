"""A run killed while it saves leaves its temporary ``.tmp.npz`` behind; the next start removes it (issue 32,
item 12), and nothing else.

A process of its own writes the object model (``ObjectModel.save``, ``write_npz``'s default temporary) and the
experience base (``core.experience.atomic_savez``, ``.<name>.<pid>.tmp.npz``) and is SIGKILLed halfway through
each write. The next start (``ObjectModel.load`` of the model, the next ``write_npz`` into the directory,
``core.cache.remove_leftovers`` over the cache) removes such files once they are older than ``LEFTOVER_AGE_S``;
a younger one (a writer still at work), other ``*.tmp.npz`` names, links and directories of the same name stay.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from avr_nodes.core import cache, files
from avr_nodes.core.model import ObjectModel
from avr_nodes.core.model_build import build_model
from avr_nodes.core.types import PoseSpace
from support.synthetic_views import SyntheticRenderer

REPO = Path(__file__).resolve().parents[2]
NAMES = ("cup", "duck")

#: a process that saves with ``np.savez`` / ``np.savez_compressed`` replaced by a write that dies halfway
KILLED_WHILE_SAVING = """
import os, signal, sys
import numpy as np

def dying(file, *args, **kw):
    with open(file, "wb") as f:
        f.write(b"PK\\x03\\x04 half an archive")
        f.flush()
    os.kill(os.getpid(), signal.SIGKILL)

np.savez = np.savez_compressed = dying
from avr_nodes.core.experience import atomic_savez
from avr_nodes.core.model import ObjectModel

which, target = sys.argv[1], sys.argv[2]
if which == "model":
    ObjectModel.load(target).save(target, overwrite=True)
else:
    atomic_savez(target, q=np.zeros(3))
"""


def _killed_while_saving(which: str, target: Path) -> None:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(str(REPO / d) for d in ("avr_nodes", "avr_interfaces")))
    done = subprocess.run([sys.executable, "-c", KILLED_WHILE_SAVING, which, str(target)], env=env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == -signal.SIGKILL, done.stderr


def _age(path: Path, seconds: float) -> None:
    then = time.time() - seconds
    os.utime(path, (then, then), follow_symlinks=False)


def test_temporaries_of_a_run_killed_while_saving_are_removed_at_the_next_start(tmp_path):
    models, experience = tmp_path / "models", tmp_path / "experience"
    models.mkdir()
    experience.mkdir()
    model_path = models / "synthetic.npz"
    build_model(SyntheticRenderer(NAMES), NAMES, PoseSpace(1), np.arange(0.0, 360.0, 60.0), n_components=3, rng=1,
                progress=False).save(model_path)
    good = model_path.read_bytes()
    _killed_while_saving("model", model_path)
    _killed_while_saving("experience", experience / "synthetic.npz")
    (left_model,) = [p for p in models.iterdir() if p.name.endswith(".tmp.npz")]
    (left_base,) = [p for p in experience.iterdir() if p.name.endswith(".tmp.npz")]
    assert left_model.name.startswith("synthetic.npz.") and left_base.name.startswith(".synthetic.npz.")
    assert model_path.read_bytes() == good  # the target was never touched
    # what must stay: a writer at work (young), names that are not write_npz's, a link and a directory of its names
    young = models / "synthetic.npz.abcd1234.tmp.npz"
    young.write_bytes(b"being written")
    foreign = [models / "notes.tmp.npz", models / "synthetic.npz", experience / "keep.npz.ABCDEFGH.tmp.npz",
               experience / ".keep.npz.12a.tmp.npz"]
    for p in foreign[2:] + foreign[:1]:
        p.write_bytes(b"someone else's")
    link = models / "other.npz.zzzzzzzz.tmp.npz"
    link.symlink_to(model_path)
    folder = experience / ".other.npz.42.tmp.npz"
    folder.mkdir()
    for p in (left_model, left_base, *foreign, link, folder):
        _age(p, 2 * files.LEFTOVER_AGE_S)

    ObjectModel.load(model_path)  # the next start loads the model: its directory is cleared of dead writers' files
    assert not left_model.exists() and left_base.exists()
    assert cache.remove_leftovers(tmp_path) == [left_base]  # the whole cache, one level down
    assert young.exists() and link.is_symlink() and folder.is_dir() and all(p.exists() for p in foreign)
    assert model_path.read_bytes() == good


def test_the_next_write_into_a_directory_removes_what_a_killed_writer_left(tmp_path):
    target = tmp_path / "base.npz"
    _killed_while_saving("experience", target)
    (left,) = [p for p in tmp_path.iterdir() if p.name.endswith(".tmp.npz")]
    _age(left, 2 * files.LEFTOVER_AGE_S)
    files.write_npz(tmp_path / "other.npz", {"a": np.zeros(2)})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.npz"]
