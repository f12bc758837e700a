"""``experiment --backend ray``: the same records as the local backend, on a local Ray instance and on a two-node
loopback cluster started with ``ray start`` (one worker process killed mid-run), and a clear error for an
unreachable address.

Every Ray process binds 127.0.0.1 only, uses a private temp dir, has usage statistics off and is stopped by the test
that started it (by pid: the processes whose command line names the test's temp dir or GCS port, and their
children). The figures comparison renders a small figures model (20-degree grid, about 10 s).
"""
from __future__ import annotations

import http.server
import json
import os
import shlex
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from avr_nodes import experiments as ex
from avr_nodes.experiments.ray_backend import RayBackend, RayClusterError, RaySettings, advertised_problem
from avr_nodes.experiments.records import without_volatile

pytest.importorskip("ray")
pytest.importorskip("pybullet")
# one xdist worker runs every Ray test: never two local Ray instances at once on the 2 cores (Makefile)
pytestmark = [pytest.mark.sim, pytest.mark.xdist_group("ray")]

CUPS = {"model_azimuth_step_deg": 10.0, "n_particles": 144, "n_train_episodes": 1, "t_max": 3, "n_noisy": 4}
FIGURES = {"model_azimuth_step_deg": 20.0, "model_elevation_step_deg": 20.0, "n_particles": 200,
           "n_train_episodes": 1, "t_max": 3, "n_noisy": 2}
RAY_ENV = {"RAY_USAGE_STATS_ENABLED": "0"}
REPO = Path(__file__).resolve().parents[2]


def _sets(shrink: dict[str, object]) -> list[str]:
    return [a for k, v in shrink.items() for a in ("--set", f"{k}={v}")]


def _run(out: Path, scenario: str, shrink: dict[str, object], epc: int, *extra: str) -> dict[str, object]:
    rc = ex.main(["--scenario", scenario, "--seed", "3", "--episodes-per-class", str(epc), "--out", str(out),
                  "--no-progress", "--no-plots", *_sets(shrink), *extra])
    assert rc == 0
    summary: dict[str, object] = json.loads((out / "summary.json").read_text())
    return summary


def _records(summary: dict[str, object]) -> object:
    return without_volatile(summary["policies"])


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    for k, v in RAY_ENV.items():
        monkeypatch.setenv(k, v)
    # the backend sets this for its loopback driver; restored after the test (``ray start --address`` refuses it)
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_cups_same_records_on_a_local_ray_instance_as_on_the_local_backend(tmp_path: Path, cache: Path,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    local = _run(tmp_path / "local", "cups", CUPS, 3, "--workers", "1")
    # a cache of its own: the Ray run trains its experience bases on Ray (the training episodes as tasks)
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "ray-cache"))
    ray_run = _run(tmp_path / "ray", "cups", CUPS, 3, "--workers", "2", "--backend", "ray")
    assert _records(ray_run) == _records(local)  # rates, views, moves-derived statistics, per setting
    bases = {p.name: p for p in (cache / "experience").glob("*.npz")}
    assert bases and sorted(bases) == sorted(p.name for p in (tmp_path / "ray-cache" / "experience").glob("*.npz"))
    for name, path in bases.items():  # the same bases, bit for bit in their arrays
        with np.load(path) as a, np.load(tmp_path / "ray-cache" / "experience" / name) as b:
            for key in ("poses", "weights", "actions", "q"):
                np.testing.assert_array_equal(a[key], b[key], err_msg=f"{name}: {key}")
    assert ray_run["machine"]["backend"]["name"] == "ray"  # type: ignore[index]
    assert "backend" not in local["machine"]  # type: ignore[operator]


def test_figures_same_records_on_ray_as_on_the_local_backend(tmp_path: Path, cache: Path) -> None:
    local = _run(tmp_path / "local", "figures", FIGURES, 1, "--workers", "1", "--policies", "rl,random")
    ray_run = _run(tmp_path / "ray", "figures", FIGURES, 1, "--workers", "2", "--backend", "ray",
                   "--policies", "rl,random")
    assert _records(ray_run) == _records(local)


def test_an_unreachable_address_is_a_clear_error_naming_it(tmp_path: Path, cache: Path) -> None:
    port = _free_port()
    t0 = time.monotonic()
    with pytest.raises(SystemExit, match=f"127.0.0.1:{port}"):
        _run(tmp_path / "out", "cups", CUPS, 1, "--backend", "ray", "--address", f"127.0.0.1:{port}")
    assert time.monotonic() - t0 < 60.0
    with pytest.raises(SystemExit, match="--backend ray"):
        _run(tmp_path / "out", "cups", CUPS, 1, "--address", f"127.0.0.1:{port}")


