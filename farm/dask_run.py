"""Running a job on Dask distributed: a LocalCluster here, or a studio's scheduler.

Each chunk is one task (``tasks.run_layer_chunk``); a layer's chunks take the
futures of the layers they wait for as arguments, so Dask starts them only when
those are done (a task dependency, not a sleep). ``retries`` covers a chunk
that fails (``retries=`` per task) and a worker that dies holding it (the
scheduler's ``allowed-failures``). Results are released as soon as the client
has read them, so a worker lost later never makes Dask recompute a finished
chunk.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import re
import sys
import uuid
from collections.abc import Iterator

from celhair.errors import CelHairError
from celhair.farm.job import Chunk, Job
from celhair.farm.tasks import ChunkFailed, run_layer_chunk

CONNECT_TIMEOUT_S = 5.0
_ADDRESS = re.compile(r"^(tcp|tls)://[^\s/:]+:\d{1,5}$")


def available_cores() -> int:
    """The CPUs this process may run on (affinity), not the machine's count."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


@dataclasses.dataclass
class ChunkOutcome:
    """What the client learnt about one chunk."""

    chunk: Chunk
    failed: dict[int, str]
    host: str = ""
    seconds: float = 0.0
    worker: str = ""


@contextlib.contextmanager
def connect(scheduler: str | None, *, workers: int | None, retries: int) -> Iterator[object]:
    """A Dask client: to ``scheduler`` (``tcp://HOST:PORT``) or to a LocalCluster of
    ``workers`` processes (default: one per available core), one thread each, on
    127.0.0.1. The scheduler's allowed-failures is raised to ``retries``."""
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError:
        raise CelHairError("Dask distributed is not installed", fix="pip install 'celhair[farm]'") from None
    dask.config.set({"distributed.scheduler.allowed-failures": retries})
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=workers or available_cores(),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.CRITICAL,  # failed chunks are in the summary, not a log
        )
        try:
            with Client(cluster) as client:
                yield client
        finally:
            cluster.close()
        return
    if not _ADDRESS.match(scheduler):
        raise CelHairError(
            f"--scheduler {scheduler!r} is not a scheduler address",
            fix="pass tcp://HOST:PORT, e.g. --scheduler tcp://127.0.0.1:8786",
        )
    # Logs of a failed connection attempt are one line below, not a traceback.
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        raise CelHairError(
            f"cannot reach the Dask scheduler at {scheduler} ({type(exc).__name__})",
            fix="start one there with `dask scheduler`, or leave out --scheduler to run on this machine",
        ) from None
    with client:
        _raise_allowed_failures(client, retries)
        yield client


def _raise_allowed_failures(client, retries: int) -> None:
    """A running scheduler read allowed-failures at its start; raise it to match
    ``retries`` so a worker dying under a chunk is retried as often as a failure."""

    def _set(dask_scheduler, value=retries):
        dask_scheduler.allowed_failures = max(dask_scheduler.allowed_failures, value)
        return dask_scheduler.allowed_failures

    with contextlib.suppress(Exception):  # a scheduler that refuses run_on_scheduler keeps its own
        client.run_on_scheduler(_set)


def run_job(client, job: Job, *, retries: int, progress: bool = True) -> list[ChunkOutcome]:
    """Submit every chunk of ``job`` and wait for all of them; one outcome per chunk."""
    from distributed import as_completed
    from tqdm import tqdm

    for layer in job.layers:
        _empty_scratch(layer)
    token = uuid.uuid4().hex[:8]
    futures_of: dict[str, list] = {}
    chunk_of: dict[str, Chunk] = {}
    for layer in job.layers:
        waits = [f for name in layer.depends_on for f in futures_of[name]]
        futures_of[layer.name] = []
        for chunk in layer.chunks():
            future = client.submit(
                run_layer_chunk,
                layer,
                chunk,
                *waits,
                key=f"celhair-{job.name}-{chunk.name}-{token}",
                retries=retries,
                pure=False,
            )
            futures_of[layer.name].append(future)
            chunk_of[future.key] = chunk
    pending = [f for fs in futures_of.values() for f in fs]
    del futures_of  # the client keeps nothing but the futures still pending
    outcomes: list[ChunkOutcome] = []
    bar = tqdm(
        total=job.frame_count, desc=f"farm {job.name}", unit="frame", disable=not progress, file=sys.stderr
    )
    with bar:
        completed = as_completed(pending)
        pending.clear()
        for future in completed:
            chunk = chunk_of[future.key]
            outcomes.append(_outcome(future, chunk))
            future.release()
            del future
            bar.update(len(chunk.frames) or 1)
    return outcomes


def _empty_scratch(layer) -> None:
    """Remove an earlier run's files from the folder the layer owns."""
    if layer.scratch is None or not layer.scratch.is_dir():
        return
    for path in layer.scratch.iterdir():
        if path.is_file():
            path.unlink()


def _outcome(future, chunk: Chunk) -> ChunkOutcome:
    frames = chunk.frames or (0,)
    try:
        result = future.result()
    except ChunkFailed as exc:
        if exc.result["chunk"] != chunk.name:  # a chunk it waited for failed
            why = f"not run: {exc.result['chunk']} failed ({exc.result['error']})"
            return ChunkOutcome(chunk, {f: why for f in frames})
        result = exc.result
        return ChunkOutcome(chunk, result["failed"], result["host"], result["seconds"], result["worker"])
    except Exception as exc:  # KilledWorker and the like: the scheduler gave up on it
        why = " ".join(f"{type(exc).__name__}: {exc}".split())
        return ChunkOutcome(chunk, {f: why for f in frames})
    return ChunkOutcome(chunk, {}, result["host"], result["seconds"], result["worker"])
