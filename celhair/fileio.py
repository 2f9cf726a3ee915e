"""Safe file handling: open stages with one-line errors, and write every output to
a temporary file beside its target, renamed into place only when complete, so a
failed run never leaves a half-written file."""

from __future__ import annotations

import contextlib
import glob
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from pxr import Sdf, Tf, Usd

from celhair.errors import CelHairError


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith(("Error in", "Traceback")):
            return line.removeprefix("- ")
    return text or type(exc).__name__


def open_stage(
    path: str | os.PathLike[str], *, load: Usd.Stage.InitialLoadSet = Usd.Stage.LoadAll
) -> Usd.Stage:
    """Open a USD stage, turning a missing or unreadable file into a CelHairError."""
    path = Path(path)
    if not path.exists():
        raise CelHairError("no such file", file=path, fix="check the path")
    if path.is_dir():
        raise CelHairError("is a folder, not a USD file", file=path, fix="pass a .usda, .usdc or .usd file")
    try:
        stage = Usd.Stage.Open(str(path), load)
    except Tf.ErrorException as exc:
        raise CelHairError(
            f"not a USD file usd-core can read ({_first_line(exc)})",
            file=path,
            fix="pass a valid .usda, .usdc or .usd file",
        ) from None
    if stage is None:
        raise CelHairError("not a USD file usd-core can read", file=path, fix="pass a valid USD file")
    return stage


def _new_file_mode() -> int:
    """The mode a plainly created file gets: 0666 less the process umask."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _temp_beside(target: Path) -> Path:
    """A fresh temporary name in the target's folder that keeps its extension (USD
    picks the file format from it)."""
    fd, name = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}", dir=target.parent)
    os.close(fd)
    return Path(name)


def stale_temps(target: str | os.PathLike[str]) -> list[Path]:
    """The temporary files beside ``target`` that a killed writer left (the names
    ``atomic_output`` gives them), for a re-run that takes over its work."""
    target = Path(target)
    pattern = f".{glob.escape(target.stem)}.*.tmp{glob.escape(target.suffix)}"
    return sorted(target.parent.glob(pattern)) if target.parent.is_dir() else []


def prepare_output_folder(target: str | os.PathLike[str]) -> Path:
    """Create the folder ``target`` will be written into and check it is writable,
    so a long job can fail before it starts rather than after. Returns the folder."""
    folder = Path(target).parent if str(Path(target).parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CelHairError(
            f"cannot create the output folder ({exc.strerror})", file=folder, fix="choose a writable -o path"
        ) from None
    if not os.access(folder, os.W_OK):
        raise CelHairError("output folder is not writable", file=folder, fix="choose a writable -o path")
    return folder


@contextlib.contextmanager
def atomic_output(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; rename it onto ``target`` when the
    block completes, delete it when the block raises. Missing folders on the way to
    the target are created, as users expect of ``-o out/new/file``."""
    target = Path(target)
    prepare_output_folder(target)
    temp = _temp_beside(target)
    try:
        yield temp
        os.chmod(temp, _new_file_mode())  # mkstemp makes 0600; outputs get the usual mode
        os.replace(temp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            temp.unlink()
        raise


def export_layer(layer: Sdf.Layer, target: str | os.PathLike[str]) -> Path:
    """Write ``layer`` to ``target`` atomically (format from the target's extension)."""
    target = Path(target)
    with atomic_output(target) as temp:
        if not layer.Export(str(temp)):
            raise CelHairError("could not write the layer", file=target, fix="check free disk space")
    return target
