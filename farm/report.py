"""The summary that ends a farm run: frames done, skipped and failed (with their
errors) per layer, and the exit status (1 when any frame failed)."""

from __future__ import annotations

from celhair.farm.dask_run import ChunkOutcome
from celhair.farm.job import Job
from celhair.frames import format_frames


def print_summary(job: Job, outcomes: list[ChunkOutcome], prog: str) -> int:
    """Print one line per layer and one per failed frame; return the exit status."""
    any_failed = False
    hosts = {o.host for o in outcomes if o.host}
    for layer in job.layers:
        mine = [o for o in outcomes if o.chunk.layer == layer.name]
        failed = {f: why for o in mine for f, why in o.failed.items()}
        unit = "frame(s)" if layer.frames or layer.skipped else "task(s)"
        total = len(layer.frames) if layer.frames or layer.skipped else 1
        print(
            f"{prog}: {layer.name}: {total - len(failed)} {unit} done, {len(layer.skipped)} skipped "
            f"(already written), {len(failed)} failed, in {len(mine)} chunk(s)"
        )
        by_error: dict[str, list[int]] = {}
        for frame, why in sorted(failed.items()):
            by_error.setdefault(why, []).append(frame)
        for why, frames in by_error.items():
            what = f"frame(s) {format_frames(frames)}" if layer.frames else layer.name
            print(f"{prog}: {layer.name}: {what} failed: {why}")
        any_failed = any_failed or bool(failed)
    logs = sorted({str(layer.log_dir) for layer in job.layers})
    print(f"{prog}: ran on {len(hosts)} host(s); chunk logs in {', '.join(logs)}")
    return 1 if any_failed else 0
