"""The experiment's episodes on a Ray cluster (``experiment --backend ray [--address ADDR]``).

The driver prepares every setting (model, experience base: ``run_experiment``) as the local backend does, then puts
the episode source's recipe and the cache files its workers load (the object model and the experience bases,
``.npz``) into Ray's object store once. Each task runs a chunk of consecutive episodes; a worker process builds its
source on its first task (writing the shipped files into its node's cache directory when they are missing there)
and keeps it for every later task of the run, so the arrays cross the network once per node, not once per task.
Records stream back as chunks finish (the progress bar counts episodes).

Same records as the local backend: every episode draws from ``episode_seed(seed, class, episode)`` and runs with one
BLAS thread, whatever node runs it. A worker that dies (its process or its node) makes Ray re-run its chunk
elsewhere (task retries); the run ends with every record or with the error that exhausted the retries.

Loopback: Ray 2.x replaces a node address of ``127.0.0.1`` by the machine's outward address (and then listens on
every interface) unless ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``; for a local instance and a loopback ``--address``
this module sets it, so every Ray process binds 127.0.0.1 only. Usage statistics are off
(``RAY_USAGE_STATS_ENABLED=0``).

Connecting is bounded (``RaySettings.connect_timeout_s``): before ``ray.init`` the head's port must answer an HTTP/2
client preface as a gRPC server does (a silent port or an HTTP server is an error naming the address), and a
loopback head must advertise a loopback node. The job's ``PYTHONPATH`` (``worker_pythonpath``) makes every node's
workers import the project from where the driver imported it.
"""
from __future__ import annotations

import ipaddress
import os
import shutil
import socket
import sys
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import AbstractContextManager, suppress
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol, runtime_checkable

from avr_nodes import simulation
from avr_nodes.core.policy import needs_experience

from .backends import BLOCK, Outcome, SourceSpec, Task, Work, limit_threads, run_task, single_thread_env
from .records import EpisodeSource
from .settings import Setting

__all__ = ["RayBackend", "RayClusterError", "RaySettings", "advertised_problem", "cache_files", "worker_pythonpath"]

#: The cache files of a run: path relative to the cache directory -> contents.
CacheFiles = dict[str, bytes]


class RayClusterError(RuntimeError):
    """The Ray cluster could not be reached or lost the run."""


@dataclass(frozen=True)
class RaySettings:
    """``address`` None: a local instance on loopback (``num_cpus``, default this machine's cores;
    ``object_store_memory`` bytes, default Ray's), shut down at the end. ``connect_timeout_s`` bounds reaching the
    cluster's head (a TCP connect and its GCS's first answer), ``stall_timeout_s`` the wait for the next finished chunk, ``max_retries`` the re-runs of a chunk
    whose worker died."""

    address: str | None = None
    num_cpus: int | None = None
    object_store_memory: int | None = None
    connect_timeout_s: float = 10.0
    stall_timeout_s: float = 3600.0
    max_retries: int = 5


@runtime_checkable
class _CachedPipeline(Protocol):
    cache_dir: Path

    def model_path(self) -> Path: ...

    def experience_path(self) -> Path: ...


@runtime_checkable
class PipelineSource(Protocol):
    """A source that loads its model and experience bases from a pipeline's cache (``PipelineEpisodeSource``)."""

    def pipeline(self, setting: Setting) -> AbstractContextManager[_CachedPipeline]: ...


def cache_files(source: EpisodeSource, settings: Sequence[Setting]) -> CacheFiles:
    """The model and experience files the settings' workers load (after ``prepare``), relative to the cache
    directory; nothing for a source without a pipeline cache."""
    out: CacheFiles = {}
    if not isinstance(source, PipelineSource):
        return out
    for s in settings:
        with source.pipeline(s) as pipe:
            paths = [pipe.model_path()] + ([pipe.experience_path()] if needs_experience(s.policy) else [])
            root = Path(pipe.cache_dir).resolve()
            for p in paths:
                p = Path(p).resolve()
                if p.is_file() and p.is_relative_to(root):
                    out[str(p.relative_to(root))] = p.read_bytes()
    return out


