"""Safe file handling: open stages with one-line errors, and write every output to
a temporary file beside its target, renamed into place only when complete, so a
failed run never leaves a half-written file."""

from __future__ import annotations

import contextlib
import glob
import os
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path

from pxr import Sdf, Tf, Usd

from celhair.errors import CelHairError


def _safe_text(value: object) -> str:
    """The text of one of USD's error records; it can hold bytes of a damaged file
    that are not UTF-8, and then even reading it raises."""
    for read in (lambda: value.commentary, lambda: str(value)):
        try:
            return str(read())
        except (UnicodeError, AttributeError):
            continue
    return "its parser's message is not valid UTF-8 (the file holds binary damage)"


def _first_line(exc: BaseException) -> str:
    try:
        text = str(exc).strip()
    except UnicodeError:
        text = "\n".join(_safe_text(a) for a in exc.args).strip()
    lines = [line.strip() for line in text.splitlines() if sum(c.isalnum() for c in line) >= 3]
    for line in lines:
        if not line.startswith(("Error in", "Traceback")):
            return line.removeprefix("- ")[:300]
    return lines[0][:300] if lines else type(exc).__name__


def _open_layer(path: str, named_by: str | None) -> Sdf.Layer:
    """A layer as it is on disk, opened on its own (not its sublayers, and not the
    in-memory copy another tool in this process may be editing), or a one-line
    error naming it."""
    try:
        layer = Sdf.Layer.OpenAsAnonymous(path)
    except Tf.ErrorException as exc:
        reason = _first_line(exc)
        layer = None
    else:
        reason = "missing or unreadable"
    if layer is None and named_by is None:
        raise CelHairError(
            f"not a USD file usd-core can read ({reason})",
            file=path,
            fix="pass a valid .usda, .usdc or .usd file",
        )
    if layer is None:
        raise CelHairError(
            f"the sublayer of {named_by} cannot be opened ({reason})",
            file=path,
            fix="fix or remove that subLayerPaths entry",
        )
    return layer


def check_layer_stack(path: str | os.PathLike[str]) -> None:
    """Open the root layer and every sublayer below it one by one, so a missing,
    unreadable or non-USD sublayer, or one that sublayers itself (directly or
    through others), is one line naming the layer rather than a USD warning and an
    empty stage."""
    root = os.path.realpath(path)
    stack = [(root, None, ())]
    while stack:
        file, named_by, ancestors = stack.pop()
        if file in ancestors:
            raise CelHairError(
                "the layer sublayers itself (a cycle in subLayerPaths)",
                file=file,
                fix="remove the entry that leads back to this layer",
            )
        layer = _open_layer(file, named_by)
        below = (*ancestors, file)
        for entry in layer.subLayerPaths:
            if not entry or "://" in entry or entry.startswith("anon:"):
                continue  # asset-resolver and in-memory layers are USD's to resolve
            child = os.path.realpath(os.path.join(os.path.dirname(file), entry))
            if not os.path.exists(child):
                raise CelHairError(
                    f"the sublayer {entry!r} of this layer does not exist",
                    file=file,
                    fix="fix or remove that subLayerPaths entry",
                )
            stack.append((child, file, below))


def open_stage(
    path: str | os.PathLike[str], *, load: Usd.Stage.InitialLoadSet = Usd.Stage.LoadAll
) -> Usd.Stage:
    """Open a USD stage, turning a missing or unreadable file into a CelHairError."""
    path = Path(path)
    if not path.exists():
        raise CelHairError("no such file", file=path, fix="check the path")
    if path.is_dir():
        raise CelHairError("is a folder, not a USD file", file=path, fix="pass a .usda, .usdc or .usd file")
    check_layer_stack(path)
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


# Set to N, the process kills itself with SIGKILL just before its N-th rename of a
# finished output into place: the kill test's failure point (never set in normal use).
FAIL_AT_RENAME_ENV = "CELHAIR_TEST_KILL_AT_RENAME"
_renames_done = 0


def _temp_prefix(target: Path, pid: int | None = None) -> str:
    return f".{target.stem}.pid{os.getpid() if pid is None else pid}."


def _temp_beside(target: Path) -> Path:
    """A fresh temporary name in the target's folder that keeps its extension (USD
    picks the file format from it) and names the writing process, so a later run can
    tell a killed run's leftover from a live run's file in progress."""
    fd, name = tempfile.mkstemp(prefix=_temp_prefix(target), suffix=f".tmp{target.suffix}", dir=target.parent)
    os.close(fd)
    return Path(name)


def stale_temps(target: str | os.PathLike[str]) -> list[Path]:
    """The temporary files beside ``target`` that a killed writer left (the names
    ``atomic_output`` gives them), for a re-run that takes over its work."""
    target = Path(target)
    pattern = f".{glob.escape(target.stem)}.*.tmp{glob.escape(target.suffix)}"
    return sorted(target.parent.glob(pattern)) if target.parent.is_dir() else []


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale_temps(target: str | os.PathLike[str]) -> list[Path]:
    """Delete the temporaries of ``target`` whose writing process no longer runs (a
    run killed between writing and renaming; live writers' files stay); returns
    what was removed."""
    target = Path(target)
    removed = []
    for temp in stale_temps(target):
        pid_text = temp.name[len(f".{target.stem}.") :].split(".", 1)[0].removeprefix("pid")
        if pid_text.isdigit() and int(pid_text) != os.getpid() and not _process_alive(int(pid_text)):
            with contextlib.suppress(OSError):
                temp.unlink()
                removed.append(temp)
    return removed


def rename_into_place(temp: Path, target: Path) -> None:
    """Rename a finished temporary onto its target (the one rename every output takes)."""
    global _renames_done
    _renames_done += 1
    if os.environ.get(FAIL_AT_RENAME_ENV) == str(_renames_done):
        os.kill(os.getpid(), signal.SIGKILL)
    try:
        os.replace(temp, target)
    except OSError as exc:
        raise CelHairError(
            f"cannot move the finished output into place ({exc.strerror})",
            file=target,
            fix="choose an -o path that is a writable file name, not a folder",
        ) from None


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
    if not folder.is_dir():
        raise CelHairError("is not a folder", file=folder, fix="choose an -o path inside a folder")
    # Try it: permissions alone miss read-only mounts, immutable folders and procfs.
    try:
        fd, probe = tempfile.mkstemp(prefix=".celhair-write-test.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise CelHairError(
            f"output folder is not writable ({exc.strerror})", file=folder, fix="choose a writable -o path"
        ) from None
    if Path(target).is_dir():
        raise CelHairError("is a folder, not a file name", file=target, fix="give the output a file name")
    return folder


@contextlib.contextmanager
def atomic_output(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; rename it onto ``target`` when the
    block completes, delete it when the block raises. Missing folders on the way to
    the target are created, as users expect of ``-o out/new/file``."""
    target = Path(target)
    prepare_output_folder(target)
    remove_stale_temps(target)
    temp = _temp_beside(target)
    try:
        yield temp
        os.chmod(temp, _new_file_mode())  # mkstemp makes 0600; outputs get the usual mode
        rename_into_place(temp, target)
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