class _SilentListener:
    """A TCP port on 127.0.0.1 that accepts connections (the kernel's backlog) and never answers."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.address = f"127.0.0.1:{self.sock.getsockname()[1]}"

    def close(self) -> None:
        self.sock.close()


class _TinyHttp:
    """An HTTP/1.1 server on 127.0.0.1 in a thread (every GET: 200 "hello"), shut down by ``close``."""

    def __init__(self) -> None:
        class Hello(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 (the handler's name)
                self.send_response(200)
                self.end_headers()
                self.wfile.write(b"hello")

            def log_message(self, *args: object) -> None:
                pass

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Hello)
        self.address = f"127.0.0.1:{self.server.server_address[1]}"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()
        self.thread.join(timeout=10)


@pytest.mark.parametrize("kind", ["silent", "http"])
def test_an_address_that_is_not_a_ray_head_is_a_one_line_error_naming_it(tmp_path: Path, cache: Path,
                                                                          kind: str) -> None:
    """``experiment --address`` at a silent TCP listener or an HTTP server (in a subprocess, bounded: before,
    it waited for minutes without output)."""
    server = _SilentListener() if kind == "silent" else _TinyHttp()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p), **RAY_ENV)
    try:
        done = subprocess.run([sys.executable, "-m", "avr_nodes.experiments", "--backend", "ray", "--address",
                               server.address, "--scenario", "cups", "--episodes-per-class", "1", "--no-progress",
                               "--no-plots", "--out", str(tmp_path / "out"), *_sets(CUPS)],
                              env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    finally:
        server.close()
    assert done.returncode != 0
    lines = [line for line in done.stderr.splitlines() if server.address in line]
    assert len(lines) == 1 and lines[0].startswith("experiment: cannot reach the Ray cluster at " + server.address)
    assert ("no answer to a gRPC client's greeting" if kind == "silent" else "not as a Ray head's GCS") in lines[0]


def test_a_loopback_head_that_advertises_another_address_is_named_with_the_fix() -> None:
    problem = advertised_problem("127.0.0.1:6379", ["10.0.0.7"])
    assert problem is not None and problem.startswith("the Ray cluster at 127.0.0.1:6379 advertises its nodes at "
                                                      "10.0.0.7, not on loopback")
    assert "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 ray start --head --node-ip-address=127.0.0.1" in problem
    assert advertised_problem("127.0.0.1:6379", ["127.0.0.1", "10.0.0.7"]) is None
    assert advertised_problem("127.0.0.1:6379", []) is None


def test_the_connect_timeout_is_a_setting(cache: Path) -> None:
    server = _SilentListener()
    try:
        with pytest.raises(RayClusterError, match=f"{server.address}: .* within 0.5 s"):
            RayBackend(RaySettings(address=server.address, connect_timeout_s=0.5)).start()
    finally:
        server.close()


# -- a two-node loopback cluster ---------------------------------------------------------------------------------

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


#: ``ray start`` with the node address kept as given: Ray 2.x turns 127.0.0.1 into the machine's outward address
#: (and then listens on every interface) unless RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0, which ``ray start --address``
#: refuses; this keeps 127.0.0.1 for head and worker alike.
RAY_START = ("import sys, ray._private.services as s; s.resolve_ip_for_localhost = lambda h: h; "
             "from ray.scripts.scripts import main; sys.argv[0] = 'ray'; main()")


def _proc_table() -> dict[int, tuple[int, str]]:
    table: dict[int, tuple[int, str]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        table[int(d.name)] = (ppid, cmd)
    return table


class LoopbackCluster:
    """A head and a worker node (``ray start``, one CPU each) on 127.0.0.1, in a private temp dir."""

    def __init__(self, root: Path, env: dict[str, str]) -> None:
        self.temp_dir = Path(f"/tmp/avr-rt-{os.getpid()}-{_free_port()}")
        self.port = _free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.env = env
        self.root = root

    def _start(self, *args: str) -> None:
        cmd = [sys.executable, "-c", RAY_START, "start", "--node-ip-address=127.0.0.1", "--num-cpus", "1",
               "--object-store-memory", "100000000", "--disable-usage-stats", *args]
        done = subprocess.run(cmd, env=self.env, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]

    def start(self) -> None:
        self._start("--head", f"--port={self.port}", "--include-dashboard=false", f"--temp-dir={self.temp_dir}")
        self._start(f"--address={self.address}")

    def pids(self) -> set[int]:
        """Every process of this cluster: those naming its temp dir or GCS address, and their descendants."""
        table = _proc_table()
        mine = {p for p, (_, cmd) in table.items() if str(self.temp_dir) in cmd or self.address in cmd}
        grew = True
        while grew:
            kids = {p for p, (pp, _) in table.items() if pp in mine and p not in mine}
            mine |= kids
            grew = bool(kids)
        return mine - {os.getpid()}

    def raylets(self) -> list[int]:
        table = _proc_table()
        return sorted(p for p in self.pids() if "/raylet/raylet " in table.get(p, (0, ""))[1])

    def chunk_workers(self, raylet: int) -> list[int]:
        """The worker processes of a raylet running an episode chunk (their title is ``ray::_run_chunk``)."""
        return [p for p, (pp, cmd) in _proc_table().items() if pp == raylet and cmd.startswith("ray::_run_chunk")]

    def stop(self) -> None:
        for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
            pids = self.pids()
            for p in pids:
                try:
                    os.kill(p, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(Path(f"/proc/{p}").exists() for p in pids):
                time.sleep(0.2)
        subprocess.run(["rm", "-rf", str(self.temp_dir)], check=False, timeout=30)


@pytest.fixture
def cluster(tmp_path: Path, cache: Path) -> Iterator[LoopbackCluster]:
    env = dict(os.environ)
    # the nodes' workers import the project from this tree and cache into their own (empty) directory: the model
    # and the experience base reach them through the object store
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    env["AVR_CACHE_DIR"] = str(tmp_path / "node-cache")
    env.update(RAY_ENV)
    env.pop("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", None)  # the nodes keep 127.0.0.1 through RAY_START instead
    c = LoopbackCluster(tmp_path, env)
    try:
        c.start()
        yield c
    finally:
        c.stop()


def test_two_node_cluster_survives_a_killed_worker_with_identical_records(tmp_path: Path,
                                                                           cluster: LoopbackCluster) -> None:
    local = _run(tmp_path / "local", "cups", CUPS, 6, "--workers", "1", "--policies", "rl,random")
    assert len(cluster.raylets()) == 2
    killed: list[int] = []

    def kill_one() -> None:  # a worker running a chunk on the second node (else the head's), once
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and not killed:
            for raylet in reversed(cluster.raylets()):
                workers = cluster.chunk_workers(raylet)
                if workers:
                    time.sleep(0.5)  # mid-chunk
                    os.kill(workers[0], signal.SIGKILL)
                    killed.append(workers[0])
                    return
            time.sleep(0.1)

    killer = threading.Thread(target=kill_one, daemon=True)
    killer.start()
    ray_run = _run(tmp_path / "ray", "cups", CUPS, 6, "--backend", "ray", "--address", cluster.address,
                   "--policies", "rl,random")
    killer.join(timeout=10)
    assert killed, "no worker process ran an episode chunk"
    assert _records(ray_run) == _records(local)
    backend = ray_run["machine"]["backend"]  # type: ignore[index]
    assert backend["nodes"] == 2 and backend["cpus"] == 2
    # the node's empty cache got the model and the experience base from the object store
    assert list((tmp_path / "node-cache" / "models").glob("cups_*.npz"))
    assert list((tmp_path / "node-cache" / "experience").glob("cups_*.npz"))


# -- docs/cluster.md's single-machine recipe, as written ----------------------------------------------------------

def _recipe() -> list[str]:
    """The shell lines of docs/cluster.md's "On one machine" block (continuations joined)."""
    text = (REPO / "docs" / "cluster.md").read_text()
    block = text.split("## On one machine", 1)[1].split("```", 2)[1]
    return [line.strip() for line in block.replace("\\\n", " ").splitlines()[1:] if line.strip()]