def _write_missing(files: CacheFiles, cache_dir: Path) -> None:
    """The shipped files a node lacks, written atomically (a name is a checksum of its configuration, and the
    loaders check the contents: an existing file is the same one)."""
    for rel, data in files.items():
        target = cache_dir / rel
        if target.exists():
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".ship-", suffix=".npz")
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, target)


_SOURCES: dict[str, EpisodeSource] = {}  # the run's source in this worker process (one run at a time)


def _worker_source(run_id: str, box: list[Any]) -> EpisodeSource:
    import ray

    source = _SOURCES.get(run_id)
    if source is None:
        limit_threads()
        spec, files = ray.get(box[0])
        from avr_nodes.core.cache import default_cache_dir

        cache_dir = spec.kwargs.get("cache_dir")
        _write_missing(files, Path(cache_dir) if cache_dir else default_cache_dir())
        source = spec.build()
        _SOURCES.clear()
        _SOURCES[run_id] = source
    return source


def _run_chunk(run_id: str, box: list[Any], chunk: list[Task], work: Work = "evaluate") -> list[tuple[int, Outcome]]:
    """A Ray task: consecutive episodes (``work``: ``backends.run_task``) on this worker's source (``box`` holds the
    payload's reference, so Ray does not fetch the payload for every task)."""
    source = _worker_source(run_id, box)
    return [(t[0], run_task(source, t, work)) for t in chunk]


#: The top-level packages of this project a worker imports (those this driver has imported come first on the path),
#: besides the simulation package's (``simulation.modules``: found by entry point).
PROJECT_PACKAGES = ("avr_nodes", "avr_interfaces")


def worker_pythonpath() -> str:
    """The job's ``PYTHONPATH``: the directories holding this project's packages and the simulation package's as
    this driver imported them, then the driver's ``sys.path`` (where the simulation package's entry points are
    found); so a node's workers import the project without the user's shell having sourced anything (every node
    has the project at the same path, docs/cluster.md)."""
    roots: list[str] = []
    for name in (*PROJECT_PACKAGES, *simulation.modules()):
        module = sys.modules.get(name)
        for location in getattr(module, "__path__", None) or []:
            roots.append(str(Path(location).resolve().parent))
    return os.pathsep.join(dict.fromkeys(p for p in roots + sys.path if p))


def _host_port(address: str) -> tuple[str, int] | None:
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return None
    return host.strip("[]"), int(port)


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


#: What an HTTP/2 client sends first (RFC 9113, section 3.4): the preface and an empty SETTINGS frame.
_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
_H2_FRAME_HEADER = 9
_H2_SETTINGS = 4


def _grpc_preface_answer(hp: tuple[str, int], timeout: float) -> bytes:
    """The first bytes a server at ``hp`` answers to an HTTP/2 client preface (empty: it closed the connection);
    ``TimeoutError`` naming the step when the connect or the answer takes longer than ``timeout`` seconds."""
    try:
        sock = socket.create_connection(hp, timeout=timeout)
    except TimeoutError as exc:
        raise TimeoutError("no TCP connection") from exc
    answer = b""
    with sock:
        sock.settimeout(timeout)
        try:
            sock.sendall(_H2_PREFACE)
            while len(answer) < _H2_FRAME_HEADER:
                part = sock.recv(_H2_FRAME_HEADER - len(answer))
                if not part:
                    break
                answer += part
        except TimeoutError as exc:
            raise TimeoutError("a TCP connection, but no answer to a gRPC client's greeting") from exc
        except ConnectionResetError:
            pass  # what it sent before it reset the connection is its answer
    return answer


def _is_http2_settings(header: bytes) -> bool:
    """Whether ``header`` is the frame header of an HTTP/2 SETTINGS frame on stream 0 (a server's preface)."""
    return (len(header) == _H2_FRAME_HEADER and header[3] == _H2_SETTINGS
            and int.from_bytes(header[5:9], "big") & 0x7FFFFFFF == 0)


