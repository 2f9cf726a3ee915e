"""Joining cooked chunk layers into one layer.

A farm cook writes one layer per chunk (each the same prims, sampled over the
chunk's frames, sublayering the cooked stage). The joined layer is the first
chunk's specs with every chunk's time samples, its time range the union, its
sublayer paths re-anchored to where it is written; the chunk files are removed
once it is in place.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from pxr import Sdf

from celhair.errors import CelHairError
from celhair.fileio import export_layer
from celhair.usd_specs import sublayer_path

LAYER_SUFFIXES = (".usdc", ".usda", ".usd")


def chunk_layers(paths: list[str]) -> list[Path]:
    """The chunk layer files named by ``paths`` (files, or folders holding them)."""
    files: list[Path] = []
    for text in paths:
        path = Path(text)
        if path.is_dir():
            files += sorted(
                p for p in path.iterdir() if p.suffix in LAYER_SUFFIXES and not p.name.startswith(".")
            )
        elif path.is_file():
            files.append(path)
        else:
            raise CelHairError("no such chunk layer or folder", file=path, fix="check the path")
    if not files:
        raise CelHairError(f"no chunk layers in {', '.join(paths)}", fix="run the cook chunks first")
    return files


def _sampled_attributes(layer: Sdf.Layer) -> list[Sdf.Path]:
    found: list[Sdf.Path] = []

    def visit(path: Sdf.Path) -> None:
        if path.IsPropertyPath() and layer.GetNumTimeSamplesForPath(path):
            found.append(path)

    layer.Traverse(Sdf.Path.absoluteRootPath, visit)
    return found


def _open(path: Path) -> Sdf.Layer:
    try:
        layer = Sdf.Layer.FindOrOpen(str(path))
    except Exception as exc:  # Tf.ErrorException: not a layer usd-core can read
        raise CelHairError(f"not a USD layer ({exc})", file=path, fix="pass the cook chunk layers") from None
    if layer is None:
        raise CelHairError("not a USD layer", file=path, fix="pass the cook chunk layers")
    return layer


def gather_layers(paths: list[str], output: str | os.PathLike[str]) -> Path:
    """Write the chunk layers in ``paths`` joined into ``output``; returns its path."""
    files = chunk_layers(paths)
    output = Path(output).resolve()
    layers = [_open(f) for f in files]
    first = layers[0]
    joined = Sdf.Layer.CreateAnonymous(output.suffix)
    joined.TransferContent(first)
    base = Path(first.realPath).parent
    joined.subLayerPaths[:] = [sublayer_path((base / p).resolve(), output) for p in first.subLayerPaths]
    starts, ends = [], []
    with Sdf.ChangeBlock():
        for layer, file in zip(layers, files, strict=True):
            if layer.HasStartTimeCode():
                starts.append(layer.startTimeCode)
                ends.append(layer.endTimeCode)
            for path in _sampled_attributes(layer):
                if not joined.GetAttributeAtPath(path):
                    raise CelHairError(
                        f"{path} is not in the first chunk {files[0].name}",
                        file=file,
                        fix="gather chunks of one cook only",
                    )
                for time in layer.ListTimeSamplesForPath(path):
                    joined.SetTimeSample(path, time, layer.QueryTimeSample(path, time))
    if starts:
        joined.startTimeCode, joined.endTimeCode = min(starts), max(ends)
    written = export_layer(joined, output)
    for file in files:
        with contextlib.suppress(OSError):
            file.unlink()
    with contextlib.suppress(OSError):
        files[0].parent.rmdir()  # the chunk folder, once empty
    return written
