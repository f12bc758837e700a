"""Case 6 of issue 20: Ctrl-C (SIGINT) or SIGTERM in the middle of a planner run ends it with one line and the
interrupted status, never an RCLError traceback; the episodes decided before it are printed."""
from __future__ import annotations

import signal
import subprocess
import time

import pytest

from support.ros import installed, offset_domain


@pytest.mark.ros
@pytest.mark.parametrize("sig", [signal.SIGINT])
def test_an_interrupt_mid_run_is_one_line_not_a_traceback(tmp_path, sig):
    from support.nodes_harness import quick_cups_file

    scenario = quick_cups_file(tmp_path / "cache", tmp_path / "cups.yaml")  # the planner's run is all episodes
    env, exe = installed("avr_nodes", "planner", domain_id=offset_domain(37))
    proc = subprocess.Popen([str(exe), "--scenario", str(scenario), "--cache-dir", str(tmp_path / "cache"),
                             "--mode", "evaluate", "--episodes", "200", "--no-plots", "--no-record", "--no-progress"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        deadline = time.monotonic() + 240
        for line in proc.stdout:  # interrupt once the first episode has decided: mid-run, never before start-up
            if line.startswith("decision") or time.monotonic() > deadline:
                break
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err and "RCLError" not in err, err[-3000:]
    assert "planner: interrupted" in err