def advertised_problem(address: str, node_addresses: Sequence[str]) -> str | None:
    """Why a driver on loopback cannot join the cluster at the loopback ``address`` whose alive nodes advertise
    ``node_addresses`` (None: one of them is loopback, or none is known): a head that advertises the machine's
    outward address (``ray start`` without ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``) has no raylet on 127.0.0.1,
    and ``ray.init`` would wait a minute for one."""
    if not node_addresses or any(_is_loopback(a) for a in node_addresses):
        return None
    shown = ", ".join(sorted(set(node_addresses)))
    return (f"the Ray cluster at {address} advertises its nodes at {shown}, not on loopback, so a driver on "
            "127.0.0.1 cannot join it; restart its head with RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 ray start --head "
            "--node-ip-address=127.0.0.1 ... (docs/cluster.md, 'On one machine')")


class RayBackend:
    """A Ray cluster as the experiment's backend; a context manager (``with RayBackend(settings) as backend``)
    that connects (or starts a local instance) on entry and disconnects (or shuts it down) on exit, also on an
    error or Ctrl-C."""

    def __init__(self, settings: RaySettings | None = None) -> None:
        self.settings = settings or RaySettings()
        self._temp_dir: str | None = None
        self._connected = False
        self.started_local = False

    # -- lifecycle
    def __enter__(self) -> RayBackend:
        self.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    def start(self) -> None:
        address = self.settings.address
        hp = _host_port(address) if address else None
        if address and hp is None and "://" not in address and address != "auto":
            raise RayClusterError(f"--address {address!r}: expected HOST:PORT of a Ray head (the GCS port "
                                  "'ray start --head --port' printed), e.g. 127.0.0.1:6379")
        loopback = address is None or (hp is not None and _is_loopback(hp[0]))
        os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
        if loopback:
            os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # read when ray is imported
        if hp is not None:
            self._check_reachable(address or "", hp)
        import ray
        from ray._private import ray_constants

        if loopback:
            ray_constants.ENABLE_RAY_CLUSTER = False  # ray imported before the variable was set: the same effect
        if hp is not None and loopback:
            problem = advertised_problem(address or "", self._node_addresses(address or ""))
            if problem:
                raise RayClusterError(problem)
        env_vars = single_thread_env()
        env_vars["PYTHONPATH"] = worker_pythonpath()  # the job's workers import what this driver imports
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                  "runtime_env": {"env_vars": env_vars}}
        if loopback:
            kwargs["_node_ip_address"] = "127.0.0.1"
        if address is None:
            self._temp_dir = tempfile.mkdtemp(prefix="avr-ray-")
            kwargs.update(num_cpus=self.settings.num_cpus or os.cpu_count() or 1, _temp_dir=self._temp_dir,
                          object_store_memory=self.settings.object_store_memory)
        try:
            ray.init(address=address, **kwargs)
        except Exception as exc:
            self._cleanup_temp()
            where = f"the Ray cluster at {address}" if address else "a local Ray instance"
            raise RayClusterError(f"cannot start or reach {where}: {exc}") from exc
        self._connected = True
        self.started_local = address is None

    def _check_reachable(self, address: str, hp: tuple[str, int]) -> None:
        """A bounded check that a Ray head's GCS answers at ``hp`` (``ray.init`` retries an address that is
        unreachable or not Ray for minutes): a TCP connect, then the HTTP/2 connection preface a gRPC server
        answers with its SETTINGS frame, both within ``connect_timeout_s``."""
        timeout = self.settings.connect_timeout_s
        fix = "start its head with 'ray start --head --port PORT' and give --address HOST:PORT of that head"
        try:
            answer = _grpc_preface_answer(hp, timeout)
        except TimeoutError as exc:
            raise RayClusterError(f"cannot reach the Ray cluster at {address}: {exc} within {timeout:g} s (not a "
                                  f"Ray head's GCS port?); {fix}") from exc
        except OSError as exc:
            raise RayClusterError(f"cannot reach the Ray cluster at {address} ({exc}); {fix}") from exc
        if not _is_http2_settings(answer):
            shown = answer[:40].decode("ascii", errors="replace").splitlines()[0] if answer else "closed"
            raise RayClusterError(f"cannot reach the Ray cluster at {address}: it answers {shown!r}, not as a Ray "
                                  f"head's GCS (gRPC); {fix}")

    def _node_addresses(self, address: str) -> list[str]:
        """The addresses the cluster's alive nodes advertise (the head's GCS asked, within ``connect_timeout_s``);
        empty when the GCS does not tell (``ray.init`` then decides)."""
        from ray._raylet import GcsClient  # type: ignore[attr-defined]
        from ray.core.generated.gcs_pb2 import GcsNodeInfo  # type: ignore[attr-defined]

        try:
            nodes = GcsClient(address=address).get_all_node_info(timeout=self.settings.connect_timeout_s)
        except Exception:  # an older or newer GCS API: no check, ray.init reports what it finds
            return []
        return [str(n.node_manager_address) for n in nodes.values() if n.state == GcsNodeInfo.GcsNodeState.ALIVE]

    def stop(self) -> None:
        if self._connected:
            import ray

            with suppress(Exception):
                ray.shutdown()
            self._connected = False
        self._cleanup_temp()

    def _cleanup_temp(self) -> None:
        if self._temp_dir is not None:
            shutil.rmtree(self._temp_dir, ignore_errors=True)
            self._temp_dir = None

    # -- what the summary reports
    @property
    def workers(self) -> int:
        """The cluster's CPUs: how many episode chunks run at once."""
        import ray

        return int(ray.cluster_resources().get("CPU", 0)) if self._connected else 0

    def describe(self) -> dict[str, Any]:
        import ray

        nodes = [n for n in ray.nodes() if n.get("Alive")] if self._connected else []
        return {"name": "ray", "address": self.settings.address or "local", "nodes": len(nodes),
                "cpus": self.workers, "ray": ray.__version__}

    # -- the run
    def chunks(self, tasks: Sequence[Task]) -> list[list[Task]]:
        """Consecutive tasks (one setting's episodes of a block, ``parallel.run_episodes``'s order), at most
        ``BLOCK`` per chunk and about 16 chunks per CPU."""
        per = max(1, min(BLOCK, len(tasks) // (max(1, self.workers) * 16)))
        return [list(tasks[i:i + per]) for i in range(0, len(tasks), per)]

    def run(self, spec: SourceSpec, source: EpisodeSource, tasks: Sequence[Task],
            work: Work = "evaluate") -> Iterator[tuple[int, Outcome]]:
        if not self._connected:
            raise RayClusterError("the Ray backend is not started: use it as 'with RayBackend(...) as backend'")
        import ray

        settings = list(dict.fromkeys(t[1] for t in tasks))
        payload = ray.put((spec, cache_files(source, settings)))  # once per run, fetched once per worker process
        remote = ray.remote(num_cpus=1, max_retries=self.settings.max_retries, retry_exceptions=False)(_run_chunk)
        run_id = payload.hex()
        pending = {remote.remote(run_id, [payload], chunk, work): len(chunk) for chunk in self.chunks(tasks)}
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1, timeout=self.settings.stall_timeout_s)
                if not done:
                    raise RayClusterError(f"no episode chunk finished within {self.settings.stall_timeout_s:g} s on "
                                          f"{self.describe()['address']}: is the cluster alive and has it free CPUs?")
                for ref in done:
                    pending.pop(ref)
                    try:
                        records = ray.get(ref, timeout=self.settings.stall_timeout_s)
                    except ray.exceptions.RayError as exc:
                        raise RayClusterError(f"an episode chunk failed on the Ray cluster after "
                                              f"{self.settings.max_retries} retries: {exc}") from exc
                    yield from records
        finally:
            for ref in pending:  # an error or Ctrl-C: the cluster stops this run's work
                with suppress(Exception):
                    ray.cancel(ref, force=True)
            del payload

