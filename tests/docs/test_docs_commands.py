"""Every fenced command and snippet of README.md and docs/*.md runs as written, in a small size.

``doc_blocks.BLOCKS`` lists each block with how it runs (or why CI does not run it); the first tests
keep that list in step with the pages, the others run each block on this checkout: shell commands
through ``bash`` in a shell that has not sourced the workspace (a new user's), Python snippets with
the workspace sourced (what the pages ask), usage lines through ``--help``, YAML examples parsed.
All runs share one model cache, so the small model is built once.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
import doc_blocks as docs  # noqa: E402

from ros2_run import workspace_env  # noqa: E402
from support.ros import TEST_DOMAIN_ID  # noqa: E402

BY_KEY = {b.key: b for b in docs.all_blocks()}
RUN_KINDS = (docs.Shell, docs.Python, docs.Synopsis, docs.Yaml)
RUNNABLE = [k for k, e in docs.BLOCKS.items() if isinstance(e, RUN_KINDS)]


def test_every_block_of_the_docs_has_an_entry_and_every_entry_a_block() -> None:
    missing = [f"{b.page}:{b.line} (key {b.key!r}, first line {b.text.splitlines()[0][:60]!r})"
               for b in BY_KEY.values() if b.key not in docs.BLOCKS]
    stale = sorted(set(docs.BLOCKS) - set(BY_KEY))
    assert not missing, ("fenced blocks without an entry in tests/docs/doc_blocks.py (new or edited: say how "
                         f"each runs, or why CI does not run it): {missing}")
    assert not stale, f"entries of tests/docs/doc_blocks.py whose block is gone or was edited: {stale}"


def test_every_entry_runs_the_documented_commands_or_names_its_reason() -> None:
    for key, entry in docs.BLOCKS.items():
        if isinstance(entry, docs.NotInCI):
            assert len(entry.reason) > 20, f"{key}: say why CI does not run it"
        elif isinstance(entry, docs.Shell):
            commands = BY_KEY[key].commands() if key in BY_KEY else []
            assert len(entry.runs) == len(commands), f"{key}: {len(commands)} commands, {len(entry.runs)} runs"
            for run in entry.runs:
                assert run.startswith(("{cmd}", "# not run: ")), f"{key}: {run!r} does not run the command"


def test_the_runner_expands_the_short_forms() -> None:
    assert docs.expand("experiment --scenario cups") == f"{docs.RUN} avr_nodes experiment --scenario cups"
    assert docs.expand("ros2 run avr_nodes reach --help") == f"{docs.RUN} avr_nodes reach --help"
    assert docs.expand("ros2_run.py avr_sim simulator") == f"{docs.RUN} avr_sim simulator"
    assert docs.expand("make demo") == "make demo"
    block = docs.Block("x.md", 1, "", "a \\\n   b  # note\n\n# only a comment\nc")
    assert block.commands() == ["a b", "c"]


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    tmp = tmp_path_factory.mktemp("docs")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    env.update(AVR_CACHE_DIR=str(tmp / "cache"), ROS_DOMAIN_ID=str(TEST_DOMAIN_ID), MPLBACKEND="Agg",
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return {"tmp": tmp, "env": env, "done": {}}


def _fill(text: str, work: dict[str, object], extra: dict[str, str] | None = None) -> str:
    values = {"tmp": str(work["tmp"]), "small_set": docs.SMALL_SET, "small_p": docs.SMALL_P, **(extra or {})}
    return re.sub(r"\{(\w+)\}", lambda m: values.get(m.group(1), m.group(0)), text)


def _run(args: list[str] | str, env: dict[str, str], timeout: float, shell: bool = False) -> str:
    done = subprocess.run(["bash", "-c", args] if shell else args, cwd=docs.REPO, env=env, capture_output=True,
                          text=True, timeout=timeout, stdin=subprocess.DEVNULL)
    out = done.stdout + done.stderr
    assert done.returncode == 0, f"exit {done.returncode}: {args}\n{out[-3000:]}"
    return out


def _shell(key: str, work: dict[str, object]) -> list[str]:
    entry, block = docs.BLOCKS[key], BY_KEY[key]
    assert isinstance(entry, docs.Shell)
    outputs = []
    for command, run in zip(block.commands(), entry.runs):
        if run.startswith("# not run: "):
            continue
        cmd = command
        for old, new in entry.subs:
            cmd = cmd.replace(old, new)
        line = _fill(run, work, {"cmd": _fill(docs.expand(cmd), work, {"bag": str(_bag(work))}
                                              if "{bag}" in cmd else None)})
        outputs.append(_run(line, work["env"], entry.timeout, shell=True))  # type: ignore[arg-type]
    for text in entry.expect:  # in the output of one of its commands
        assert any(text in out for out in outputs), f"{key}: no {text!r} in its output:\n{outputs[-1][-2000:]}"
    return outputs


def _bag(work: dict[str, object]) -> Path:
    """The bag of README's `make demo` (run first if it has not run)."""
    done = work["done"]
    assert isinstance(done, dict)
    if "README.md#0fb31df5d4" not in done:
        done["README.md#0fb31df5d4"] = _shell("README.md#0fb31df5d4", work)
    bags = sorted(p.parent for p in (Path(str(work["tmp"])) / "runs").rglob("metadata.yaml"))
    assert bags, "make demo wrote no bag"
    return bags[-1]


@pytest.mark.parametrize("key", RUNNABLE)
def test_the_documented_block_runs(key: str, work: dict[str, object]) -> None:
    entry, block = docs.BLOCKS[key], BY_KEY[key]
    env = work["env"]
    assert isinstance(env, dict)
    if isinstance(entry, docs.Shell):
        done = work["done"]
        assert isinstance(done, dict)
        if key not in done:
            done[key] = _shell(key, work)
    elif isinstance(entry, docs.Python):
        code = block.text
        for old, new in entry.subs:
            assert old in code, f"{key}: {old!r} is not in the snippet any more"
            code = code.replace(old, new)
        script = Path(str(work["tmp"])) / f"snippet_{key.split('#')[1]}.py"
        script.write_text(_fill(entry.prelude, work) + code + "\n" + _fill(entry.check, work))
        out = _run([str(docs.REPO / ".venv" / "bin" / "python"), str(script)], workspace_env(base=env), 120)
        for text in entry.expect:
            assert text in out, f"{key}: no {text!r} in its output:\n{out[-2000:]}"
    elif isinstance(entry, docs.Synopsis):
        out = _run(f"{docs.expand(entry.command)} --help", env, 60, shell=True)
        options = set(re.findall(r"(--[a-z][a-z-]*)", block.text))
        absent = sorted(o for o in options if o not in out)
        assert not absent, f"{key}: {entry.command} --help does not know {absent}"
    elif isinstance(entry, docs.Yaml):
        data = yaml.safe_load(block.text)
        assert isinstance(data, dict) and set(entry.top) <= set(data), f"{key}: top-level keys {list(data)}"
