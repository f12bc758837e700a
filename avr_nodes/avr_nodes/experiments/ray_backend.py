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

from .backends import BLOCK, Outcome, SourceSpec, Task, Work, limit_threads, run_task, single_thread_env
from .records import EpisodeSource
from .settings import Setting

__all__ = ["RayBackend", "RayClusterError", "RaySettings", "cache_files"]

#: The cache files of a run: path relative to the cache directory -> contents.
CacheFiles = dict[str, bytes]


class RayClusterError(RuntimeError):
    """The Ray cluster could not be reached or lost the run."""


@dataclass(frozen=True)
class RaySettings:
    """``address`` None: a local instance on loopback (``num_cpus``, default this machine's cores;
    ``object_store_memory`` bytes, default Ray's), shut down at the end. ``connect_timeout_s`` bounds reaching the
    cluster, ``stall_timeout_s`` the wait for the next finished chunk, ``max_retries`` the re-runs of a chunk
    whose worker died."""

    address: str | None = None
    num_cpus: int | None = None
    object_store_memory: int | None = None
    connect_timeout_s: float = 60.0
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
            paths = [pipe.model_path()] + ([pipe.experience_path()] if s.policy == "rl" else [])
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
        env_vars = single_thread_env()
        if address is None:  # this machine: the workers import what this process imports
            env_vars["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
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
        """A bounded TCP connect to the head's GCS port first: ``ray.init`` retries an unreachable address for
        minutes."""
        try:
            with socket.create_connection(hp, timeout=min(10.0, self.settings.connect_timeout_s)):
                pass
        except OSError as exc:
            raise RayClusterError(f"cannot reach the Ray cluster at {address} ({exc}); start its head with "
                                  "'ray start --head --port PORT' and give --address HOST:PORT of that head") from exc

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

