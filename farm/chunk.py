"""Running one chunk of farm work: a ``celhair`` subprocess of the worker.

The subprocess runs in a process group of its own (so a stop reaches everything
it started) and asks the kernel for SIGKILL when the thread that started it dies
(``prctl(PR_SET_PDEATHSIG)``), so a worker killed mid-chunk takes its render
with it: no orphan goes on writing frames that the re-run elsewhere also
writes. Every attempt appends to the chunk's log, headed by a line naming the
host, worker and attempt, so a log shows how often a chunk ran.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import functools
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from celhair.fileio import prepare_output_folder

# Bound before any fork: the child between fork and exec may only call what is
# already loaded (no imports, no allocations behind a lock).
_PR_SET_PDEATHSIG = 1
try:
    _prctl = ctypes.CDLL(None, use_errno=True).prctl
except (OSError, AttributeError):  # not Linux: the process group still stops the chunk
    _prctl = None

ATTEMPT_HEADER = "== celhair farm attempt"


def _die_with_parent(parent_pid: int) -> None:
    """preexec_fn: SIGKILL this process when the starting thread dies; if the
    parent is already gone (it died between fork and here), exit at once."""
    if _prctl is not None:
        _prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent_pid:
        os._exit(137)


@dataclasses.dataclass(frozen=True)
class ChunkRun:
    """What one attempt of a chunk did: its exit status and the log it wrote."""

    returncode: int
    log: str
    seconds: float
    host: str


def celhair_command() -> list[str]:
    """The command that starts ``celhair`` with the interpreter running this one,
    so a worker runs the same installation as the code it was handed."""
    return [sys.executable, "-m", "celhair"]


def run_chunk(
    argv: list[str], log: str | os.PathLike[str], *, label: str, timeout: float | None = None
) -> ChunkRun:
    """Run ``celhair ARGV`` with its output appended to ``log``; returns when it ends.

    The child gets its own process group and a parent-death signal; if this
    call is interrupted (or the timeout passes) the whole group is killed.
    """
    log = Path(log)
    prepare_output_folder(log)
    host = socket.gethostname()
    start = time.perf_counter()
    with open(log, "a", encoding="utf-8") as out:
        out.write(
            f"{ATTEMPT_HEADER} {label} host={host} worker-pid={os.getpid()} "
            f"started={time.time():.3f} ({time.strftime('%Y-%m-%dT%H:%M:%S')})\n"
        )
        out.write("$ celhair " + " ".join(argv) + "\n")
        out.flush()
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        proc = subprocess.Popen(
            celhair_command() + argv,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
            process_group=0,
            preexec_fn=functools.partial(_die_with_parent, os.getpid()),
        )
        out.write(f"== child pid {proc.pid}\n")
        out.flush()
        try:
            code = proc.wait(timeout=timeout)
        except BaseException:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            raise
        seconds = time.perf_counter() - start
        out.write(f"== exit status {code} after {seconds:.2f} s ended={time.time():.3f}\n")
    return ChunkRun(code, str(log), seconds, host)


def attempts_in(log: str | os.PathLike[str]) -> list[dict[str, str]]:
    """The attempts a chunk's log records: each attempt's ``key=value`` fields
    (host, worker-pid, started, and child-pid and ended once known)."""
    path = Path(log)
    attempts: list[dict[str, str]] = []
    for line in path.read_text(encoding="utf-8").splitlines() if path.exists() else []:
        if line.startswith(ATTEMPT_HEADER):
            attempts.append(dict(w.split("=", 1) for w in line.split() if "=" in w))
        elif line.startswith("== child pid ") and attempts:
            attempts[-1]["child-pid"] = line.split()[-1]
        elif line.startswith("== exit status ") and attempts:
            attempts[-1]["ended"] = line.rsplit("ended=", 1)[-1]
            attempts[-1]["status"] = line.split()[3]
    return attempts
