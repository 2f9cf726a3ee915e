"""Farm benchmark: the side tail rendered at 960x540 on a LocalCluster (one
single-threaded worker per available core, ``CHUNK`` frames per task) against
the same frames in one ``celhair render`` process using every core, in the same
run. Reported: both wall times and their ratio, the farm's overhead per task
and per frame, and where it goes:

- ``cluster_start_s``: starting the LocalCluster (scheduler, nanny and worker
  processes) and connecting;
- ``process_start_s``: the fixed cost of one chunk's ``celhair`` process (start,
  imports, opening the stage), timed as a render of frames already written
  (``process_start_cpu_s`` its CPU seconds);
- ``cluster_cpu_s``: the farm's CPU seconds beyond the baseline's and the
  chunks' process starts: nanny and worker processes;
- ``imbalance_s``: the busiest worker's chunk time beyond the mean (a worker
  idles while the last chunks run elsewhere);
- ``scheduling_s``: what is left of the farm's wall time beyond the cluster
  start and the busiest worker's chunk time (Dask's submit, dispatch and
  result round trips).

Wall times suffer from whatever else runs on the machine (``load_average``);
``*_cpu_s`` are the CPU seconds (user + system) of all the processes each side
started, the steadier figure on a shared machine.

The default renders ``FRAMES`` frames so it runs in a few minutes on 2 cores;
``python -m benchmarks.bench_farm --frames 48`` is the full 48-frame shot.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FRAMES = 16
CHUNK = 4
RESOLUTION = "960x540"


def _children_cpu() -> float:
    """CPU seconds of every descendant process that has exited and been waited for."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _render_process(stage: Path, out: Path, frames: str, threads: int) -> float:
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "celhair", "render", str(stage), "-o", str(out), "--frames", frames,
         "--res", RESOLUTION, "--threads", str(threads), "-q"],
        check=True, stdout=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
    )  # fmt: skip
    return time.perf_counter() - start


def run(frames: int = FRAMES) -> dict:
    from celhair.cli import build_parser
    from celhair.examples import write_example
    from celhair.farm.cli import job_from_args
    from celhair.farm.dask_run import available_cores, connect, run_job

    cores = available_cores()
    spec = f"1-{frames}"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_example("side-tail", tmp / "side-tail")
        stage = tmp / "side-tail" / "shot.usda"
        load_before = os.getloadavg()

        cpu = _children_cpu()
        baseline = _render_process(stage, tmp / "local" / "st.####.exr", spec, 0)
        baseline_cpu = _children_cpu() - cpu
        cpu = _children_cpu()
        process_start = _render_process(stage, tmp / "local" / "st.####.exr", "1-4", 0)  # all skipped
        process_start_cpu = _children_cpu() - cpu

        args = build_parser().parse_args(
            ["farm", "render", str(stage), "-o", str(tmp / "farm" / "st.####.exr"), "--frames", spec,
             "--res", RESOLUTION, "--chunk", str(CHUNK), "-q"]
        )  # fmt: skip
        cpu = _children_cpu()
        start = time.perf_counter()
        job = job_from_args(args)
        with connect(None, workers=None, retries=2) as client:
            connected = time.perf_counter()
            outcomes = run_job(client, job, retries=2, progress=False)
            done = time.perf_counter()
        farm_cpu = _children_cpu() - cpu  # the cluster's processes, waited for once it closed
        failed = sum(len(o.failed) for o in outcomes)
        farm = done - start
        chunk_wall = sum(o.seconds for o in outcomes)
        busy: dict[str, float] = {}
        for o in outcomes:
            busy[o.worker] = busy.get(o.worker, 0.0) + o.seconds
        busiest = max(busy.values())
        tasks = len(outcomes)
    overhead = farm - baseline
    cluster_start = connected - start
    return {
        "frames": frames,
        "resolution": RESOLUTION,
        "chunk": CHUNK,
        "workers": cores,
        "tasks": tasks,
        "failed_frames": failed,
        "baseline_one_process_s": round(baseline, 3),
        "farm_s": round(farm, 3),
        "farm_vs_one_process": round(baseline / farm, 3),
        "baseline_cpu_s": round(baseline_cpu, 3),
        "farm_cpu_s": round(farm_cpu, 3),
        "farm_cpu_vs_one_process": round(farm_cpu / baseline_cpu, 3),
        "overhead_s": round(overhead, 3),
        "overhead_per_task_s": round(overhead / tasks, 3),
        "overhead_per_frame_s": round(overhead / frames, 3),
        "where_it_goes": {
            "cluster_start_s": round(cluster_start, 3),
            "process_start_s": round(process_start, 3),
            "process_starts_per_worker_s": round(process_start * tasks / cores, 3),
            "process_start_cpu_s": round(process_start_cpu, 3),
            # CPU beyond the renders and the chunks' process starts: the nannies, workers and their
            # heartbeats (the scheduler runs in this process and is not counted).
            "cluster_cpu_s": round(farm_cpu - baseline_cpu - process_start_cpu * tasks, 3),
            "chunks_wall_sum_s": round(chunk_wall, 3),
            "imbalance_s": round(busiest - chunk_wall / cores, 3),
            "scheduling_s": round(farm - cluster_start - busiest, 3),
        },
        "load_average_before": [round(x, 2) for x in load_before],
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="farm overhead benchmark (see the module doc)")
    parser.add_argument("--frames", type=int, default=FRAMES, help="side-tail frames (48: the full shot)")
    result = run(parser.parse_args(argv).frames)
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    import celhair  # noqa: F401

    raise SystemExit(main())
