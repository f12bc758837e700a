"""tools/bench.py, the benchmark runner, on small stand-in scripts: figures collected, every failure named.

The real scripts' quick run is CI's smoke (``make bench-quick`` in .ci/run, after the suite); here only their
contract is checked (a ``run`` taking ``quick``, a ``--quick`` option), statically, without running them.
"""
from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import bench as runner

REPO = Path(__file__).resolve().parents[2]


def _script(folder: Path, name: str, body: str) -> Path:
    path = folder / f"{name}.py"
    path.write_text(textwrap.dedent(body), encoding="utf-8")
    return path


def _bench(folder: Path, *args: str, timeout: float = 120.0) -> tuple[subprocess.CompletedProcess[str], dict]:
    out = folder / "out.json"
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "bench.py"), "--bench-dir", str(folder), "--out",
                           str(out), *args], capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)
    return proc, json.loads(out.read_text(encoding="utf-8")) if out.exists() else {}


GOOD = """
    FIGURES = ("good_ms", "good_quick")

    def run(quick: bool = False) -> dict[str, float]:
        return {"good_ms": 1.5, "good_quick": float(quick)}
"""


def test_figures_of_every_script_land_in_one_file_with_the_mode_and_the_wall_times(tmp_path):
    _script(tmp_path, "bench_good", GOOD)
    _script(tmp_path, "bench_other", "def run(quick=False):\n    return {'other_count': 3}\n")
    proc, fig = _bench(tmp_path, "--quick")
    assert proc.returncode == 0, proc.stderr
    assert fig["good_ms"] == 1.5 and fig["good_quick"] == 1.0 and fig["other_count"] == 3.0
    assert fig["mode"] == "quick" and fig["cpu_count"] >= 1
    assert set(k for k in fig if k.startswith("wall_s_")) == {"wall_s_bench_good", "wall_s_bench_other"}
    assert "good_ms" in proc.stdout and "other_count" in proc.stdout  # printed, not only written