class RecipeHead(LoopbackCluster):
    """The recipe's ``ray start --head`` line, on a free port, in a private temp dir, one CPU, started with no
    project path in its environment (the user's shell has not sourced the workspace)."""

    def start_line(self, line: str) -> None:
        words = shlex.split(line.replace("6379", str(self.port)).replace("$(nproc)", "1"))
        env = {k: v for k, v in self.env.items() if k != "PYTHONPATH"}
        while "=" in words[0]:
            key, value = words.pop(0).split("=", 1)
            env[key] = value
        assert words[:2] == [".venv/bin/ray", "start"]
        cmd = [str(Path(sys.executable).parent / "ray"), *words[1:], f"--temp-dir={self.temp_dir}",
               "--object-store-memory", "100000000"]
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120, cwd=self.root)
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]


def test_the_single_machine_recipe_of_docs_cluster_md_runs_as_written(tmp_path: Path, cache: Path) -> None:
    start, run, stop = _recipe()
    assert stop == ".venv/bin/ray stop"  # replaced here by stopping this test's processes by pid
    env = {k: v for k, v in os.environ.items() if k != "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"}
    head = RecipeHead(tmp_path, env)
    try:
        head.start_line(start)
        table = _proc_table()
        raylets = [table[p][1] for p in head.raylets()]
        assert len(raylets) == 1 and "--node_ip_address=127.0.0.1 " in raylets[0]  # advertised: loopback
        assert RayBackend(RaySettings(address=head.address))._node_addresses(head.address) == ["127.0.0.1"]
        words = shlex.split(run.replace("6379", str(head.port)))
        assert words[0] == "experiment"
        out = words.index("--out")
        words[out + 1] = str(tmp_path / "out")
        rc = ex.main([*words[1:], "--no-progress", "--no-plots", *_sets(CUPS)])
        assert rc == 0  # the workers imported the project through the job's PYTHONPATH
        summary = json.loads((tmp_path / "out" / "summary.json").read_text())
        assert summary["machine"]["backend"]["address"] == f"127.0.0.1:{head.port}"
    finally:
        head.stop()
