"""Rendering a frame range of a stage to files.

Each frame is rendered at its time code and written to a temporary name beside
its target, renamed when complete. Frames whose files already exist are skipped
unless ``overwrite``; a frame that fails is reported and the rest go on, and the
run's result says how many failed. Everything that can be checked before the
first frame (the stage, the output folder, the camera and materials at the
first frame) is, so bad input stops the run with one CelHairError.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from celhair import __version__
from celhair.errors import CelHairError
from celhair.fileio import open_stage, prepare_output_folder
from celhair.frames import frame_path, stage_frames
from celhair.render import cryptomatte
from celhair.render.colour import ColourPipeline
from celhair.render.image import AOVS, write_exr, write_png
from celhair.render.renderer import RenderOptions, render_frame
from celhair.render.scene import RenderScene, read_scene


@dataclasses.dataclass
class RangeResult:
    written: list[Path] = dataclasses.field(default_factory=list)
    skipped: list[float] = dataclasses.field(default_factory=list)
    failed: list[tuple[float, str]] = dataclasses.field(default_factory=list)


def frame_times(spec: str | None, stage) -> list[float]:
    """The time codes to render: ``spec`` (celhair.frames grammar), else the stage's
    start..end, else frame 1."""
    return [float(f) for f in (stage_frames(spec, stage) or [1])]


def metadata(scene: RenderScene, options: RenderOptions, colour: ColourPipeline, stage_file: str) -> dict:
    import numpy as np

    world_to_camera = np.linalg.inv(scene.camera.camera_to_world)
    return {
        "Software": f"celhair {__version__}",
        "celhair:version": __version__,
        "celhair:stage": stage_file,
        "celhair:frame": float(scene.time),
        "celhair:camera": scene.camera.path,
        "celhair:mode": options.mode,
        "celhair:field": options.field,
        "celhair:spp": int(options.spp),
        "celhair:adaptive": bool(options.adaptive),
        "celhair:resolution": f"{scene.width}x{scene.height}",
        "celhair:renderSettings": scene.settings_path,
        "celhair:ocio": colour.describe(),
        "celhair:head": scene.head_path,
        "celhair:ids": [list(x) for x in scene.ids],
        "celhair:materials": [dataclasses.asdict(m) for m in scene.materials],
        "worldToCamera": world_to_camera.astype(np.float32),
        "oiio:ColorSpace": colour.linear,
        **({"chromaticities": chroma} if (chroma := colour.linear_chromaticities()) else {}),
    }


def render_range(
    stage_path: str,
    output: str,
    *,
    frames: str | None = None,
    camera: str | None = None,
    resolution: tuple[int, int] | None = None,
    options: RenderOptions | None = None,
    png: bool = False,
    aovs: tuple[str, ...] = tuple(AOVS),
    overwrite: bool = False,
    ocio_config: str | None = None,
    progress: bool = True,
) -> RangeResult:
    """Render frames of a stage to EXR (and PNG) files; see the module doc."""
    from tqdm import tqdm

    options = options or RenderOptions()

    if not output.lower().endswith(".exr"):
        raise CelHairError(f"-o {output} is not an .exr path", fix="pass e.g. -o out/beauty.####.exr")
    stage = open_stage(stage_path)
    times = frame_times(frames, stage)
    targets = [frame_path(output, t, len(times)) for t in times]
    for target in {t.parent: t for t in targets}.values():  # one check per folder
        prepare_output_folder(target)
    colour = ColourPipeline(ocio_config)
    # Validate camera, resolution and materials at the first frame before any work.
    read_scene(stage, times[0], file=stage_path, camera_path=camera, resolution=resolution)

    result = RangeResult()
    bar = tqdm(
        list(zip(times, targets, strict=True)),
        desc="render",
        unit="frame",
        disable=not progress,
        file=sys.stderr,
    )
    for time, target in bar:
        png_target = target.with_suffix(".png")
        if not overwrite and target.exists() and (not png or png_target.exists()):
            result.skipped.append(time)
            continue
        try:
            scene = read_scene(stage, time, file=stage_path, camera_path=camera, resolution=resolution)
            frame = render_frame(scene, options, colour)
            result.written.append(
                write_exr(
                    frame,
                    target,
                    metadata(scene, options, colour, stage_path),
                    aovs,
                    cryptomatte.frame_layers(scene, frame),
                )
            )
            if png:
                result.written.append(write_png(frame, png_target, colour))
        except (CelHairError, RuntimeError, ValueError, OSError) as exc:
            result.failed.append((time, str(exc).splitlines()[0] if str(exc) else type(exc).__name__))
            bar.write(f"celhair render: frame {time:g} failed: {result.failed[-1][1]}", file=sys.stderr)
    return result