def test_the_full_mode_calls_run_without_quick(tmp_path):
    _script(tmp_path, "bench_good", GOOD)
    proc, fig = _bench(tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert fig["good_quick"] == 0.0 and fig["mode"] == "full"


def test_a_raising_script_fails_the_run_naming_itself_and_its_error_line_and_the_others_still_run(tmp_path):
    _script(tmp_path, "bench_good", GOOD)
    _script(tmp_path, "bench_broken", """
        def run(quick=False):
            raise ValueError("features: 160 values of shape (2, 8, 10), the model has 10 per view")
    """)
    proc, fig = _bench(tmp_path, "--quick")
    assert proc.returncode == 1
    assert ("bench: bench_broken.py failed: ValueError: features: 160 values of shape (2, 8, 10), the model has 10 "
            "per view") in proc.stderr
    assert "1 of 2 scripts failed: bench_broken.py" in proc.stderr
    assert fig["good_ms"] == 1.5  # the good script's figures are kept


#: scripts that break the runner's contract, and the error line each must be named with
BROKEN = (
    ("def run():\n    return {'x': 1.0}\n", "run() takes no 'quick' argument: define run(quick: bool = False)"),
    ("def run(env, steps, quick=False):\n    return {}\n", "run() requires env, steps"),
    ("X = 1\n", "no run() function: define run(quick: bool = False)"),
    ("def run(quick=False):\n    return {}\n", "run() returned no figures"),
    ("def run(quick=False):\n    return (1, 2, 0.5)\n", "run() returned tuple, not a dict of named figures"),
    ("def run(quick=False):\n    return {'x': 'fast'}\n", "figure 'x' = 'fast': figures are named numbers"),
    ("def run(quick=False):\n    return {'mode': 1.0}\n", "figure 'mode': the name is the runner's own"),
    ("FIGURES = ('a', 'b')\ndef run(quick=False):\n    return {'a': 1.0, 'c': 2.0}\n",
     "did not report the declared FIGURES: missing b; undeclared c"),
    ("import sys\ndef run(quick=False):\n    sys.exit('bench: the profile has no participant section')\n",
     "SystemExit: bench: the profile has no participant section"),
)


def test_each_script_that_breaks_the_contract_is_named_with_the_fix(tmp_path):
    for i, (body, _) in enumerate(BROKEN):
        _script(tmp_path, f"bench_x{i}", body)
    proc, _ = _bench(tmp_path, "--quick")
    assert proc.returncode == 1
    failed = [line for line in proc.stderr.splitlines() if line.startswith("bench: bench_x")]
    assert len(failed) == len(BROKEN), proc.stderr
    for i, (_, error) in enumerate(BROKEN):
        line = next(x for x in failed if x.startswith(f"bench: bench_x{i}.py failed: "))
        assert error in line, (line, error)
    assert f"{len(BROKEN)} of {len(BROKEN)} scripts failed" in proc.stderr


def test_a_crashing_script_is_named_with_its_exit_code_and_last_error_line(tmp_path):
    _script(tmp_path, "bench_crash", """
        import os, sys
        def run(quick=False):
            sys.stderr.write("progress 50%\\rfatal: the renderer lost its context\\n")
            sys.stderr.flush()
            os._exit(3)
    """)
    proc, _ = _bench(tmp_path, "--quick")
    assert proc.returncode == 1
    assert "bench: bench_crash.py failed: exit code 3: fatal: the renderer lost its context" in proc.stderr


def test_a_hanging_script_is_stopped_at_the_time_limit_and_named(tmp_path):
    _script(tmp_path, "bench_slow", """
        import time
        def run(quick=False):
            print("waiting for a message that never comes", flush=True)
            time.sleep(120)
            return {"x": 1.0}
    """)
    _script(tmp_path, "bench_good", GOOD)
    proc, fig = _bench(tmp_path, "--quick", "--timeout", "3", timeout=60)
    assert proc.returncode == 1
    assert "bench: bench_slow.py failed: timed out after 3 s (stopped)" in proc.stderr
    assert fig["good_ms"] == 1.5


def test_a_terminated_runner_stops_the_running_script_too(tmp_path):
    pid_file = tmp_path / "pid"
    _script(tmp_path, "bench_slow", f"""
        import os, time
        def run(quick=False):
            open({str(pid_file)!r}, "w").write(str(os.getpid()))
            time.sleep(120)
            return {{"x": 1.0}}
    """)
    proc = subprocess.Popen([sys.executable, str(REPO / "tools" / "bench.py"), "--bench-dir", str(tmp_path), "--out",
                             str(tmp_path / "out.json")], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60.0
        while not (pid_file.exists() and pid_file.read_text()) and time.monotonic() < deadline:
            time.sleep(0.1)
        script_pid = int(pid_file.read_text())
        proc.terminate()
        assert proc.wait(timeout=30) != 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    deadline = time.monotonic() + 10.0
    while _alive(script_pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(script_pid)


def test_what_a_finished_script_left_running_is_stopped(tmp_path):
    pid_file = tmp_path / "pid"
    _script(tmp_path, "bench_leaves", f"""
        import subprocess, sys
        def run(quick=False):
            child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
            open({str(pid_file)!r}, "w").write(str(child.pid))
            return {{"x": 1.0}}
    """)
    proc, fig = _bench(tmp_path)
    assert proc.returncode == 0 and fig["x"] == 1.0
    left = int(pid_file.read_text())
    deadline = time.monotonic() + 10.0
    while _alive(left) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(left)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_a_figure_reported_by_two_scripts_fails_the_second_naming_the_first(tmp_path):
    _script(tmp_path, "bench_a", "def run(quick=False):\n    return {'shared_ms': 1.0}\n")
    _script(tmp_path, "bench_b", "def run(quick=False):\n    return {'shared_ms': 2.0, 'own': 1.0}\n")
    proc, fig = _bench(tmp_path)
    assert proc.returncode == 1
    assert "bench: bench_b.py failed: figure(s) shared_ms already reported by bench_a.py: rename" in proc.stderr
    assert fig["shared_ms"] == 1.0 and "own" not in fig


def test_only_runs_the_named_scripts_and_refuses_an_unknown_one(tmp_path):
    _script(tmp_path, "bench_good", GOOD)
    _script(tmp_path, "bench_other", "def run(quick=False):\n    return {'other_count': 3}\n")
    proc, fig = _bench(tmp_path, "--only", "bench_other")
    assert proc.returncode == 0 and "other_count" in fig and "good_ms" not in fig
    proc, _ = _bench(tmp_path, "--only", "bench_gud")
    assert proc.returncode != 0
    assert "--only bench_gud: no such script" in proc.stderr and "known: bench_good, bench_other" in proc.stderr


def test_last_line_takes_progress_bar_returns_as_line_ends():
    assert runner.last_line("a\n 10%|#   \r100%|####\rValueError: x\n\n") == "ValueError: x"
    assert runner.last_line("\n \n") is None


def _run_def(tree: ast.Module) -> ast.FunctionDef | None:
    return next((n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "run"), None)


@pytest.mark.parametrize("script", sorted((REPO / "bench").glob("bench_*.py")), ids=lambda p: p.name)
def test_every_bench_script_has_a_quick_mode(script):
    source = script.read_text(encoding="utf-8")
    run = _run_def(ast.parse(source))
    assert run is not None, f"{script.name}: no top-level run()"
    names = [a.arg for a in (*run.args.posonlyargs, *run.args.args, *run.args.kwonlyargs)]
    assert "quick" in names, f"{script.name}: run() takes no 'quick' argument"
    n_defaults = len(run.args.defaults)
    positional = [*run.args.posonlyargs, *run.args.args]
    required = positional[:len(positional) - n_defaults] + [
        a for a, d in zip(run.args.kwonlyargs, run.args.kw_defaults) if d is None]
    assert not required, f"{script.name}: run() requires {[a.arg for a in required]}"
    assert '"--quick"' in source, f"{script.name}: no --quick option when run alone"
